"""One summary of episode lengths (count, total, min, max, mean, median), for every report that shows one."""

from __future__ import annotations

import dataclasses
import statistics
from collections.abc import Iterable
from typing import Any


@dataclasses.dataclass(frozen=True)
class LengthSummary:
    """Episode lengths in steps; ``min`` ... ``median`` are None when there are no episodes."""

    count: int
    total: int
    min: int | None
    max: int | None
    mean: float | None
    median: float | int | None

    def pick(self, *keys: str, digits: int | None = None) -> dict[str, Any]:
        """The named values in that order, the mean rounded to ``digits`` when given."""
        out = {k: getattr(self, k) for k in keys}
        if digits is not None and out.get("mean") is not None:
            out["mean"] = round(out["mean"], digits)
        return out


def length_summary(lengths: Iterable[int]) -> LengthSummary:
    """The summary of ``lengths`` (any iterable of whole step counts, numpy arrays included)."""
    xs = [int(n) for n in lengths]
    if not xs:
        return LengthSummary(0, 0, None, None, None, None)
    return LengthSummary(len(xs), sum(xs), min(xs), max(xs), sum(xs) / len(xs), statistics.median(xs))


def horizon_warning(s: LengthSummary, horizon: int, of: str = "the policy horizon") -> str | None:
    """One line when the median episode is shorter than a policy's ``horizon`` (``of`` names it): most of
    a diffusion policy's training windows then run past an episode's end, into padding."""
    if not s.count or s.median is None or s.median >= horizon:
        return None
    return (
        f"median episode length {s.median:g} steps is shorter than {of} {horizon} "
        f"({s.count} episodes, {s.min}-{s.max} steps): most training windows are padding"
    )
