"""Whether a path is a LeRobot dataset, told from its files alone (no reader opened)."""

from __future__ import annotations

from pathlib import Path


def is_lerobot(p: Path) -> bool:
    """A LeRobot dataset folder: it has ``meta/info.json``."""
    return p.is_dir() and (p / "meta" / "info.json").is_file()
