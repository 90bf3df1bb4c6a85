"""Scripted experts: privileged-state waypoint controllers acting in an end-effector delta mode.

This module holds the fast profile (``--expert scripted:fast``): saturated proportional steps, 8-20 step
episodes, for throughput. ``--expert scripted`` is the smooth, planner-paced profile built on it
(``demokit.experts.scripted_smooth``), whose demos a policy imitates.

Each task is a list of phases; a phase names a TCP target (computed from the env's true state each step), a
gripper command and a condition that ends it. ``act`` steers the TCP towards the target with a clipped
proportional step (small enough for the controller's IK to track), so no motion planner is involved.

Tasks: PickCube-v1, PushCube-v1, PullCube-v1, StackCube-v1 (Panda). Modes: ``pd_ee_delta_pos`` (default)
and ``pd_ee_delta_pose`` (the same motion with zero rotation).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from demokit.errors import BadInput
from demokit.experts.base import Expert
from demokit.experts.scripted_base import CLOSED, OPEN, POS_SCALE, pos, tcp_pos

GAIN = 1.0  # fraction of the TCP error commanded per step
MAX_STEP = 0.6  # default largest action norm (larger deltas make the IK fail while grasping and carrying)

Target = Callable[[Any], np.ndarray]


@dataclasses.dataclass(frozen=True)
class Phase:
    """Move the TCP to ``target(base)`` with the gripper at ``gripper``.

    The phase ends when the TCP is within ``tol`` metres of the target, or after ``steps`` steps; the last
    phase of a plan lasts until the episode ends.
    """

    name: str
    target: Target
    gripper: float
    tol: float | None = None
    steps: int | None = None
    gain: float = GAIN
    max_step: float = MAX_STEP

    def done(self, err: np.ndarray, t: int) -> bool:
        if self.tol is not None and float(np.linalg.norm(err)) < self.tol:
            return True
        return self.steps is not None and t >= self.steps


def _above(actor_fn: Callable[[Any], Any], dz: float, dx: float = 0.0) -> Target:
    return lambda b: pos(actor_fn(b)) + np.array([dx, 0.0, dz])


def _carry(obj_fn: Callable[[Any], Any], goal_fn: Target) -> Target:
    """TCP target that brings the held object's centre to ``goal_fn(base)``."""
    return lambda b: tcp_pos(b) + (goal_fn(b) - pos(obj_fn(b)))


def pick_cube_phases() -> list[Phase]:
    """Tuned on seeds 0-99 (checked on 100-199): full-size steps on the free approach and the carry, a 1.3
    gain against the controller's lag, a 2-step grasp. Mean length 17 steps (was 23), 100% success."""
    cube = lambda b: b.cube  # noqa: E731
    goal = lambda b: pos(b.goal_site)  # noqa: E731
    return [
        Phase("reach", _above(cube, 0.04), OPEN, tol=0.02, gain=1.3, max_step=1.0),
        Phase("descend", _above(cube, 0.0), OPEN, tol=0.008, gain=1.3),
        Phase("grasp", _above(cube, 0.0), CLOSED, steps=2),
        Phase("carry", _carry(cube, goal), CLOSED, tol=0.006, gain=1.3, max_step=1.0),
        Phase("hold", _carry(cube, goal), CLOSED, gain=0.5),
    ]


