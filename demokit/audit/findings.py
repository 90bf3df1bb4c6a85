"""A finding: one check's verdict on some episodes and frames, with a severity and one line of explanation."""

from __future__ import annotations

import dataclasses
from typing import Any

SEVERITIES = ("error", "warning", "info")


@dataclasses.dataclass(frozen=True)
class Finding:
    """``start``/``end`` are inclusive frame indices (None for whole-episode or dataset findings)."""

    check: str
    severity: str
    message: str
    episodes: tuple[int, ...]
    start: int | None = None
    end: int | None = None
    details: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.severity not in SEVERITIES:
            raise ValueError(f"unknown severity {self.severity!r}")

    @property
    def frames(self) -> str:
        if self.start is None:
            return ""
        return str(self.start) if self.end in (None, self.start) else f"{self.start}-{self.end}"

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["episodes"] = list(self.episodes)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Finding:
        names = {f.name for f in dataclasses.fields(cls)}
        kw = {k: v for k, v in d.items() if k in names}
        kw["episodes"] = tuple(kw.get("episodes", ()))
        return cls(**kw)

    def line(self) -> str:
        eps = ", ".join(map(str, self.episodes[:8])) + (" ..." if len(self.episodes) > 8 else "")
        where = f"episode {eps}" if len(self.episodes) == 1 else f"episodes {eps}"
        if self.frames:
            where += f" frame {self.frames}" if self.start == self.end else f" frames {self.frames}"
        return f"{self.severity:<7} {self.check:<16} {where}: {self.message}"


def runs(mask) -> list[tuple[int, int]]:
    """(start, end) inclusive of every run of True in a 1-D boolean array."""
    import numpy as np

    m = np.asarray(mask, dtype=bool)
    if not m.any():
        return []
    d = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    return [(int(s), int(e)) for s, e in zip(starts, ends, strict=True)]
