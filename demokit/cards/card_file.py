"""Which manifest a dataset's card is rendered from, where the card goes, and writing it (``demokit card``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from demokit.atomic import atomic_file, check_writable
from demokit.audit.report_file import dataset_name, report_path_in
from demokit.cards.raw import raw_manifest
from demokit.cards.render import DEFAULT_LICENSE, render_card
from demokit.errors import BadInput
from demokit.manifest import Manifest, manifest_beside
from demokit.outguard import releases_claims
from demokit.portable import base_for
from demokit.workspace import enclosing_workspace

CARD_FILE = "README.md"


def dataset_manifest(dataset_path: Path | str) -> Manifest:
    p = Path(dataset_path)
    if not p.exists():
        raise BadInput(f"{p}: no such file or directory")
    m = manifest_beside(p)
    if m is None and p.is_file() and p.suffix in (".h5", ".json"):
        return raw_manifest(p)  # a ManiSkill file of unknown provenance: what the file says
    if m is None:
        folder = p if p.is_dir() else p.parent
        raise BadInput(
            f"{folder}: no manifest.json: a card is rendered from the manifests demokit writes "
            "(or give a ManiSkill trajectory .h5 itself)"
        )
    return m


def find_audit(report: Path | None) -> dict[str, Any] | None:
    """The audit report at ``report``, if one was written there."""
    if report is None or not report.is_file():
        return None
    try:
        return json.loads(report.read_text())
    except (OSError, ValueError):
        return None


def workspace_audit(dataset_path: Path | str) -> Path | None:
    """``audits/<dataset>.json`` of the workspace holding ``dataset_path``, None outside one (the command's
    working folder is the resolve layer's: ``demokit.resolve.audit.report_path``)."""

    p = Path(dataset_path).resolve()
    ws = enclosing_workspace(p if p.is_dir() else p.parent)
    return report_path_in(ws, p) if ws is not None else None


def default_card_path(dataset_path: Path | str) -> Path:

    p = Path(dataset_path).resolve()
    folder = p if p.is_dir() else p.parent
    ws = enclosing_workspace(folder)
    if ws is not None:
        return ws.card_path(dataset_name(p, ws.root))
    return folder / CARD_FILE


def card_text(
    dataset_path: Path | str,
    audit_file: Path | None = None,
    license: str = DEFAULT_LICENSE,
    named: Path | str | None = None,
) -> str:
    """The card of ``dataset_path``; ``named``: the folder it will be renamed to (an export being written);
    ``audit_file``: the audit report it summarizes (default: the one of the workspace holding it)."""

    m = dataset_manifest(dataset_path)
    p = Path(named or dataset_path).resolve()
    folder = p if named is not None or p.is_dir() else p.parent
    ws = enclosing_workspace(folder)
    name = dataset_name(p, ws.root if ws else None)
    m = portable_manifest(m, folder)
    audit = find_audit(audit_file if audit_file is not None else workspace_audit(p))
    return render_card(m, audit, name=name, license=license)


def portable_manifest(m: Manifest, folder: Path) -> Manifest:
    """``m`` with its paths relative to the workspace or the dataset's folder (older manifests recorded
    absolute paths; demokit.portable)."""

    base = base_for(folder)
    data = base.tree(m.as_parent())
    data["paths"] = m.paths or base.kind
    return Manifest.from_dict(data)


def card_inside(tmp: Path, folder: Path, audit_file: Path | None = None) -> Path | None:
    """Write the card of the dataset being written in ``tmp`` (to be renamed to ``folder``) as
    ``tmp/README.md``, before the rename; None inside a workspace, whose cards live in data_cards/."""
    if enclosing_workspace(folder.parent) is not None:
        return None
    (tmp / CARD_FILE).write_bytes(card_text(tmp, audit_file, named=folder).encode())
    return folder / CARD_FILE


@releases_claims
def write_card(
    dataset_path: Path | str,
    out: Path | str | None = None,
    force: bool = False,
    audit_file: Path | None = None,
    license: str = DEFAULT_LICENSE,
) -> Path:
    """Render the card of ``dataset_path`` and write it atomically; returns its path (``audit_file``: the
    audit report it summarizes, default the one of the workspace holding the dataset)."""

    target = Path(out) if out is not None else default_card_path(dataset_path)
    folder = Path(dataset_path) if Path(dataset_path).is_dir() else Path(dataset_path).parent
    check_writable(target, force, [dataset_path], allow=[folder / CARD_FILE])  # its own card may be inside
    text = card_text(dataset_path, audit_file, license)
    with atomic_file(target, force=force) as tmp:
        tmp.write_bytes(text.encode())
    return target
