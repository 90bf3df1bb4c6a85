"""Where ``demokit study`` keeps a study: ``--out``, else ``runs/study-<name>`` of the workspace holding the
config, else ``runs/study-<name>`` beside the config."""

from __future__ import annotations

from pathlib import Path

from demokit.study.config import StudyConfig
from demokit.workspace import find_workspace


def study_out(cfg: StudyConfig, out: Path | str | None) -> Path:
    if out:
        return Path(out)
    ws = find_workspace(cfg.path.parent)
    return (ws.dir("runs") if ws else cfg.path.parent / "runs") / f"study-{cfg.name}"
