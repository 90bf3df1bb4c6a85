"""The statistics of studies/report.py, on plain sequences of seed-level (or episode-level) values: bootstrap
intervals over seeds, Welch's t-test, an exact permutation test, Holm's correction, Hedges' g, Wilson
intervals, Kaplan-Meier medians of censored steps-to-threshold, Levene's and Brown-Forsythe's variance
tests and their simulated power, and the normalized area under a learning curve.

It lives beside report.py, not in the demokit package: it serves the analysis of the committed study
results only (no demokit command uses it), and it needs scipy, which demokit does not declare.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Sequence

import numpy as np
from scipy import stats as sps

RESAMPLES = 10_000  # bootstrap resamples
LEVEL = 0.95
Z95 = 1.959963984540054  # the standard normal's 97.5% quantile
MAX_EXACT = 200_000  # relabelings enumerated by the permutation test before it samples instead


def _interval(samples: np.ndarray, level: float) -> tuple[float, float]:
    tail = 100 * (1 - level) / 2
    lo, hi = np.percentile(samples, [tail, 100 - tail])
    return float(lo), float(hi)


def bootstrap_mean_ci(
    x: Sequence[float], seed: int, resamples: int = RESAMPLES, level: float = LEVEL
) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean of ``x`` (the seeds of one condition resampled)."""
    x = np.asarray(x, dtype=float)
    idx = np.random.default_rng(seed).integers(0, len(x), size=(resamples, len(x)))
    return _interval(x[idx].mean(axis=1), level)


def bootstrap_diff_ci(
    a: Sequence[float], b: Sequence[float], seed: int, resamples: int = RESAMPLES, level: float = LEVEL
) -> tuple[float, float]:
    """Percentile bootstrap interval of mean(a) - mean(b), stratified: each condition's seeds resampled
    independently of the other's."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    rng = np.random.default_rng(seed)
    ia = rng.integers(0, len(a), size=(resamples, len(a)))
    ib = rng.integers(0, len(b), size=(resamples, len(b)))
    return _interval(a[ia].mean(axis=1) - b[ib].mean(axis=1), level)


def bootstrap_ratio_ci(
    num: Sequence[float], den: Sequence[float], seed: int, resamples: int = RESAMPLES, level: float = LEVEL
) -> tuple[float, float] | None:
    """Percentile bootstrap interval of mean(num) / mean(den) over paired values (one pair per seed, the
    pairs resampled together); resamples whose mean(den) is 0 are left out (None: all of them)."""
    num, den = np.asarray(num, dtype=float), np.asarray(den, dtype=float)
    idx = np.random.default_rng(seed).integers(0, len(num), size=(resamples, len(num)))
    top, bottom = num[idx].mean(axis=1), den[idx].mean(axis=1)
    ok = bottom > 0
    return _interval(top[ok] / bottom[ok], level) if ok.any() else None


def welch(a: Sequence[float], b: Sequence[float]) -> dict[str, float | None]:
    """Welch's two-sided t-test of mean(a) = mean(b); t, df, p are None when both samples are constant."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if len(a) < 2 or len(b) < 2 or (np.ptp(a) == 0 and np.ptp(b) == 0):
        return {"t": None, "df": None, "p": None}
    with warnings.catch_warnings():  # one constant sample (sd 0) is fine; scipy warns of lost precision
        warnings.filterwarnings("ignore", "Precision loss", RuntimeWarning)
        r = sps.ttest_ind(a, b, equal_var=False)
    return {"t": float(r.statistic), "df": float(r.df), "p": float(r.pvalue)}


def permutation_test(
    a: Sequence[float],
    b: Sequence[float],
    seed: int = 0,
    max_exact: int = MAX_EXACT,
    resamples: int = RESAMPLES,
) -> dict[str, float | int | bool]:
    """Two-sided permutation test of the difference of means: the share of relabelings of the pooled values
    (the observed one included) whose |mean difference| is at least the observed one. Exact (every
    relabeling, C(na+nb, na) of them) when there are at most ``max_exact``, else ``resamples`` random ones
    (p = (hits + 1) / (resamples + 1))."""
    pooled = np.asarray([*a, *b], dtype=float)
    na, n = len(a), len(pooled)
    observed = abs(pooled[:na].mean() - pooled[na:].mean())
    eps = 1e-12 * max(1.0, observed)
    total, count = pooled.sum(), math.comb(n, na)
    if count <= max_exact:
        groups = np.array(list(itertools.combinations(range(n), na)))
        sa = pooled[groups].sum(axis=1)
        diffs = np.abs(sa / na - (total - sa) / (n - na))
        return {"p": float(np.mean(diffs >= observed - eps)), "exact": True, "relabelings": count}
    rng = np.random.default_rng(seed)
    hits = 0
    for _ in range(resamples):
        perm = rng.permutation(pooled)
        hits += abs(perm[:na].mean() - perm[na:].mean()) >= observed - eps
    return {"p": (hits + 1) / (resamples + 1), "exact": False, "relabelings": resamples}


