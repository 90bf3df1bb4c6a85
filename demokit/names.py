"""The names of the files and folders demokit reads and writes: the only place they are defined.

Directory spec of a workspace (``demokit.workspace``)::

    demokit.toml
    layout.json                                       union layout of the tasks (layout --out, the pipeline)
    demos/<env_id>/<name>/trajectory.h5, trajectory.json, manifest.json      sources, generated, replayed, merged
    demos/<env_id>/<name>/replay_ledger.json                                 a replay's per-episode ledger
    splits/<env_id>/<name>/n<size>-seed<seed>/trajectory.{h5,json}, manifest.json
    splits/<env_id>/<name>/val-seed<seed>/trajectory.{h5,json}, manifest.json   (subsample --val)
    exports/<format>/<env_id>/<name>/<split>/...  (LeRobot root or zarr store), manifest.json, layout.json
    data_cards/<dataset>.md
    audits/<dataset>.json, audits/<dataset>.rrd          audit reports, Rerun recordings
    runs/<run>/manifest.json, checkpoints, reports
"""

from __future__ import annotations

from pathlib import Path

WORKSPACE_FILE = "demokit.toml"
TRAJECTORY_STEM = "trajectory"  # trajectory.h5 + trajectory.json, as ManiSkill names them
MANIFEST_FILE = "manifest.json"
LAYOUT_FILE = "layout.json"
LEDGER_FILE = "replay_ledger.json"  # beside a replay's trajectory: what became of each source episode
SUBDIRS = ("demos", "splits", "exports", "data_cards", "audits", "runs")


def split_dirname(size: int, seed: int) -> str:
    return f"n{size}-seed{seed}"


def val_dirname(seed: int) -> str:
    """The validation set carved from split seed ``seed`` (disjoint from every ``split_dirname(n, seed)``)."""
    return f"val-seed{seed}"


def trajectory_paths(folder: Path) -> tuple[Path, Path]:
    """The ``.h5`` and ``.json`` of the trajectory file in ``folder``."""
    return folder / f"{TRAJECTORY_STEM}.h5", folder / f"{TRAJECTORY_STEM}.json"
