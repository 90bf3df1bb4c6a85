"""The workspace: ``demokit.toml`` and the folder tree every command reads and writes by default.

Directory spec (the only place file names are defined)::

    demokit.toml
    layout.json                                       union layout of the tasks (layout --out, the pipeline)
    demos/<env_id>/<name>/trajectory.h5, trajectory.json, manifest.json      sources, generated, replayed, merged
    splits/<env_id>/<name>/n<size>-seed<seed>/trajectory.{h5,json}, manifest.json
    splits/<env_id>/<name>/val-seed<seed>/trajectory.{h5,json}, manifest.json   (subsample --val)
    exports/<format>/<env_id>/<name>/<split>/...  (LeRobot root or zarr store), manifest.json, layout.json
    data_cards/<dataset>.md
    audits/<dataset>.json, audits/<dataset>.rrd          audit reports, Rerun recordings
    runs/<run>/manifest.json, checkpoints, reports
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path
from typing import Any

import tomli_w

from demokit.errors import BadInput, OutputExists

WORKSPACE_FILE = "demokit.toml"
TRAJECTORY_STEM = "trajectory"  # trajectory.h5 + trajectory.json, as ManiSkill names them
MANIFEST_FILE = "manifest.json"
LAYOUT_FILE = "layout.json"
SUBDIRS = ("demos", "splits", "exports", "data_cards", "audits", "runs")

DEFAULTS: dict[str, Any] = {
    "control_mode": "pd_ee_delta_pos",
    "obs_mode": "state",
    "align": "fields",
    "sizes": [25, 50, 100],
    "split_seeds": [0, 1, 2, 3, 4],
    "formats": ["lerobot", "zarr"],
    "workers": 2,
    "executor": "local",  # or "ray": generate, replay and export run their workers on Ray (demokit.execution)
}


def split_dirname(size: int, seed: int) -> str:
    return f"n{size}-seed{seed}"


def val_dirname(seed: int) -> str:
    """The validation set carved from split seed ``seed`` (disjoint from every ``split_dirname(n, seed)``)."""
    return f"val-seed{seed}"


def trajectory_paths(folder: Path) -> tuple[Path, Path]:
    """The ``.h5`` and ``.json`` of the trajectory file in ``folder``."""
    return folder / f"{TRAJECTORY_STEM}.h5", folder / f"{TRAJECTORY_STEM}.json"


@dataclasses.dataclass
class Workspace:
    root: Path
    tasks: list[str]
    sources: dict[str, list[str]]
    layout: dict[str, Any]
    defaults: dict[str, Any]

    def dir(self, name: str) -> Path:
        if name not in SUBDIRS:
            raise ValueError(name)
        return self.root / name

    def resolve(self, path: str | Path) -> Path:
        p = Path(path)
        return p if p.is_absolute() else (self.root / p).resolve()

    def demo_dir(self, env_id: str, name: str) -> Path:
        return self.dir("demos") / env_id / name

    def split_root(self, env_id: str, name: str) -> Path:
        return self.dir("splits") / env_id / name

    def export_dir(self, fmt: str, env_id: str, split: str) -> Path:
        return self.dir("exports") / fmt / env_id / split

    def card_path(self, dataset: str) -> Path:
        return self.dir("data_cards") / f"{dataset}.md"

    def recording_path(self, dataset: str) -> Path:
        return self.dir("audits") / f"{dataset}.rrd"

    def audit_path(self, dataset: str) -> Path:
        return self.dir("audits") / f"{dataset}.json"

    def to_toml(self) -> dict[str, Any]:
        return {
            "workspace": {"version": 1},
            "tasks": {"envs": self.tasks},
            "sources": self.sources,
            "layout": self.layout,
            "defaults": self.defaults,
        }

    def save(self) -> None:
        (self.root / WORKSPACE_FILE).write_bytes(tomli_w.dumps(self.to_toml()).encode())


def init_workspace(
    root: Path | str, envs: list[str], sources: list[str] | None = None, force: bool = False
) -> Workspace:
    """Write ``demokit.toml`` and the folder tree. Sources are assigned to tasks by their ``.json``'s env id."""
    from demokit.sim import check_env_id
    from demokit.validation import open_consistent

    root = Path(root).resolve()
    if (root / WORKSPACE_FILE).exists() and not force:
        raise OutputExists(f"{root / WORKSPACE_FILE}: a workspace already exists; pass `force` to rewrite it")
    if root.exists() and not root.is_dir():
        raise BadInput(f"{root}: exists and is not a directory")
    by_env: dict[str, list[str]] = {e: [] for e in envs}
    for s in sources or []:
        with open_consistent(s) as src:  # the .h5 opens and agrees with its .json
            sp, env_id = Path(s).resolve(), src.env_id
        check_env_id(env_id, str(sp))
        by_env.setdefault(env_id, []).append(str(sp))
    tasks = list(by_env)
    if not tasks:
        raise BadInput("demokit init: name at least one `envs` or `sources`")
    for env_id in envs:
        check_env_id(env_id, "demokit init `envs`")
    root.mkdir(parents=True, exist_ok=True)
    for d in SUBDIRS:
        (root / d).mkdir(exist_ok=True)
    ws = Workspace(
        root=root,
        tasks=tasks,
        sources=by_env,
        layout={"pad_to": tasks, "align": DEFAULTS["align"]},
        defaults=dict(DEFAULTS),
    )
    ws.save()
    return ws


def find_workspace(start: Path | str | None = None) -> Workspace | None:
    """The workspace containing ``start`` (default: the current directory), or None."""
    here = Path(start or Path.cwd()).resolve()
    for d in (here, *here.parents):
        f = d / WORKSPACE_FILE
        if f.is_file():
            return load_workspace(d)
    return None


def load_workspace(root: Path | str) -> Workspace:
    root = Path(root).resolve()
    f = root / WORKSPACE_FILE
    try:
        data = tomllib.loads(f.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise BadInput(f"{f}: not a readable workspace file ({e})") from e
    return Workspace(
        root=root,
        tasks=list(data.get("tasks", {}).get("envs", [])),
        sources={k: list(v) for k, v in data.get("sources", {}).items()},
        layout=dict(data.get("layout", {})),
        defaults={**DEFAULTS, **data.get("defaults", {})},
    )


def require_workspace() -> Workspace:
    ws = find_workspace()
    if ws is None:
        raise BadInput(f"no {WORKSPACE_FILE} here or above: give explicit paths, or run `demokit init` first")
    return ws
