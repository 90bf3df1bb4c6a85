"""End-effector (TCP) positions from joint positions, when a dataset stores env states but no TCP pose.

Forward kinematics with the robot's own URDF and SAPIEN's Pinocchio model, composed with the stored base
pose. Which URDF and TCP link an env uses is one of its demokit.envfacts (cached per ManiSkill version), so
later runs load only the URDF, not the simulator.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from demokit.envfacts import Kinematics, env_facts


def robot_kinematics(env_id: str) -> Kinematics:
    """The URDF, TCP link and degrees of freedom of the env's robot (see demokit.envfacts)."""
    return env_facts(env_id).kinematics


@lru_cache(maxsize=4)
def _model(env_id: str):
    import sapien

    k = robot_kinematics(env_id)
    scene = sapien.Scene()
    robot = scene.create_urdf_loader().load(k.urdf)
    links = [link.name for link in robot.get_links()]
    return robot.create_pinocchio_model(), links.index(k.tcp), k.dof, scene, robot


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` (N,3) by unit quaternions ``q`` (N,4, wxyz)."""
    w, u = q[:, :1], q[:, 1:]
    t = 2 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def tcp_positions(env_id: str, qpos: np.ndarray, root: np.ndarray) -> np.ndarray | None:
    """(N, 3) world TCP positions for joint positions ``qpos`` (N, n) and base poses ``root`` (N, 7)."""
    model, link, n, _, _ = _model(env_id)
    if qpos.shape[1] != n:
        return None
    local = np.empty((len(qpos), 3))
    for i, q in enumerate(np.asarray(qpos, dtype=np.float64)):  # the model computes one pose per call
        model.compute_forward_kinematics(q)
        local[i] = model.get_link_pose(link).p
    q = root[:, 3:7] / np.linalg.norm(root[:, 3:7], axis=1, keepdims=True)
    return root[:, :3] + _rotate(q, local)
