"""What ``demokit replay`` replays and where it writes: explicit paths, or the workspace's sources and folders."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from demokit.errors import BadInput
from demokit.formats.maniskill.read import read_env_info, trajectory_pair
from demokit.replay.core import ReplayOptions
from demokit.workspace import Workspace, find_workspace


def demo_name(source: Path | str, obs_mode: str, control_mode: str) -> str:
    """``<source name>.<obs_mode>.<control_mode>``, after ManiSkill's ``<name>.<obs>.<control>.<backend>.h5``."""
    import json

    h5, js = trajectory_pair(source)
    source_type = json.loads(js.read_text()).get("source_type")
    name = source_type or (h5.parent.name if h5.stem == "trajectory" else h5.stem)
    return f"{name}.{obs_mode}.{control_mode}"


def default_out(ws: Workspace, source: Path | str, obs_mode: str, control_mode: str) -> Path:
    """``demos/<env_id>/<source name>.<obs>.<control>`` in the workspace."""
    env_id = read_env_info(source)["env_id"]
    return ws.demo_dir(env_id, demo_name(source, obs_mode, control_mode))


@dataclasses.dataclass(frozen=True)
class ReplayJobs:
    """The replays ``demokit replay`` runs: the options with the workspace's defaults, and each (source, out)."""

    options: ReplayOptions
    jobs: list[tuple[Path, Path]]


def replay_jobs(path: str | Path | None, out: str | Path | None, opts: ReplayOptions) -> ReplayJobs:
    """The ``demokit replay`` command's replays: one file to ``out``, or, inside a workspace, defaults from it.

    In a workspace: no PATH replays every source in ``demokit.toml``; no ``--out`` writes to
    ``demos/<env_id>/<name>.<obs>.<control>``; ``--control-mode``/``--obs-mode``/``--workers`` default to the
    workspace defaults. Outside one, PATH, ``--out`` and a target mode are required.
    """
    ws = find_workspace()
    opts = _with_defaults(opts, ws)
    control_mode, obs_mode = opts.control_mode, opts.obs_mode
    if not control_mode and not obs_mode:
        raise BadInput("demokit replay: give `control_mode` and/or `obs_mode`")
    sources = _sources(path, out, ws)
    jobs = []
    for s in sources:
        if out is not None:
            o = Path(out)
        elif ws is not None:
            info = read_env_info(s)
            kw_cm = control_mode or info["env_kwargs"].get("control_mode", "")
            kw_om = obs_mode or info["env_kwargs"].get("obs_mode", "none")
            o = default_out(ws, s, kw_om, kw_cm)
        else:
            raise BadInput("demokit replay: give `out` DIR (or run inside a workspace)")
        jobs.append((s, o))
    return ReplayJobs(opts, jobs)


def _sources(path: str | Path | None, out: str | Path | None, ws: Workspace | None) -> list[Path]:
    """PATH, or every source of the workspace."""
    if path is not None:
        return [Path(path)]
    if ws is None:
        raise BadInput("demokit replay: give PATH (or run inside a workspace to replay its sources)")
    sources = [ws.resolve(p) for paths in ws.sources.values() for p in paths]
    if not sources:
        raise BadInput(f"{ws.root}: the workspace lists no sources; give PATH")
    if out is not None and len(sources) > 1:
        raise BadInput("demokit replay: `out` names one folder; give PATH too (the workspace has several)")
    return sources


def _with_defaults(opts: ReplayOptions, ws: Workspace | None) -> ReplayOptions:
    """The workspace's control mode, obs mode and workers where ``opts`` leaves them unset (workers 0)."""
    if ws is None:
        return dataclasses.replace(opts, workers=opts.workers or 1)
    return dataclasses.replace(
        opts,
        control_mode=opts.control_mode or ws.defaults.control_mode,
        obs_mode=opts.obs_mode or ws.defaults.obs_mode,
        workers=opts.workers or ws.defaults.workers or 1,
    )
