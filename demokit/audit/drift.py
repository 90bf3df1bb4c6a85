"""``audit --replay``: re-simulate the stored actions from the stored initial state and measure drift.

Uses ManiSkill's own env (reset with the episode's reset kwargs, ``set_state_dict`` of the first stored
env state, then ``step`` every action), as ``mani_skill.trajectory.replay_trajectory`` does. The output of a
``demokit replay`` is not simulated again: its ledger (``replay_ledger.json``, ``demokit.replay.ledger``)
already holds, per episode, how far ManiSkill's replay left the recorded states (``ledger_replay``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from demokit.audit.checks import AuditConfig
from demokit.audit.findings import Finding
from demokit.episode import iter_leaves, slice_tree
from demokit.progress import progress
from demokit.replay.ledger import Ledger, LedgerRow
from demokit.sim import make_env

_STATIC = ("table", "ground", "workspace")


def _positions(tree: dict) -> tuple[np.ndarray, np.ndarray]:
    """(T, 3k) positions of the movable actors and (T, n) robot joint positions of an env-state tree."""
    pos, qpos = [], []
    for key, leaf in iter_leaves(tree):
        a = np.asarray(leaf, dtype=np.float64)
        a = a.reshape(a.shape[0], -1)
        kind, _, name = key.partition("/")
        if kind == "actors" and not any(s in name for s in _STATIC):
            pos.append(a[:, :3])
        elif kind == "articulations" and a.shape[1] > 13:
            pos.append(a[:, :3])
            qpos.append(a[:, 13 : 13 + (a.shape[1] - 13) // 2])
    t = next(iter(iter_leaves(tree)))[1].shape[0]
    cat = lambda xs: np.concatenate(xs, axis=1) if xs else np.zeros((t, 0))  # noqa: E731
    return cat(pos), cat(qpos)


def _to_numpy(tree: Any) -> Any:
    if isinstance(tree, dict):
        return {k: _to_numpy(v) for k, v in tree.items()}
    return np.asarray(tree.cpu() if hasattr(tree, "cpu") else tree)


def resimulate(env, reset_kwargs: dict, env_states: dict, actions: np.ndarray) -> dict:
    """The env states (T+1) the simulator reaches from ``env_states[0]`` under ``actions``."""
    env.reset(**reset_kwargs)
    env.unwrapped.set_state_dict(slice_tree(env_states, 0))
    states = [_to_numpy(env.unwrapped.get_state_dict())]
    for a in actions:
        env.step(a)
        states.append(_to_numpy(env.unwrapped.get_state_dict()))

    def stack(parts: list) -> Any:
        if isinstance(parts[0], dict):
            return {k: stack([p[k] for p in parts]) for k in parts[0]}
        return np.concatenate([np.asarray(p).reshape(1, -1) for p in parts])

    return stack(states)


def drift(stored: dict, replayed: dict) -> dict[str, Any]:
    """Per-frame drift: max position error (m) of objects/robot root, max joint error (rad)."""
    p0, q0 = _positions(stored)
    p1, q1 = _positions(replayed)
    n = min(len(p0), len(p1))
    pos_err = np.abs(p0[:n] - p1[:n])
    pos = np.linalg.norm(pos_err.reshape(n, -1, 3), axis=2).max(axis=1) if pos_err.size else np.zeros(n)
    joint = np.abs(q0[:n] - q1[:n]).max(axis=1) if q0.size else np.zeros(n)
    return {"position": pos, "joint": joint}


def check_replay(view, eps, cfg: AuditConfig) -> tuple[list[Finding], dict[str, Any]]:
    """Replay every episode that has env states; a finding where positions drift past ``drift_tol``."""

    src = view.src
    sim_backend = getattr(src, "sim_backend", "physx_cpu")
    env = make_env(
        view.env_id,
        obs_mode="none",
        control_mode=view.control_mode or None,
        sim_backend="physx_cpu" if sim_backend in ("auto", "cpu", None) else sim_backend,
    )
    out: list[Finding] = []
    per_episode: dict[str, Any] = {}
    try:
        for ep in progress(eps, total=len(eps), desc="replay"):
            raw = ep.episode
            if raw is None or not isinstance(raw.env_states, dict) or not raw.env_states:
                continue
            replayed = resimulate(env, raw.record.reset_kwargs, raw.env_states, raw.actions)
            d = drift(raw.env_states, replayed)
            pos, joint = d["position"], d["joint"]
            stats = {
                "max_position_drift_m": float(pos.max(initial=0)),
                "final_position_drift_m": float(pos[-1]) if len(pos) else 0.0,
                "max_joint_drift_rad": float(joint.max(initial=0)),
            }
            per_episode[str(ep.episode_id)] = stats
            over = np.flatnonzero(pos > cfg.drift_tol)
            if len(over):
                k = int(over[0])
                msg = (
                    f"re-simulated states drift {pos.max():.3g} m from the stored ones "
                    f"(past {cfg.drift_tol:g} m from frame {k})"
                )
                out.append(Finding("replay_drift", "warning", msg, (ep.episode_id,), k, len(pos) - 1, stats))
    finally:
        env.close()
    summary = {
        "source": "simulation",
        "episodes": len(per_episode),
        "skipped": len(eps) - len(per_episode),
        "note": "" if per_episode else "no env states stored: nothing to re-simulate from",
        "max_position_drift_m": max((s["max_position_drift_m"] for s in per_episode.values()), default=0.0),
        "per_episode": per_episode,
    }
    return out, summary


def _ledger_stats(row: LedgerRow) -> dict[str, Any] | None:
    dev = row.last.deviation if row.last is not None else None
    if dev is None:
        return None
    return {
        "max_position_drift_m": dev.max_deviation_m,
        "final_position_drift_m": dev.final_deviation_m,
        "max_joint_drift_rad": dev.max_joint_deviation_rad,
        "first_divergence_step": dev.first_divergence_step,
        "source_id": row.source_id,
        "retried": row.retried,
    }


def _ledger_findings(rows: list[LedgerRow], ledger: Ledger) -> list[Finding]:
    """A warning per episode whose replayed states left the recorded ones; one info of the retried ones."""
    out = []
    for r in rows:
        dev = r.last.deviation if r.last is not None else None
        if dev is None or dev.first_divergence_step is None:
            continue
        k = dev.first_divergence_step
        msg = (
            f"the replay's states left source episode {r.source_id}'s recorded ones by up to "
            f"{dev.max_deviation_m:.3g} m (past {ledger.tolerance_m:g} m from state {k}; replay ledger)"
        )
        details = _ledger_stats(r) or {}
        out.append(
            Finding(
                "replay_drift", "warning", msg, (int(r.episode_id or 0),), k, dev.compared_states - 1, details
            )
        )
    retried = [r for r in rows if r.retried]
    if retried:
        msg = f"converted only on a retry with ManiSkill's {ledger.retry} (the first replay did not end in success)"
        ids = tuple(int(r.episode_id or 0) for r in retried)
        out.append(
            Finding("replay_drift", "info", msg, ids, details={"source_ids": [r.source_id for r in retried]})
        )
    return out


def ledger_replay(ledger: Ledger, where: str, eps) -> tuple[list[Finding], dict[str, Any]]:
    """What ``check_replay`` reports, read from a replay's ledger (``where``) for the episodes ``eps``: no env
    is built. The lost source episodes (the output lacks them) are in the summary."""
    ids = {ep.episode_id for ep in eps}
    rows = [r for r in ledger.rows if r.episode_id is not None and r.episode_id in ids]
    per_episode = {str(r.episode_id): s for r in rows if (s := _ledger_stats(r)) is not None}
    counts = ledger.counts()
    summary = {
        "source": "ledger",
        "ledger": where,
        "tolerance_m": ledger.tolerance_m,
        "episodes": len(per_episode),
        "skipped": len(eps) - len(per_episode),
        "note": "read from the replay's ledger (ManiSkill's replay against the source's states), not simulated",
        "max_position_drift_m": max((s["max_position_drift_m"] for s in per_episode.values()), default=0.0),
        "per_episode": per_episode,
        "retry": ledger.retry,
        "counts": {k: counts[k] for k in ("episodes", "converted", "retried", "lost")},
        "retried_source_ids": [r.source_id for r in ledger.rows if r.retried],
        "lost_source_ids": [r.source_id for r in ledger.rows if r.outcome == "lost"],
    }
    return _ledger_findings(rows, ledger), summary
