"""Whether a path is a ManiSkill trajectory, told from the path alone (no file opened)."""

from __future__ import annotations

from pathlib import Path


def is_maniskill(p: Path) -> bool:
    """A ManiSkill trajectory (``.h5``/``.json``) or a folder holding one."""
    return p.suffix in (".h5", ".json") or (p.is_dir() and any(p.glob("*.h5")))
