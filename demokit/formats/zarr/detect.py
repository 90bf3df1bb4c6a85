"""Whether a path is a zarr replay buffer, told from its files alone (no reader opened)."""

from __future__ import annotations

from pathlib import Path


def is_zarr(p: Path) -> bool:
    """A zarr replay buffer: a ``.zgroup`` with ``meta/`` or ``data/``."""
    return p.is_dir() and (p / ".zgroup").is_file() and ((p / "meta").is_dir() or (p / "data").is_dir())
