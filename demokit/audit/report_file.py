"""Where a dataset's audit report goes (``audits/<dataset>.json`` in a workspace), and writing and reading it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

from demokit.atomic import atomic_file
from demokit.audit.report import AuditReport
from demokit.errors import BadInput
from demokit.manifest import json_default

if TYPE_CHECKING:
    from demokit.workspace import Workspace


def dataset_name(path: Path | str, root: Path | None = None) -> str:
    """A dataset's name for workspace files: its folder relative to the workspace, joined with '-'."""
    p = Path(path).resolve()
    folder = p.parent if p.suffix in (".h5", ".json") else p
    if root is not None:
        try:
            parts = folder.relative_to(Path(root).resolve()).parts
            if parts and parts[0] in ("demos", "splits", "exports"):
                parts = parts[1:]
            if parts:
                return "-".join(parts)
        except ValueError:
            pass
    return folder.name


def report_path_in(ws: Workspace, path: Path | str) -> Path:
    """``audits/<dataset>.json`` of ``ws`` for the dataset ``path`` (``demokit.resolve.audit`` picks ``ws``)."""
    p = Path(path).resolve()
    return ws.audit_path(dataset_name(p, ws.root))


def write_report(report: AuditReport, out: Path | str, force: bool = False) -> Path:

    out = Path(out)
    with atomic_file(out, force=force, inputs=[report.path]) as tmp:
        tmp.write_text(json.dumps(report.to_dict(), indent=2, default=json_default) + "\n")
    return out


def read_report(path: Path | str) -> AuditReport:
    try:
        return AuditReport.from_dict(json.loads(Path(path).read_text()))
    except (OSError, ValueError, KeyError) as e:
        raise BadInput(f"{path}: not a readable demokit audit report ({e})") from e
