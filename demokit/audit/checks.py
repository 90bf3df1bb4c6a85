"""The audit checks. Each takes whole arrays (no per-frame Python loops) and returns Findings.

Frames: action/step checks index actions (0 .. T-1); state checks index states (0 .. T).
"""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np

from demokit.action_spec import ActionSpec
from demokit.audit.findings import Finding, runs
from demokit.dataset_view import ENV_STATES, EpisodeView
from demokit.lengths import horizon_warning, length_summary
from demokit.seeds import duplicate_seeds

CHECKS = (
    "nan",
    "step_limit",
    "short",
    "median_short",
    "length_outlier",
    "success",
    "idle",
    "saturated",
    "action_jump",
    "gripper_chatter",
    "constant_dim",
    "duplicate_seed",
    "duplicate_data",
    "replay_drift",
)


def _preset_horizon() -> tuple[str, int]:
    """(the preset, its policy horizon) the horizon checks use: the cpu preset's, Diffusion Policy's 16."""
    from demokit.training.presets import HORIZON_PRESET, policy_horizon

    return HORIZON_PRESET, policy_horizon()


@dataclasses.dataclass(frozen=True)
class AuditConfig:
    """Thresholds of the checks (recorded in the audit report)."""

    horizon: int = dataclasses.field(default_factory=lambda: _preset_horizon()[1])  # shorter: fill no window
    outlier_iqr: float = 3.0  # Tukey's far-out fences on episode lengths
    min_episodes_for_outliers: int = 8
    idle_frames: int = 10  # shortest idle run reported
    motion_tol: float = 1e-4  # per-step TCP (m) or joint (rad) motion below which the robot is still
    action_tol: float = 1e-4  # |action| (delta control) or |change of action| (absolute) below: no action
    saturation_frames: int = 5  # consecutive frames at a bound
    jump_factor: float = 6.0  # jump: |change| > factor * dataset's 95th percentile change of that dim
    jump_floor: float = 0.1  # ... and > this fraction of the dim's action range
    chatter_window: int = 10
    chatter_toggles: int = 3  # open/close switches within the window
    drift_tol: float = 0.01  # m: replayed object/robot-root positions vs stored env states

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _one(check, severity, message, ep: EpisodeView, start=None, end=None, **details) -> Finding:
    return Finding(check, severity, message, (ep.episode_id,), start, end, details)


# --- per-episode checks -----------------------------------------------------------------------
def check_nan(ep: EpisodeView) -> list[Finding]:
    arrays = [("actions", ep.actions.values, ep.actions.names)]
    arrays += [(g, s.values, s.names) for g, s in ep.groups.items()]
    if ep.rewards is not None:
        arrays.append(("rewards", ep.rewards[:, None], ["reward"]))
    out = []
    for name, arr, names in arrays:
        if not np.issubdtype(arr.dtype, np.floating):
            continue
        bad = ~np.isfinite(arr)
        if bad.any():
            frames = np.flatnonzero(bad.any(axis=1))
            dims = [names[i] for i in np.flatnonzero(bad.any(axis=0))]
            out.append(
                _one(
                    "nan",
                    "error",
                    f"{name} has NaN/Inf in {len(frames)} frames ({', '.join(dims[:4])})",
                    ep,
                    int(frames[0]),
                    int(frames[-1]),
                    group=name,
                    dims=dims,
                )
            )
    return out


def check_step_limit(ep: EpisodeView, limit: int | None) -> list[Finding]:
    t = ep.num_steps
    if limit is None or t <= limit:
        return []
    msg = f"{t} steps, the env's limit is {limit}: frames {limit}-{t - 1} never happen in evaluation"
    return [_one("step_limit", "warning", msg, ep, limit, t - 1, steps=t, limit=limit)]


def check_short(ep: EpisodeView, horizon: int) -> list[Finding]:
    t = ep.num_steps
    if t >= horizon:
        return []
    msg = f"{t} steps, shorter than the policy horizon {horizon}: it fills no training window"
    return [_one("short", "warning", msg, ep, 0, max(t - 1, 0), steps=t, horizon=horizon)]


def check_success(ep: EpisodeView) -> list[Finding]:
    t = ep.num_steps
    if ep.success is None or not len(ep.success):
        rec = ep.episode.record.success if ep.episode is not None else None
        if rec is None:
            return [_one("success", "warning", "no success flags stored", ep)]
        if rec:
            return []
        return [_one("success", "error", "the episode is marked as failed", ep, t - 1, t - 1)]
    if ep.success[-1]:
        return []
    first = np.flatnonzero(ep.success)
    why = "never succeeds" if not len(first) else f"succeeded at frame {first[0]} but not at the end"
    return [_one("success", "error", f"success is false at the last frame ({why})", ep, t - 1, t - 1)]


