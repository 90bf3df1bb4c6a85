"""ManiSkill's own demo folder as a source: ``<root>/<env_id>/<kind>/trajectory.h5`` (with its ``.json``).

ManiSkill 3 keeps demos in ``mani_skill.DEMO_DIR``: ``$MS_ASSET_DIR/demos``, by default
``~/.maniskill/demos``. ``python -m mani_skill.utils.download_demo ENV`` (and ``demokit fetch ENV``) unpacks
each env's archive there as ``<env_id>/<kind>/trajectory.{h5,json}``, ``kind`` being how the demos were made
(``motionplanning``, ``teleop``, ``rl``). The repository's embedded demos (``demos/maniskill``) have the same
layout.

ManiSkill reads ``MS_ASSET_DIR`` once, when it is imported; here it is read at each call, so a command and its
tests see the folder the environment names now.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path

from demokit.errors import BadInput
from demokit.names import TRAJECTORY_STEM

MANISKILL = "maniskill"  # `--source maniskill`: ManiSkill's demo folder
KINDS = ("motionplanning", "teleop", "rl")  # preferred first; other kind folders follow in name order
PIPELINE_KIND = "motionplanning"  # what the main job replays (as the embedded demos hold)
EMBEDDED = "embedded"  # `--source embedded`: the demos the repository carries (demos/maniskill)


@dataclasses.dataclass(frozen=True)
class FoundDemo:
    """One raw ManiSkill demo file found in a demo folder."""

    env_id: str
    kind: str
    path: Path  # <root>/<env_id>/<kind>/trajectory.h5


def maniskill_demo_root() -> Path:
    """ManiSkill's demo folder as ManiSkill names it: ``$MS_ASSET_DIR/demos`` or ``~/.maniskill/demos``."""
    base = os.environ.get("MS_ASSET_DIR") or os.path.join(os.path.expanduser("~"), ".maniskill")
    return Path(base) / "demos"


def embedded_demo_root() -> Path:
    """The repository's own ManiSkill demo folder (``demos/maniskill`` beside the ``demokit`` package):
    ManiSkill 3.0.1 motion-planning demos of PickCube-v1 and PushCube-v1, see ``demos/README.md``."""
    return Path(__file__).resolve().parents[3] / "demos" / "maniskill"


def _demo_file(folder: Path) -> Path | None:
    """``folder/trajectory.h5`` when it and its ``.json`` are both there."""
    h5 = folder / f"{TRAJECTORY_STEM}.h5"
    return h5 if h5.is_file() and h5.with_suffix(".json").is_file() else None


def _kind_order(env_dir: Path) -> list[str]:
    names = sorted(p.name for p in env_dir.iterdir() if p.is_dir()) if env_dir.is_dir() else []
    return [k for k in KINDS if k in names] + [k for k in names if k not in KINDS]


def _env_dirs(root: Path, envs: Sequence[str] | None) -> list[tuple[str, Path]]:
    if envs:
        return [(e, root / e) for e in envs]
    if any(_demo_file(root / k) for k in _kind_order(root)):  # the folder of one env
        return [(root.name, root)]
    return [(p.name, p) for p in sorted(root.iterdir()) if p.is_dir()] if root.is_dir() else []


def find_demos(
    root: Path | str, envs: Sequence[str] | None = None, kinds: Sequence[str] | None = None
) -> list[FoundDemo]:
    """Every ``<root>/<env>/<kind>/trajectory.h5`` (with its ``.json``), by env, then kind in KINDS order.

    ``envs`` limits the search to those envs (in that order); ``root`` may also be one env's folder.
    """
    root = Path(root).expanduser()
    found = []
    for env_id, env_dir in _env_dirs(root, envs):
        for kind in _kind_order(env_dir):
            h5 = _demo_file(env_dir / kind)
            if h5 is not None and (kinds is None or kind in kinds):
                found.append(FoundDemo(env_id, kind, h5))
    return found


def expand_source(spec: str, envs: Sequence[str] = ()) -> list[str]:
    """A ``--source`` as trajectory files: a file as it is; ``maniskill`` (ManiSkill's demo folder) or a
    folder in its layout as every demo found there (of ``envs`` when given). BadInput when none is."""
    if spec != MANISKILL and not Path(spec).is_dir():
        return [spec]
    root = maniskill_demo_root() if spec == MANISKILL else Path(spec)
    found = find_demos(root, list(envs) or None)
    if not found:
        which = f" of {', '.join(envs)}" if envs else ""
        raise BadInput(
            f"`sources` {spec}: no ManiSkill demos{which} in {root} (<env>/<kind>/trajectory.h5 and .json); "
            "`demokit fetch ENV` downloads them"
        )
    return [str(d.path) for d in found]


def pipeline_demos(root: Path | str, tasks: Sequence[str]) -> dict[str, Path] | None:
    """Each task's ``<root>/<task>/motionplanning/trajectory.h5``, or None unless every task has one."""
    found = {d.env_id: d.path for d in find_demos(root, list(tasks), [PIPELINE_KIND])}
    return found if all(t in found for t in tasks) else None
