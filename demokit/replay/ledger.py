"""The conversion-fidelity ledger of a replay: per source episode, what ManiSkill's replay made of it.

``replay_ledger.json`` beside a replay's trajectory (listed with its SHA-256 in the manifest's outputs) has one
row per source episode asked for: its success before (the source record) and after (the replayed record), the
first env state where the replayed one leaves the recorded one by more than ``DIVERGENCE_TOL_M``, the largest
deviation, whether the episode needed a retry, and what became of it (converted, converted on retry, kept
failed, lost). The deviations come from the two files' env states after the replay, compared whole-array:
the recorded states of the source ``.h5`` against the states ManiSkill's ``RecordEpisode`` wrote for the
replay. ``demokit audit --replay`` reads it instead of simulating again.

A state index ``t`` is the state after ``t`` actions (0: the initial state). A conversion may take more or
fewer steps than the recording (ManiSkill's ``from_pd_joint_pos_to_ee`` steps up to 4 times per source
action when the target is clipped), so the states are compared index by index over the shorter episode
(``compared_states``) and once more at the two episodes' ends (``final_deviation_m``).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from demokit.errors import BadInput
from demokit.names import LEDGER_FILE

# 1 cm: a quarter of the 4 cm cube of PushCube/PickCube, and below PickCube's 2.5 cm goal threshold, so a
# replay whose objects stay within it ends the task where the recording did; the audit's drift tolerance
# (``AuditConfig.drift_tol``) is the same. In a pd_joint_pos -> pd_ee_delta_pos replay of the 120 embedded
# PushCube demos an episode's largest deviation is 2.8 mm at the median; 2 pass 1 cm (13.6, 20.0 mm) and still
# succeed. Joint positions are reported, not held to it: a converted replay reaches the same end-effector path
# with other joint angles (0.16 rad apart at the median).
DIVERGENCE_TOL_M = 0.01
LEDGER_KIND = "demokit-replay-ledger"
LEDGER_VERSION = 1
_STATIC = ("table", "ground", "workspace")  # actors that never move (their names, as ManiSkill's scenes say)
_DIGITS = 6  # metres and radians rounded to a micrometre / microradian: the ledger's bytes stay readable
COMPARED = (
    "positions of the movable actors (env_states/actors/*, pose layout [p(3), q(4), v(3), w(3)]; "
    "tables and grounds left out): the largest Euclidean distance over actors, per state; robot joint "
    "positions (env_states/articulations/*[13:13+n]): the largest absolute difference"
)
OUTCOMES = ("converted", "converted_on_retry", "kept_failed", "lost")


@dataclasses.dataclass(frozen=True)
class Deviation:
    """How far one replayed episode's env states are from the recorded ones (metres, radians)."""

    compared_states: int
    first_divergence_step: int | None  # the first state index past the tolerance, None when none is
    max_deviation_m: float
    max_deviation_step: int
    final_deviation_m: float  # the last replayed state against the last recorded one
    max_joint_deviation_rad: float

    def to_dict(self) -> dict[str, Any]:
        return {k: _rounded(v) for k, v in dataclasses.asdict(self).items()}


def _rounded(v: Any) -> Any:
    return round(float(v), _DIGITS) if isinstance(v, float) else v


def _tracked(states: Any) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(positions (T, 3) of each movable actor, joint positions (T, n) of each articulation) of an env-state
    group (an h5py group or a nested dict of arrays)."""
    actors = states["actors"] if "actors" in states else {}
    arts = states["articulations"] if "articulations" in states else {}
    pos = {k: np.asarray(v[()])[:, :3] for k, v in actors.items() if not any(s in k for s in _STATIC)}
    joints = {}
    for k, v in arts.items():
        a = np.asarray(v[()])
        n = (a.shape[1] - 13) // 2
        joints[k] = a[:, 13 : 13 + n]
    return pos, joints


def _stack(a: dict[str, np.ndarray], b: dict[str, np.ndarray], n: int, rows: slice) -> tuple[np.ndarray, ...]:
    """Both trees' common leaves, rows ``rows`` (``n`` of them), side by side: two (n, k, d) float64 arrays."""
    names = sorted(a.keys() & b.keys())
    if not names:
        return np.zeros((n, 0, 1)), np.zeros((n, 0, 1))
    return tuple(np.stack([t[k][rows] for k in names], axis=1).astype(np.float64) for t in (a, b))


def _length(*trees: dict[str, np.ndarray]) -> int:
    return min((len(v) for t in trees for v in t.values()), default=0)


def deviation(recorded: Any, replayed: Any, tol: float = DIVERGENCE_TOL_M) -> Deviation:
    """The replayed env states against the recorded ones, state by state over the shorter episode."""
    p0, q0 = _tracked(recorded)
    p1, q1 = _tracked(replayed)
    n = min(_length(p0, q0), _length(p1, q1))
    a, b = _stack(p0, p1, n, slice(0, n))
    per_state = np.linalg.norm(a - b, axis=2).max(axis=1, initial=0.0)  # (n,): the farthest actor
    over = np.flatnonzero(per_state > tol)
    joints = [
        np.abs(q0[k][:n].astype(np.float64) - q1[k][:n]).max(initial=0.0) for k in q0.keys() & q1.keys()
    ]
    ea, eb = _stack(p0, p1, min(n, 1), slice(-1, None) if n else slice(0, 0))
    return Deviation(
        compared_states=n,
        first_divergence_step=int(over[0]) if len(over) else None,
        max_deviation_m=float(per_state.max(initial=0.0)),
        max_deviation_step=int(per_state.argmax()) if n else 0,
        final_deviation_m=float(np.linalg.norm(ea - eb, axis=2).max(initial=0.0)),
        max_joint_deviation_rad=float(max(joints, default=0.0)),  # articulations differ in joint count
    )


