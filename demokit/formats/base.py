"""What every format's reader offers (``Source``), and what the registry (``demokit.registry.FORMATS``) knows
of a format (``Format``): each format's folder (``formats/<name>/``) holds its detector (``detect``), reader
(``read``) and writer (``write``)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from demokit.episode import Episode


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


@dataclasses.dataclass(frozen=True)
class Format:
    """A format in the registry: its name, its detector (told from the files alone) and its opener."""

    name: str
    detect: Callable[[Path], bool]
    open: Callable[[Path], Source]