def _no_action(ep: EpisodeView, spec: ActionSpec | None, tol: float) -> np.ndarray:
    a = ep.actions.values
    if len(a) == 0:
        return np.zeros(0, dtype=bool)
    change = np.zeros_like(a)
    change[1:] = np.abs(np.diff(a, axis=0))
    change[0] = change[1] if len(a) > 1 else 0
    if spec is not None and spec.dim == a.shape[1] and spec.is_delta:
        arm = spec.arm_dims()
        still = np.abs(a[:, arm]).max(axis=1, initial=0) < tol
        grip = spec.gripper
        if grip is not None:
            still &= change[:, grip].max(axis=1) < tol
        return still
    return change.max(axis=1) < tol


def check_idle(ep: EpisodeView, spec: ActionSpec | None, cfg: AuditConfig) -> list[Finding]:
    m = ep.motion()
    t = ep.num_steps
    if m is None or t == 0:
        return []
    moved = np.ones(t, dtype=bool)  # an action whose next state is not stored counts as moving
    k = min(t, len(m) - 1)
    if k > 0:
        moved[:k] = np.abs(np.diff(m[: k + 1], axis=0)).max(axis=1) > cfg.motion_tol
    idle = ~moved & _no_action(ep, spec, cfg.action_tol)
    out = []
    for s, e in runs(idle):
        if e - s + 1 < cfg.idle_frames:
            continue
        where = "start" if s == 0 else "end" if e == t - 1 else "middle"
        msg = f"{e - s + 1} idle frames at the {where} (the robot does not move and no action is given)"
        out.append(_one("idle", "warning", msg, ep, s, e, where=where, frames=e - s + 1))
    return out


def check_saturated(ep: EpisodeView, spec: ActionSpec | None, cfg: AuditConfig) -> list[Finding]:
    a = ep.actions.values
    if spec is None or spec.dim != a.shape[1] or len(a) == 0:
        return []
    arm = spec.arm_dims()
    low, high = np.asarray(spec.low)[arm], np.asarray(spec.high)[arm]
    eps = 1e-3 * (high - low)
    sat = (a[:, arm] >= high - eps) | (a[:, arm] <= low + eps)
    out = []
    for j in np.flatnonzero(sat.any(axis=0)):
        long = [(s, e) for s, e in runs(sat[:, j]) if e - s + 1 >= cfg.saturation_frames]
        if long:
            s, e = max(long, key=lambda r: r[1] - r[0])
            name = ep.actions.names[arm[j]]
            n = int(sat[:, j].sum())
            msg = (
                f"action {name} sits at its bound for {n} frames (longest run {e - s + 1}): clipped commands"
            )
            out.append(_one("saturated", "warning", msg, ep, s, e, dim=name, frames=n))
    return out


def jump_thresholds(eps: list[EpisodeView], spec: ActionSpec | None, cfg: AuditConfig) -> np.ndarray | None:
    """Per-dimension |change| above which an action jumps, from the whole dataset."""
    diffs = [np.abs(np.diff(e.actions.values, axis=0)) for e in eps if e.num_steps > 1]
    if not diffs:
        return None
    d = np.concatenate(diffs)
    d = np.where(np.isfinite(d), d, 0)
    q = np.percentile(d, 95, axis=0)
    if spec is not None and spec.dim == d.shape[1]:
        rng = np.asarray(spec.high) - np.asarray(spec.low)
    else:
        vals = np.concatenate([e.actions.values for e in eps])
        rng = np.nanmax(vals, axis=0) - np.nanmin(vals, axis=0)
    return np.maximum(cfg.jump_factor * q, cfg.jump_floor * rng)


def check_action_jump(ep: EpisodeView, spec: ActionSpec | None, thresh: np.ndarray | None) -> list[Finding]:
    a = ep.actions.values
    if thresh is None or len(a) < 2:
        return []
    dims = spec.arm_dims() if spec is not None and spec.dim == a.shape[1] else np.arange(a.shape[1])
    d = np.abs(np.diff(a[:, dims], axis=0))
    big = d > thresh[dims]
    out = []
    for j in np.flatnonzero(big.any(axis=0)):
        frames = np.flatnonzero(big[:, j]) + 1  # the frame whose action differs from the one before
        name = ep.actions.names[dims[j]]
        k = int(frames[0])
        msg = (
            f"action {name} jumps by {d[k - 1, j]:.3g} (threshold {thresh[dims[j]]:.3g}) "
            f"at {len(frames)} frame(s)"
        )
        out.append(
            _one("action_jump", "warning", msg, ep, k, int(frames[-1]), dim=name, frames=frames.tolist())
        )
    return out