@dataclasses.dataclass(frozen=True)
class Attempt:
    """One ManiSkill replay of one episode: how (``replay``: ``actions``, or the ManiSkill switch a retry set),
    whether it ended in success, its steps and deviation (None where ManiSkill wrote no episode)."""

    replay: str
    success: bool | None
    steps_after: int | None
    deviation: Deviation | None

    def to_dict(self) -> dict[str, Any]:
        d = {"replay": self.replay, "success": self.success, "steps_after": self.steps_after}
        return {**d, **(self.deviation.to_dict() if self.deviation else {})}


@dataclasses.dataclass(frozen=True)
class LedgerRow:
    """One source episode: its record, every replay of it (the last one is what the output holds), its id in
    the output (None when lost) and its outcome (one of ``OUTCOMES``)."""

    source_id: int
    episode_seed: Any
    success_before: bool | None
    steps_before: int
    attempts: tuple[Attempt, ...]
    episode_id: int | None
    outcome: str
    reason_code: str | None = None  # why it is lost (the manifest's ``dropped`` has the reason in words)

    @property
    def retried(self) -> bool:
        return len(self.attempts) > 1

    @property
    def last(self) -> Attempt | None:
        return self.attempts[-1] if self.attempts else None

    def to_dict(self) -> dict[str, Any]:
        """The last attempt's figures flat; a retried episode's first attempt under ``first_try``."""
        last = self.last.to_dict() if self.last else {}
        return {
            "source_id": self.source_id,
            "episode_id": self.episode_id,
            "episode_seed": self.episode_seed,
            "outcome": self.outcome,
            "reason_code": self.reason_code,
            "success_before": self.success_before,
            "success_after": last.pop("success", None),
            "steps_before": self.steps_before,
            **last,
            "retried": self.retried,
            "first_try": self.attempts[0].to_dict() if self.retried else None,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LedgerRow:
        tries = [d["first_try"]] if d.get("first_try") else []
        last = {**d, "success": d.get("success_after")}
        attempts = tuple(_attempt(t) for t in [*tries, last] if t.get("replay"))
        return cls(
            source_id=int(d["source_id"]),
            episode_seed=d.get("episode_seed"),
            success_before=d.get("success_before"),
            steps_before=int(d.get("steps_before") or 0),
            attempts=attempts,
            episode_id=d.get("episode_id"),
            outcome=str(d.get("outcome", "")),
            reason_code=d.get("reason_code"),
        )


def _attempt(d: dict[str, Any]) -> Attempt:
    names = [f.name for f in dataclasses.fields(Deviation)]
    dev = Deviation(**{k: d[k] for k in names}) if all(k in d for k in names) else None
    return Attempt(str(d["replay"]), d.get("success"), d.get("steps_after"), dev)


@dataclasses.dataclass(frozen=True)
class Ledger:
    """Every row of a replay's ledger, in source order, with the tolerance and the retry it used."""

    rows: tuple[LedgerRow, ...]
    retry: str | None  # the ManiSkill switch a failed episode was retried with, None: no retry
    tolerance_m: float = DIVERGENCE_TOL_M

    def counts(self) -> dict[str, int]:
        by = {o: sum(r.outcome == o for r in self.rows) for o in OUTCOMES}
        return {
            "episodes": len(self.rows),
            "converted": len(self.rows) - by["lost"],
            "retried": sum(r.retried for r in self.rows),
            "converted_on_retry": by["converted_on_retry"],
            "kept_failed": by["kept_failed"],
            "lost": by["lost"],
            "diverged": sum(r.last is not None and _diverged(r.last) for r in self.rows),
        }

    def summary(self) -> dict[str, Any]:
        """What the manifest says of the ledger: its file, tolerance, retry, counts and largest deviation."""
        devs = [r.last.deviation for r in self.rows if r.last is not None and r.last.deviation is not None]
        return {
            "file": LEDGER_FILE,
            "tolerance_m": self.tolerance_m,
            "retry": self.retry,
            **self.counts(),
            "retried_ids": [r.source_id for r in self.rows if r.retried],
            "lost_ids": [r.source_id for r in self.rows if r.outcome == "lost"],
            "max_deviation_m": _rounded(max((d.max_deviation_m for d in devs), default=0.0)),
        }

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": LEDGER_KIND,
            "version": LEDGER_VERSION,
            "tolerance_m": self.tolerance_m,
            "compared": COMPARED,
            "retry": self.retry,
            "counts": self.counts(),
            "episodes": [r.to_dict() for r in self.rows],
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Ledger:
        if d.get("kind") != LEDGER_KIND:
            raise BadInput(f"not a demokit replay ledger (kind {d.get('kind')!r})")
        rows = tuple(LedgerRow.from_dict(r) for r in d.get("episodes", []))
        return cls(rows, d.get("retry"), float(d.get("tolerance_m", DIVERGENCE_TOL_M)))


def _diverged(a: Attempt) -> bool:
    return a.deviation is not None and a.deviation.first_divergence_step is not None


def write_ledger(ledger: Ledger, path: Path) -> Path:
    """The ledger as indented JSON (no timestamps: the same replay writes the same bytes)."""
    path.write_text(json.dumps(ledger.to_dict(), indent=1) + "\n")
    return path


def read_ledger(path: Path | str) -> Ledger:
    try:
        return Ledger.from_dict(json.loads(Path(path).read_text()))
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise BadInput(f"{path}: not a readable demokit replay ledger ({e})") from e


def ledger_beside(path: Path | str) -> Path | None:
    """The ledger of the replay output holding ``path`` (its folder, or a file in it), None where none is."""
    p = Path(path)
    found = (p if p.is_dir() else p.parent) / LEDGER_FILE
    return found if found.is_file() else None
