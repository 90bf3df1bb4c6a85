"""``audit --replay``: re-simulate the stored actions from the stored initial state and measure drift.

Uses ManiSkill's own env (reset with the episode's reset kwargs, ``set_state_dict`` of the first stored
env state, then ``step`` every action), as ``mani_skill.trajectory.replay_trajectory`` does.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from demokit.audit.checks import AuditConfig
from demokit.audit.findings import Finding
from demokit.episode import iter_leaves, slice_tree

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
    from demokit.progress import progress
    from demokit.sim import make_env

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
        "episodes": len(per_episode),
        "skipped": len(eps) - len(per_episode),
        "note": "" if per_episode else "no env states stored: nothing to re-simulate from",
        "max_position_drift_m": max((s["max_position_drift_m"] for s in per_episode.values()), default=0.0),
        "per_episode": per_episode,
    }
    return out, summary
