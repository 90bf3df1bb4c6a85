"""Whether demos of one env come from one kind of demonstrator: per source, the median episode length, the
per-dimension action range, the share of arm action values at the control mode's bounds (saturation) and the
mean step-to-step action change (smoothness); ``compare`` says which of them differ past a threshold.

A policy trained on demonstrators that move at different paces, or command moves of different sizes, learns
less than on either alone: the main job's PushCube policy scored 62% trained on recorded and scripted demos
merged, 84% on the recorded ones alone (BENCHMARKS.md, commits 3476e31 and 4acdc0f). ``demokit merge`` and ``demokit export`` warn (one
line) and record the comparison in their manifests; ``demokit audit`` reports one dataset's numbers.

The gripper is left out of the range compared, saturation and smoothness: its command is open or closed, at a
bound by design. Ranges are compared under delta and velocity control only: an absolute target's range is where
the task puts the robot (under pd_joint_pos it moves by 43% of the bounds between subsets of one recorded file).

What the thresholds rest on, PushCube-v1 under pd_ee_delta_pos: its 120 recorded motion-planning demos, replayed,
give a median of 68 steps, arm actions -0.33..0.25, 0% at a bound and a mean step change of 0.004 of the bounds'
range; 30 smooth scripted demos (the default expert) 59.5 steps, -0.30..0.25, 0%, 0.005 (alike); 30 fast scripted
demos 9 steps, -1..1, 12.5%, 0.070 (all four measures differ). Random subsets of 1-5 episodes of one recorded file
stay within 2x in median length (PickCube's demos span 49-99 steps), 1.6x in step change and 12% of the bounds in
range.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from demokit.action_spec import ActionSpec, action_spec
from demokit.errors import BadInput
from demokit.outpaths import shown

LENGTH_RATIO = 2.0  # median lengths 2x apart: two paces (single episodes of one recorded file come near 2x)
RANGE_SHIFT = 0.25  # an arm min or max moved by a quarter of the bounds: commands of another size
SATURATION_GAP = 0.10  # 10 points more arm values at a bound: one demonstrator clips its commands
SMOOTHNESS_RATIO = 2.0  # mean step change 2x apart: jerky against smooth (subsets of one file: within 1.6x)
SMOOTHNESS_FLOOR = 0.001  # step changes under 0.1% of the range count as 0.1%: being still is no style
MARGIN = 1e-3  # "at a bound": within 0.1% of the dimension's range of it, as the audit's `saturated` check

THRESHOLDS = {
    "median_length": LENGTH_RATIO,
    "action_range": RANGE_SHIFT,
    "saturation": SATURATION_GAP,
    "smoothness": SMOOTHNESS_RATIO,
}


@dataclasses.dataclass(frozen=True)
class DemonstratorStats:
    """One source's numbers. ``scale`` is what ranges and step changes are measured against, per dimension:
    the control mode's bound range, else (no bounds known) the source's own action range."""

    source: str
    env_id: str
    episodes: int
    median_length: float
    action_min: tuple[float, ...]
    action_max: tuple[float, ...]
    scale: tuple[float, ...]
    arm_dims: tuple[int, ...]  # the dimensions saturation and smoothness measure (all but the gripper)
    commanded_moves: bool  # delta or velocity control with known bounds: the action range is compared
    saturation: float | None  # share of arm action values within MARGIN of a bound (None: no bounds)
    smoothness: float | None  # mean |a[t] - a[t-1]| of the arm dimensions over ``scale`` (None: no steps)

    def brief(self) -> str:
        sat = f"{100 * self.saturation:.1f}%" if self.saturation is not None else "n/a"
        step = f"{self.smoothness:.3f}" if self.smoothness is not None else "n/a"
        lo = min((self.action_min[i] for i in self.arm_dims), default=0.0)
        hi = max((self.action_max[i] for i in self.arm_dims), default=0.0)
        return (
            f"median {self.median_length:g} steps, arm actions {lo:.2f}..{hi:.2f}, saturation {sat}, "
            f"step change {step}"
        )

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DemonstratorStats:
        kw = {f.name: d.get(f.name) for f in dataclasses.fields(cls)}
        for k in ("action_min", "action_max", "scale", "arm_dims"):
            kw[k] = tuple(kw[k] or ())
        kw["commanded_moves"] = bool(kw["commanded_moves"])
        return cls(**kw)


def demonstrator_stats(
    source: str, env_id: str, actions: Sequence[np.ndarray], spec: ActionSpec | None
) -> DemonstratorStats:
    """The numbers of one source's episodes (``actions``: one (T, A) array each); ``spec`` gives the bounds
    and the gripper (None: no bounds, so no saturation, and step changes measured against the data's range)."""
    lengths = np.asarray([len(a) for a in actions], dtype=np.int64)
    arrays = [np.asarray(a, dtype=np.float64) for a in actions]
    width = arrays[0].shape[1] if arrays and arrays[0].ndim == 2 else 0
    cat = np.concatenate(arrays) if arrays else np.zeros((0, width))
    lo = cat.min(axis=0) if len(cat) else np.zeros(width)
    hi = cat.max(axis=0) if len(cat) else np.zeros(width)
    if spec is not None and spec.dim == width:
        low, high, arm = np.asarray(spec.low), np.asarray(spec.high), spec.arm_dims()
        scale = high - low
    else:
        low = high = None
        arm, scale = np.arange(width), hi - lo
    scale = np.where(scale > 0, scale, 1.0)
    saturation = None
    if low is not None and high is not None and len(cat) and len(arm):
        eps = MARGIN * scale[arm]
        a = cat[:, arm]
        saturation = float(((a >= high[arm] - eps) | (a <= low[arm] + eps)).mean())
    return DemonstratorStats(
        source=source,
        env_id=env_id,
        episodes=len(lengths),
        median_length=float(np.median(lengths)) if len(lengths) else 0.0,
        action_min=tuple(float(x) for x in lo),
        action_max=tuple(float(x) for x in hi),
        scale=tuple(float(x) for x in scale),
        arm_dims=tuple(int(i) for i in arm),
        commanded_moves=low is not None and spec is not None and spec.is_delta,
        saturation=saturation,
        smoothness=_smoothness(cat, lengths, arm, scale),
    )


def _smoothness(cat: np.ndarray, lengths: np.ndarray, arm: np.ndarray, scale: np.ndarray) -> float | None:
    """Mean |a[t] - a[t-1]| / scale over the arm dimensions and every step inside an episode."""
    if len(cat) < 2 or not len(arm):
        return None
    inside = np.ones(len(cat) - 1, dtype=bool)
    ends = np.cumsum(lengths)[:-1]  # the first frame of each later episode: its change crosses a boundary
    inside[ends[(ends > 0) & (ends < len(cat))] - 1] = False
    if not inside.any():
        return None
    d = np.abs(np.diff(cat[:, arm], axis=0))[inside] / scale[arm]
    return float(d.mean())


def source_stats(src) -> DemonstratorStats:
    """The numbers of an open ManiSkill source (its actions alone are read), against its control mode's
    bounds (``demokit.envfacts``)."""
    actions = []
    for i in src.ids:
        try:
            actions.append(np.asarray(src.h5[f"{src.group_name(i)}/actions"]))
        except (KeyError, OSError) as e:
            raise BadInput(f"{shown(src.h5_path)}: episode {i}: its actions cannot be read ({e})") from e
    try:
        spec = action_spec(src.env_id, src.control_mode)
    except BadInput:
        spec = None
    return demonstrator_stats(shown(src.h5_path), src.env_id, actions, spec)


@dataclasses.dataclass(frozen=True)
class Difference:
    """One measure that differs past its threshold among the sources of one env, with each source's value
    (the widest action span over the scale, for ``action_range``)."""

    env_id: str
    measure: str
    sources: tuple[str, ...]
    values: tuple[float, ...]
    by: float  # the ratio (lengths, smoothness) or the gap (range, saturation) found
    threshold: float

    def brief(self) -> str:
        if self.measure in ("median_length", "smoothness"):
            what = "median length" if self.measure == "median_length" else "step change"
            return f"{what} x{self.by:.1f} (over x{self.threshold:g})"
        if self.measure == "saturation":
            return f"saturation {100 * self.by:.0f} points apart (over {100 * self.threshold:.0f})"
        return f"action range moved {100 * self.by:.0f}% of the bounds (over {100 * self.threshold:.0f}%)"

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _ratio(values: Sequence[float | None], floor: float = 0.0) -> float | None:
    """max / min of ``values`` (each at least ``floor``); None where one is missing or zero."""
    if any(v is None for v in values):
        return None
    v = [max(float(x), floor) for x in values if x is not None]
    return max(v) / min(v) if min(v) > 0 else None


def _gap(values: Sequence[float | None]) -> float | None:
    if any(v is None for v in values):
        return None
    v = [float(x) for x in values if x is not None]
    return max(v) - min(v)


def _range_shift(group: Sequence[DemonstratorStats]) -> tuple[float | None, tuple[float, ...]]:
    """(the largest move of an arm dimension's min or max between sources, over the scale; each source's widest
    arm span over the scale); None where the sources' action sizes differ or their actions are no commanded moves
    (``commanded_moves``)."""
    if len({len(s.action_min) for s in group}) != 1 or not group[0].action_min:
        return None, ()
    if not all(s.commanded_moves for s in group):
        return None, ()
    arm = list(group[0].arm_dims)
    if not arm:
        return None, ()
    scale = np.asarray(group[0].scale)[arm]
    lo = np.asarray([s.action_min for s in group])[:, arm]
    hi = np.asarray([s.action_max for s in group])[:, arm]
    moved = np.maximum(lo.max(axis=0) - lo.min(axis=0), hi.max(axis=0) - hi.min(axis=0)) / scale
    return float(moved.max()), tuple(float(x) for x in ((hi - lo) / scale).max(axis=1))


def _differences(group: Sequence[DemonstratorStats]) -> list[Difference]:
    """The measures that differ past their thresholds among the sources of one env."""
    shift, spans = _range_shift(group)
    values: dict[str, Sequence[Any]] = {
        "median_length": [s.median_length for s in group],
        "action_range": spans,
        "saturation": [s.saturation for s in group],
        "smoothness": [s.smoothness for s in group],
    }
    found = {
        "median_length": _ratio(values["median_length"]),
        "action_range": shift,
        "saturation": _gap(values["saturation"]),
        "smoothness": _ratio(values["smoothness"], SMOOTHNESS_FLOOR),
    }
    names = tuple(s.source for s in group)
    return [
        Difference(group[0].env_id, m, names, tuple(values[m]), by, THRESHOLDS[m])
        for m, by in found.items()
        if by is not None and by > THRESHOLDS[m]
    ]


@dataclasses.dataclass(frozen=True)
class Comparison:
    """Sources compared: each one's numbers, what differs among the sources of one env, and whether mixing
    them was asked for (``allowed``: no warning)."""

    sources: tuple[DemonstratorStats, ...]
    differences: tuple[Difference, ...]
    allowed: bool = False

    def warning(self) -> str | None:
        """One line naming the sources and their numbers where they differ (None where they do not, or where
        mixing them was allowed)."""
        if not self.differences or self.allowed:
            return None
        parts = []
        for env in dict.fromkeys(d.env_id for d in self.differences):
            ours = " vs ".join(f"{s.source} ({s.brief()})" for s in self.sources if s.env_id == env)
            found = ", ".join(d.brief() for d in self.differences if d.env_id == env)
            parts.append(f"{env} demos from different demonstrators: {ours}: {found}")
        return (
            "; ".join(parts) + "; a policy learns less from such a mixture "
            "(pass `allow_mixed_demonstrators` to mix them anyway)"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "thresholds": dict(THRESHOLDS),
            "margin": MARGIN,
            "smoothness_floor": SMOOTHNESS_FLOOR,
            "sources": [s.to_dict() for s in self.sources],
            "differs": [d.to_dict() for d in self.differences],
            "allowed": self.allowed,
            "warned": self.warning() is not None,
        }


def compare(stats: Sequence[DemonstratorStats], allowed: bool = False) -> Comparison:
    """Compare the sources of each env among themselves (sources of different envs are not compared)."""
    by_env: dict[str, list[DemonstratorStats]] = {}
    for s in stats:
        by_env.setdefault(s.env_id, []).append(s)
    found = [d for group in by_env.values() if len(group) > 1 for d in _differences(group)]
    return Comparison(tuple(stats), tuple(found), allowed)


def compare_sources(sources: Sequence[Any], allowed: bool = False) -> Comparison | None:
    """``compare`` of open ManiSkill sources; None for fewer than two (nothing is mixed)."""
    if len(sources) < 2:
        return None
    return compare([source_stats(s) for s in sources], allowed)
