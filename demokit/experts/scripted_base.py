"""What both scripted profiles share (``demokit.experts.scripted``: fast; ``scripted_smooth``: the default):
the gripper commands, the action scale of the Panda's end-effector delta modes and the privileged-state
readers."""

from __future__ import annotations

from typing import Any

import numpy as np

OPEN, CLOSED = 1.0, -1.0
POS_SCALE = 0.1  # metres per unit action in the Panda's pd_ee_delta_pos / pd_ee_delta_pose


def first_env(x: Any) -> np.ndarray:
    """First (only) env's value of a batched torch tensor, as float64 numpy."""
    return np.asarray(x.cpu().numpy()[0], dtype=np.float64)


def tcp_pos(base: Any) -> np.ndarray:
    return first_env(base.agent.tcp.pose.p)


def pos(actor: Any) -> np.ndarray:
    return first_env(actor.pose.p)
