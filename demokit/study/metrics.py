"""The reference work's metrics over success-vs-step curves: saturation success (best over training) and
steps to reach a success threshold, as mean and spread over seeds per condition."""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from typing import Any

Curve = Sequence[tuple[int, float]]  # (training step, success rate), by step


def saturation(curve: Curve) -> float | None:
    """Best success rate over training."""
    return max((s for _, s in curve), default=None)


def steps_to_threshold(curve: Curve, threshold: float) -> int | None:
    """First evaluated step whose success reaches ``threshold`` (None: never)."""
    return next((step for step, s in sorted(curve) if s >= threshold), None)


def _mean_sd(xs: list[float]) -> tuple[float | None, float | None]:
    if not xs:
        return None, None
    return statistics.fmean(xs), statistics.stdev(xs) if len(xs) > 1 else 0.0


def condition_metrics(curves: dict[int, Curve], threshold: float) -> dict[str, Any]:
    """Metrics of one condition from its per-seed curves."""
    sats = [s for s in (saturation(c) for c in curves.values()) if s is not None]
    reach = [t for t in (steps_to_threshold(c, threshold) for c in curves.values()) if t is not None]
    sat_mean, sat_sd = _mean_sd(sats)
    st_mean, st_sd = _mean_sd([float(t) for t in reach])
    return {
        "seeds": len(curves),
        "saturation_mean": sat_mean,
        "saturation_sd": sat_sd,
        "steps_to_threshold_mean": st_mean,
        "steps_to_threshold_sd": st_sd,
        "reached_threshold": f"{len(reach)}/{len(curves)}",
    }


def mean_curve(curves: dict[int, Curve]) -> tuple[list[int], list[float], list[float]]:
    """(steps, mean, sd) over seeds at the steps every seed was evaluated at."""
    per_step: dict[int, list[float]] = {}
    for c in curves.values():
        for step, s in c:
            per_step.setdefault(step, []).append(s)
    steps = sorted(k for k, v in per_step.items() if len(v) == len(curves))
    means = [statistics.fmean(per_step[s]) for s in steps]
    sds = [statistics.stdev(per_step[s]) if len(per_step[s]) > 1 else 0.0 for s in steps]
    return steps, means, sds


def fmt(x: float | None, digits: int = 2) -> str:
    return "-" if x is None else f"{x:.{digits}f}"
