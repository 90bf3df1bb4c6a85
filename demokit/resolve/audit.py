"""Where ``demokit audit`` writes a dataset's report, and which report ``demokit card`` and ``demokit export``
summarize: ``audits/<dataset>.json`` of the workspace holding the dataset, else of the working folder's."""

from __future__ import annotations

from pathlib import Path

from demokit.audit.report_file import report_path_in
from demokit.workspace import Workspace, find_workspace


def dataset_workspace(path: Path | str) -> Workspace | None:
    """The workspace holding the dataset ``path`` (a folder or a file), else the working folder's, else None."""
    p = Path(path).resolve()
    return find_workspace(p if p.is_dir() else p.parent) or find_workspace()


def report_path(path: Path | str) -> Path | None:
    """``audits/<dataset>.json`` of ``dataset_workspace(path)``, or None outside every workspace."""
    ws = dataset_workspace(path)
    return report_path_in(ws, path) if ws is not None else None
