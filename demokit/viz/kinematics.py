"""End-effector (TCP) positions from joint positions, when a dataset stores env states but no TCP pose.

Forward kinematics with the robot's own Pinocchio model (SAPIEN), composed with the stored base pose.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np


@lru_cache(maxsize=4)
def _model(env_id: str):
    from demokit.sim import make_env

    env = make_env(env_id, obs_mode="none")
    try:
        agent = env.unwrapped.agent
        robot = agent.robot
        links = [link.name for link in robot.get_links()]
        tcp = getattr(getattr(agent, "tcp", None), "name", None)
        if tcp not in links:
            tcp = next((n for n in links if "tcp" in n or "ee" in n), links[-1])
        return robot.create_pinocchio_model(), links.index(tcp), len(robot.get_qpos()[0])
    finally:
        env.close()


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` (N,3) by unit quaternions ``q`` (N,4, wxyz)."""
    w, u = q[:, :1], q[:, 1:]
    t = 2 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def tcp_positions(env_id: str, qpos: np.ndarray, root: np.ndarray) -> np.ndarray | None:
    """(N, 3) world TCP positions for joint positions ``qpos`` (N, n) and base poses ``root`` (N, 7)."""
    model, link, n = _model(env_id)
    if qpos.shape[1] != n:
        return None
    local = np.empty((len(qpos), 3))
    for i, q in enumerate(np.asarray(qpos, dtype=np.float64)):  # the model computes one pose per call
        model.compute_forward_kinematics(q)
        local[i] = model.get_link_pose(link).p
    q = root[:, 3:7] / np.linalg.norm(root[:, 3:7], axis=1, keepdims=True)
    return root[:, :3] + _rotate(q, local)
