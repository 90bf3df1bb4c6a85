"""The sources and outputs of ``demokit subsample`` and ``demokit merge``: explicit, or the workspace's.

- ``demokit subsample`` with no PATH in a workspace splits every ``demos/<env_id>/<name>/`` folder that holds a
  ``trajectory.h5``, each into ``splits/<env_id>/<name>/n<size>-seed<seed>/``.
- With a PATH but no ``--out``: a workspace demo folder maps to its ``splits/<env_id>/<name>``; any other file
  to ``splits/<env_id>/<name>`` with ``name`` its folder's name (``.../motionplanning/trajectory.h5`` ->
  ``motionplanning``) or its stem.
- ``demokit merge`` with no ``--out`` in a workspace writes ``demos/<env_id>/merged``.
"""

from __future__ import annotations

from pathlib import Path

from demokit.errors import BadInput
from demokit.formats.maniskill.read import read_env_info, trajectory_pair
from demokit.names import TRAJECTORY_STEM
from demokit.workspace import Workspace, find_workspace


def workspace_demos(ws: Workspace) -> list[tuple[str, str, Path]]:
    """(env_id, name, folder) of every ``demos/<env_id>/<name>`` holding a trajectory, sorted."""
    found = []
    for h5 in sorted(ws.dir("demos").glob(f"*/*/{TRAJECTORY_STEM}.h5")):
        folder = h5.parent
        found.append((folder.parent.name, folder.name, folder))
    return found


def source_name(path: Path | str) -> str:
    h5, _ = trajectory_pair(path)
    return h5.parent.name if h5.stem == TRAJECTORY_STEM else h5.stem


def split_root_for(ws: Workspace, path: Path | str) -> Path:
    """``splits/<env_id>/<name>`` for a source file, as the directory spec names it."""
    h5, _ = trajectory_pair(path)
    demos = ws.dir("demos").resolve()
    folder = h5.resolve().parent
    if folder.parent.parent == demos:
        return ws.split_root(folder.parent.name, folder.name)
    return ws.split_root(read_env_info(h5)["env_id"], source_name(h5))


def subsample_jobs(path: str | Path | None, out: str | Path | None) -> list[tuple[Path, Path]]:
    """(source, output root) pairs for ``demokit subsample [PATH] [--out DIR]``."""
    ws = find_workspace()
    if path is not None:
        if out is not None:
            return [(Path(path), Path(out))]
        if ws is None:
            raise BadInput("demokit subsample: give `out` DIR (or run inside a workspace)")
        return [(Path(path), split_root_for(ws, path))]
    if ws is None:
        raise BadInput("demokit subsample: give PATH and `out` (or run inside a workspace)")
    demos = workspace_demos(ws)
    if not demos:
        raise BadInput(
            f"{ws.dir('demos')}: no demos/<env>/<name>/{TRAJECTORY_STEM}.h5 yet; run `demokit replay` "
            "first or give PATH"
        )
    if out is not None:
        return [(folder, Path(out) / env / name) for env, name, folder in demos]
    return [(folder, ws.split_root(env, name)) for env, name, folder in demos]


def merge_out(paths: list[str | Path], out: str | Path | None) -> Path:
    """``demokit merge``'s output: ``out``, or ``demos/<env_id>/merged`` inside a workspace."""
    if len(paths) < 2:
        raise BadInput("demokit merge: give at least two trajectory files")
    if out is not None:
        return Path(out)
    ws = find_workspace()
    if ws is None:
        raise BadInput("demokit merge: give `out` DIR (or run inside a workspace)")
    return ws.demo_dir(read_env_info(paths[0])["env_id"], "merged")