def holm(ps: Sequence[float | None]) -> list[float | None]:
    """Holm-adjusted p-values in the input order. A missing p (None) stays None but counts in the family
    size (conservative)."""
    m = len(ps)
    order = sorted((i for i, p in enumerate(ps) if p is not None), key=lambda i: ps[i])
    out: list[float | None] = [None] * m
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * ps[i]))
        out[i] = running
    return out


def hedges_g(a: Sequence[float], b: Sequence[float]) -> float | None:
    """(mean(a) - mean(b)) / pooled sd, times the small-sample correction 1 - 3 / (4 (na + nb) - 9); None
    when the pooled sd is 0."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    na, nb = len(a), len(b)
    if na < 2 or nb < 2:
        return None
    sp = math.sqrt(((na - 1) * a.var(ddof=1) + (nb - 1) * b.var(ddof=1)) / (na + nb - 2))
    if sp == 0:
        return None
    return float((a.mean() - b.mean()) / sp * (1 - 3 / (4 * (na + nb) - 9)))


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n."""
    if n == 0:
        return 0.0, 1.0
    p, z2 = k / n, z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def km_median(times: Sequence[float], reached: Sequence[bool]) -> float | None:
    """Kaplan-Meier median of event times with right-censoring: ``times[i]`` is when run i reached the
    threshold (``reached[i]``) or the last step it was seen not to (censored; a run censored at an event's
    time still counts as at risk then). The first event time where the survival falls to 0.5 or below;
    None when it never does (the median is beyond the last step observed)."""
    survival = 1.0
    for t in sorted({t for t, r in zip(times, reached, strict=True) if r}):
        at_risk = sum(1 for u in times if u >= t)
        events = sum(1 for u, r in zip(times, reached, strict=True) if r and u == t)
        survival *= 1 - events / at_risk
        if survival <= 0.5:
            return float(t)
    return None


CENTERS = ("median", "mean")  # Brown-Forsythe (robust, conservative with few seeds); Levene's original


def levene(groups: Sequence[Sequence[float]], center: str = "median") -> dict[str, float | None]:
    """Levene's test of equal variances, centred on the group medians (Brown-Forsythe) or means; None when
    a group has fewer than two values or every group is constant (no spread to compare)."""
    if len(groups) < 2 or any(len(g) < 2 for g in groups):
        return {"W": None, "p": None}
    if all(np.ptp(np.asarray(g, dtype=float)) == 0 for g in groups):
        return {"W": None, "p": None}
    r = sps.levene(*groups, center=center)
    return {"W": float(r.statistic), "p": float(r.pvalue)}


def levene_w(groups: Sequence[np.ndarray], center: str = "median") -> np.ndarray:
    """Levene's W of many data sets at once: ``groups[j]`` holds group j of every data set, shape
    (data sets, n_j); the one-way ANOVA F of |x - the group's centre|."""
    middle = np.median if center == "median" else np.mean
    z = [np.abs(g - middle(g, axis=1, keepdims=True)) for g in groups]
    sizes = np.array([g.shape[1] for g in groups])
    total, k = sizes.sum(), len(groups)
    means = np.stack([zj.mean(axis=1) for zj in z], axis=1)  # (data sets, k)
    grand = (means * sizes).sum(axis=1, keepdims=True) / total
    between = ((means - grand) ** 2 * sizes).sum(axis=1)
    within = sum(((zj - zj.mean(axis=1, keepdims=True)) ** 2).sum(axis=1) for zj in z)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (total - k) * between / ((k - 1) * within)


def levene_power(
    sizes: Sequence[int],
    ratio: float,
    center: str = "median",
    sims: int = 10_000,
    alpha: float = 0.05,
    seed: int = 0,
) -> float:
    """Simulated power of ``levene`` at level ``alpha`` for normal groups of these sizes whose sds grow
    geometrically from 1 (first group) to ``ratio`` (last group)."""
    rng = np.random.default_rng(seed)
    k = len(sizes)
    sds = [ratio ** (j / (k - 1)) for j in range(k)] if k > 1 else [1.0]
    groups = [rng.normal(0.0, sd, (sims, n)) for sd, n in zip(sds, sizes, strict=True)]
    p = sps.f.sf(levene_w(groups, center), k - 1, sum(sizes) - k)
    return float(np.mean(np.nan_to_num(p, nan=1.0) < alpha))


def normalized_auc(steps: Sequence[float], values: Sequence[float]) -> float | None:
    """Trapezoid area under values-vs-steps divided by the step range (a mean success over training);
    None with fewer than two steps."""
    if len(steps) < 2:
        return None
    s, v = np.asarray(steps, dtype=float), np.asarray(values, dtype=float)
    return float(np.trapezoid(v, s) / (s[-1] - s[0]))
