"""Episode sources: every reader yields the same Episodes, keyed by format."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from demokit.errors import BadInput
from demokit.sources.formats import Source, export_format, is_lerobot, is_maniskill, is_zarr
from demokit.sources.maniskill import ManiSkillSource

__all__ = ["Source", "check_readable", "claimed", "export_format", "open_source", "register_source"]

# format -> (detector, opener); a new format registers here.
_SOURCES: dict[str, tuple[Callable[[Path], bool], Callable[[Path], Source]]] = {}


def register_source(fmt: str, detect: Callable[[Path], bool], opener: Callable[[Path], Source]) -> None:
    _SOURCES[fmt] = (detect, opener)


def check_readable(path: Path | str) -> bool:
    """Open and close the dataset at ``path`` when a format claims it (BadInput if it is broken);
    False when no format does (e.g. a folder holding only manifests)."""
    p = Path(path)
    for detect, opener in _SOURCES.values():
        if p.exists() and detect(p):
            opener(p).close()
            return True
    return False


def claimed(path: Path | str) -> bool:
    """Whether a format reads ``path`` (it exists and a detector claims it)."""
    p = Path(path)
    return p.exists() and any(detect(p) for detect, _ in _SOURCES.values())


def open_source(path: Path | str) -> Source:
    """Open any supported dataset path as an Episode source."""
    p = Path(path)
    if not p.exists() and not p.with_suffix(".h5").exists():
        raise BadInput(f"{p}: no such file or directory")
    for detect, opener in _SOURCES.values():
        if detect(p):
            return opener(p)
    raise BadInput(
        f"{p}: not a dataset demokit can read (ManiSkill .h5/.json, LeRobot export or zarr export)"
    )


def _open_maniskill(p: Path) -> ManiSkillSource:
    from demokit.validation import open_consistent

    return open_consistent(p)


register_source("maniskill", is_maniskill, _open_maniskill)


def _open_lerobot(p: Path) -> Source:
    from demokit.sources.lerobot import LeRobotSource

    return LeRobotSource(p)


def _open_zarr(p: Path) -> Source:
    from demokit.sources.zarr_store import ZarrSource

    return ZarrSource(p)


register_source("lerobot", is_lerobot, _open_lerobot)
register_source("zarr", is_zarr, _open_zarr)