def _push_phases(direction: float) -> list[Phase]:
    """PushCube (direction +1: push towards +x) and PullCube (-1: pull towards -x) share one plan.

    Tuned on seeds 0-99 (checked on 100-199) for short episodes: full-size steps, a gain above 1 that offsets
    the PD controller's lag on the approach, and loose approach tolerances (the push corrects the rest).
    Mean length 9-9.5 steps (it was 15.5 with 0.6-size steps and tight tolerances), 100% success. Pulling
    takes a faster approach (gain 1.5, 4 cm); pushing with it drops to 98.5%.
    """
    gain, reach_tol, descend_tol = (1.5, 0.04, 0.02) if direction < 0 else (1.3, 0.03, 0.015)

    def behind(b: Any, dz: float) -> np.ndarray:
        half = float(b.cube_half_size)
        return pos(b.obj) + np.array([-direction * (half + 0.03), 0.0, dz + 0.003])

    def push_target(b: Any) -> np.ndarray:
        half = float(b.cube_half_size)
        goal = pos(b.goal_region)
        obj = pos(b.obj)
        lateral = goal[1] - obj[1]
        return np.array([goal[0] - direction * (half + 0.005), obj[1] + lateral, tcp_pos(b)[2]])

    return [
        Phase("reach", lambda b: behind(b, 0.05), CLOSED, tol=reach_tol, gain=gain, max_step=1.0),
        Phase("descend", lambda b: behind(b, 0.0), CLOSED, tol=descend_tol, gain=gain, max_step=1.0),
        Phase("push", push_target, CLOSED, max_step=1.0),
    ]


def stack_cube_phases() -> list[Phase]:
    cube_a = lambda b: b.cubeA  # noqa: E731

    def over_b(dz: float) -> Target:
        return lambda b: pos(b.cubeB) + np.array([0.0, 0.0, 0.04 + dz])

    return [
        Phase("reach", _above(cube_a, 0.04), OPEN, tol=0.015),
        Phase("descend", _above(cube_a, 0.0), OPEN, tol=0.006),
        Phase("grasp", _above(cube_a, 0.0), CLOSED, steps=3),
        Phase("lift", _carry(cube_a, over_b(0.03)), CLOSED, tol=0.012),
        Phase("place", _carry(cube_a, over_b(0.002)), CLOSED, tol=0.004),
        Phase("release", lambda b: tcp_pos(b), OPEN, steps=3),
        Phase("retreat", lambda b: pos(b.cubeB) + np.array([0.0, 0.0, 0.12]), OPEN, max_step=0.3),
    ]


PLANS: dict[str, Callable[[], list[Phase]]] = {
    "PickCube-v1": pick_cube_phases,
    "PushCube-v1": lambda: _push_phases(+1.0),
    "PullCube-v1": lambda: _push_phases(-1.0),
    "StackCube-v1": stack_cube_phases,
}


class ScriptedExpert(Expert):
    """Waypoint controller for one task, reading privileged state from ``env.unwrapped``."""

    name = "scripted"
    obs_mode = None
    control_mode = "pd_ee_delta_pos"

    def __init__(self, env_id: str, control_mode: str = "pd_ee_delta_pos"):
        if env_id not in PLANS:
            raise BadInput(
                f"`expert` scripted: no scripted controller for {env_id!r} (have: {', '.join(sorted(PLANS))})"
            )
        self.env_id = env_id
        self.control_mode = control_mode
        self.phases = PLANS[env_id]()
        self.phase = 0
        self.t = 0

    @property
    def control_modes(self) -> tuple[str, ...]:
        return ("pd_ee_delta_pos", "pd_ee_delta_pose")

    def reset(self, env: Any, seed: int) -> None:
        if env.unwrapped.control_mode not in self.control_modes:
            raise BadInput(
                f"`expert` scripted acts in {' or '.join(self.control_modes)}, "
                f"not {env.unwrapped.control_mode!r}"
            )
        self.phase = 0
        self.t = 0

    def act(self, env: Any, obs: Any) -> np.ndarray:
        base = env.unwrapped
        tcp = tcp_pos(base)
        while True:
            ph = self.phases[self.phase]
            err = ph.target(base) - tcp
            if self.phase == len(self.phases) - 1 or not ph.done(err, self.t):
                break
            self.phase += 1
            self.t = 0
        self.t += 1
        step = ph.gain * err / POS_SCALE
        norm = float(np.linalg.norm(step))
        if norm > ph.max_step:
            step *= ph.max_step / norm
        rot = np.zeros(3) if base.control_mode == "pd_ee_delta_pose" else np.zeros(0)
        return np.concatenate([step, rot, [ph.gripper]]).astype(np.float32)

    def failure_reason(self, env: Any, info: dict[str, Any]) -> str | None:
        return f"timeout in phase {self.phases[self.phase].name!r}"

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "phases": [p.name for p in self.phases]}
