"""Episode sources: every reader yields the same Episodes, keyed by format."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from demokit.errors import BadInput
from demokit.sources.maniskill import ManiSkillSource

# format -> (detector, opener); later formats (lerobot, zarr) register here.
_SOURCES: dict[str, tuple[Callable[[Path], bool], Callable[[Path], Any]]] = {}


def register_source(fmt: str, detect: Callable[[Path], bool], opener: Callable[[Path], Any]) -> None:
    _SOURCES[fmt] = (detect, opener)


def _is_maniskill(p: Path) -> bool:
    return p.suffix in (".h5", ".json") or (p.is_dir() and any(p.glob("*.h5")))


def check_readable(path: Path | str) -> bool:
    """Open and close the dataset at ``path`` when a format claims it (BadInput if it is broken);
    False when no format does (e.g. a folder holding only manifests)."""
    p = Path(path)
    for detect, opener in _SOURCES.values():
        if p.exists() and detect(p):
            src = opener(p)
            if hasattr(src, "close"):
                src.close()
            return True
    return False


def export_format(path: Path | str) -> str | None:
    """ "lerobot" or "zarr" for an export folder, else None."""
    p = Path(path)
    return "lerobot" if _is_lerobot(p) else "zarr" if _is_zarr(p) else None


def claimed(path: Path | str) -> bool:
    """Whether a format reads ``path`` (it exists and a detector claims it)."""
    p = Path(path)
    return p.exists() and any(detect(p) for detect, _ in _SOURCES.values())


def open_source(path: Path | str) -> Any:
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


register_source("maniskill", _is_maniskill, _open_maniskill)


def _open_lerobot(p: Path) -> Any:
    from demokit.sources.lerobot import LeRobotSource

    return LeRobotSource(p)


def _open_zarr(p: Path) -> Any:
    from demokit.sources.zarr_store import ZarrSource

    return ZarrSource(p)


def _is_lerobot(p: Path) -> bool:
    return p.is_dir() and (p / "meta" / "info.json").is_file()


def _is_zarr(p: Path) -> bool:
    return p.is_dir() and (p / ".zgroup").is_file() and ((p / "meta").is_dir() or (p / "data").is_dir())


register_source("lerobot", _is_lerobot, _open_lerobot)
register_source("zarr", _is_zarr, _open_zarr)
