"""Which format a dataset path is in, told from its files alone (no reader opened), and what every reader
offers (``Source``)."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from demokit.episode import Episode

EXPORT_FORMATS = ("lerobot", "zarr")


def is_lerobot(p: Path) -> bool:
    """A LeRobot dataset folder: it has ``meta/info.json``."""
    return p.is_dir() and (p / "meta" / "info.json").is_file()


def is_zarr(p: Path) -> bool:
    """A zarr replay buffer: a ``.zgroup`` with ``meta/`` or ``data/``."""
    return p.is_dir() and (p / ".zgroup").is_file() and ((p / "meta").is_dir() or (p / "data").is_dir())


def is_maniskill(p: Path) -> bool:
    """A ManiSkill trajectory (``.h5``/``.json``) or a folder holding one."""
    return p.suffix in (".h5", ".json") or (p.is_dir() and any(p.glob("*.h5")))


def export_format(path: Path | str) -> str | None:
    """ "lerobot" or "zarr" for an export folder, else None."""
    p = Path(path)
    return "lerobot" if is_lerobot(p) else "zarr" if is_zarr(p) else None


@runtime_checkable
class Source(Protocol):
    """What ``open_source`` returns, whatever the format: episodes in order, their lengths, the env."""

    format: str

    @property
    def env_id(self) -> str: ...

    @property
    def ids(self) -> list[int]: ...

    def __len__(self) -> int: ...

    def lengths(self) -> np.ndarray: ...

    def episodes(self, ids: Iterable[int] | None = None, **kw: Any) -> Iterator[Episode]: ...

    def obs_shapes(self) -> dict[str, tuple[int, ...]]: ...

    def close(self) -> None: ...

    def __enter__(self) -> Source: ...

    def __exit__(self, *exc: object) -> None: ...