def check_gripper_chatter(ep: EpisodeView, spec: ActionSpec | None, cfg: AuditConfig) -> list[Finding]:
    a = ep.actions.values
    if spec is None or spec.gripper is None or spec.dim != a.shape[1] or len(a) < 2:
        return []
    g = spec.gripper.start
    mid = (spec.low[g] + spec.high[g]) / 2
    closed = a[:, g] < mid
    toggles = np.flatnonzero(closed[1:] != closed[:-1]) + 1
    n = cfg.chatter_toggles
    if len(toggles) < n:
        return []
    span = toggles[n - 1 :] - toggles[: len(toggles) - n + 1]
    hits = np.flatnonzero(span < cfg.chatter_window)
    if not len(hits):
        return []
    i = int(hits[0])
    s, e = int(toggles[i]), int(toggles[i + n - 1])
    msg = f"the gripper switches open/closed {len(toggles)} times, {n} within {e - s + 1} frames"
    return [_one("gripper_chatter", "warning", msg, ep, s, e, toggles=toggles.tolist())]


# --- dataset checks ---------------------------------------------------------------------------
def check_median_short(eps: list[EpisodeView], horizon: int) -> list[Finding]:
    """The dataset's median episode shorter than the policy horizon: most training windows are padding."""

    preset, preset_horizon = _preset_horizon()
    of = f"the {preset} preset's policy horizon" if horizon == preset_horizon else "the policy horizon"
    msg = horizon_warning(length_summary(e.num_steps for e in eps), horizon, of)
    if msg is None:
        return []
    ids = tuple(e.episode_id for e in eps)
    return [Finding("median_short", "warning", msg, ids, details={"horizon": horizon})]


def check_length_outliers(eps: list[EpisodeView], cfg: AuditConfig) -> list[Finding]:
    """Tukey's far-out fences on episode lengths: beyond ``outlier_iqr`` interquartile ranges of the quartiles.

    The spread used is at least 10% of the median, so a tight set of lengths does not flag small differences.
    """
    if len(eps) < cfg.min_episodes_for_outliers:
        return []
    lengths = np.array([e.num_steps for e in eps], dtype=float)
    q1, med, q3 = np.percentile(lengths, [25, 50, 75])
    spread = max(q3 - q1, 0.1 * med)
    lo, hi = q1 - cfg.outlier_iqr * spread, q3 + cfg.outlier_iqr * spread
    out = []
    for e, t in zip(eps, lengths, strict=True):
        if t < lo or t > hi:
            kind = "long" if t > hi else "short"
            msg = f"{int(t)} steps is an outlier ({kind}; median {med:g}, typical range {lo:.0f}-{hi:.0f})"
            out.append(_one("length_outlier", "info", msg, e, steps=int(t), median=float(med)))
    return out


def check_constant_dims(eps: list[EpisodeView]) -> list[Finding]:
    """Dimensions of actions and observations that never change in the whole dataset (pads excluded)."""
    if not eps:
        return []
    out = []
    groups = [("actions", [e.actions for e in eps])]
    for g in eps[0].groups:
        if g != ENV_STATES and all(g in e.groups for e in eps):
            groups.append((g, [e.groups[g] for e in eps]))
    ids = tuple(e.episode_id for e in eps)
    for name, series in groups:
        vals = np.concatenate([s.values for s in series])
        if not len(vals):
            continue
        with np.errstate(invalid="ignore"):
            spread = np.nanmax(vals, axis=0) - np.nanmin(vals, axis=0)
        const = np.flatnonzero(spread <= 1e-9 * (1 + np.nanmax(np.abs(vals), axis=0)))
        if len(const):
            dims = [series[0].names[i] for i in const]
            msg = f"{name}: {len(dims)} dimension(s) never change ({', '.join(dims[:6])})"
            out.append(Finding("constant_dim", "info", msg, ids, None, None, {"group": name, "dims": dims}))
    return out


def check_duplicate_seeds(eps: list[EpisodeView]) -> list[Finding]:

    dups = duplicate_seeds((e.episode_id, e.seed) for e in eps if isinstance(e.seed, int) and not e.copy)
    return [
        Finding(
            "duplicate_seed",
            "warning",
            f"reset seed {seed} is used by {len(ids)} episodes (the same initial state twice)",
            tuple(ids),
            details={"seed": seed},
        )
        for seed, ids in dups.items()
    ]


def data_digest(ep: EpisodeView) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(ep.actions.values, dtype=np.float64).tobytes())
    for g in sorted(ep.groups):
        h.update(np.ascontiguousarray(ep.groups[g].values, dtype=np.float64).tobytes())
    return h.hexdigest()


def check_duplicate_data(eps: list[EpisodeView]) -> list[Finding]:
    by: dict[str, list[int]] = {}
    for e in eps:
        if not e.copy:  # deliberate repeats (export mixtures) are not duplicates
            by.setdefault(data_digest(e), []).append(e.episode_id)
    return [
        Finding(
            "duplicate_data",
            "error",
            f"{len(ids)} episodes hold identical actions and states",
            tuple(ids),
            details={"sha256": d},
        )
        for d, ids in by.items()
        if len(ids) > 1
    ]
