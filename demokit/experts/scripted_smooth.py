"""The default scripted profile: smooth, bounded, planner-paced waypoint controllers (``--expert scripted``).

The fast profile (``scripted:fast``, ``demokit.experts.scripted``) commands a saturated proportional step and
finishes a task in 8-20 steps; a policy imitates it poorly (8% on PickCube-v1). This profile moves like
ManiSkill's motion-planning demos replayed to pd_ee_delta_pos: every arm action stays within +-``BOUND`` per
axis, changes by at most ``accel`` per step (so motions ramp up and down, and phases blend at their corners),
and slows down on the approach (a speed limit of ``sqrt(2 * accel * distance)`` and a proportional one), so
episodes take about 50-100 steps. Grasps settle: the TCP stops at the cube before the gripper closes, stays
there while it closes, and only then lifts. The plan's last phase holds still at the goal; a successful
episode ends once the expert has held there for ``hold`` steps (``episode_done``), so the demos show staying.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from demokit.errors import BadInput
from demokit.experts.scripted import ScriptedExpert
from demokit.experts.scripted_base import CLOSED, OPEN, POS_SCALE, pos, tcp_pos

BOUND = 0.35  # largest arm action per axis (the recorded planner demos stay within about +-0.35)
ACCEL = 0.05  # largest change of an arm action per step (the planner demos': 0.03-0.05)
SPEED = 0.3  # cruising action of a free move
PUSH_SHORT = 0.075  # PushCube/PullCube: the cube's centre stops this short of the goal's (region radius 0.1)
REACH_X = 0.155  # the Panda's pd_ee_delta_pos IK fails beyond about x = 0.16 near the table
STEP_LIMIT = 100  # episodes need more than the envs' own 50 steps; eval's usual --max-episode-steps

# a phase's TCP target from the env and the TCP position where the phase began
Target = Callable[[Any, np.ndarray], np.ndarray]


@dataclasses.dataclass(frozen=True)
class Move:
    """Move the TCP towards ``target`` with the gripper at ``gripper``, at most ``speed`` per axis.

    Ends when the TCP is within ``tol`` metres of the target and the commanded action is at most ``still``
    per axis (None: any), or after ``steps`` steps; the last move of a plan lasts until the episode ends.
    ``gain`` is the proportional speed limit (the fraction of the remaining distance commanded per step).
    """

    name: str
    target: Target
    gripper: float
    tol: float | None = None
    still: float | None = None
    steps: int | None = None
    speed: float = SPEED
    gain: float = 0.5

    def done(self, err: np.ndarray, cmd: np.ndarray, t: int) -> bool:
        if self.steps is not None and t >= self.steps:
            return True
        if self.tol is None or float(np.linalg.norm(err)) >= self.tol:
            return False
        return self.still is None or float(np.abs(cmd).max()) <= self.still


def profile_step(err: np.ndarray, prev: np.ndarray, move: Move, accel: float = ACCEL) -> np.ndarray:
    """The next arm action: towards ``err`` (metres), speed-limited, ramped from ``prev``, within BOUND."""
    dist = float(np.linalg.norm(err)) / POS_SCALE  # in action units
    if dist < 1e-9:
        want = np.zeros(3)
    else:
        speed = min(move.speed, move.gain * dist, float(np.sqrt(2.0 * accel * dist)))
        want = err / np.linalg.norm(err) * speed
    cmd = prev + np.clip(want - prev, -accel, accel)
    return np.clip(cmd, -BOUND, BOUND)


def _at(actor_fn: Callable[[Any], Any], dz: float = 0.0, dx: float = 0.0) -> Target:
    return lambda b, start: pos(actor_fn(b)) + np.array([dx, 0.0, dz])


def _up(dz: float) -> Target:
    return lambda b, start: start + np.array([0.0, 0.0, dz])


def _carry(obj_fn: Callable[[Any], Any], goal_fn: Callable[[Any], np.ndarray]) -> Target:
    """TCP target that brings the held object's centre to ``goal_fn(base)``."""
    return lambda b, start: tcp_pos(b) + (goal_fn(b) - pos(obj_fn(b)))


def _stay() -> Target:
    return lambda b, start: start


def pick_cube_moves() -> list[Move]:
    cube = lambda b: b.cube  # noqa: E731
    goal = lambda b: pos(b.goal_site)  # noqa: E731
    return [
        Move("reach", _at(cube, 0.05), OPEN, tol=0.01),
        Move("descend", _at(cube), OPEN, tol=0.004, still=0.03, speed=0.2),
        Move("grasp", _stay(), CLOSED, steps=6),
        Move("lift", _up(0.05), CLOSED, tol=0.02, speed=0.2),
        Move("carry", _carry(cube, goal), CLOSED, tol=0.005, still=0.02),
        Move("hold", _carry(cube, goal), CLOSED, speed=0.05),
    ]


def _push_moves(direction: float) -> list[Move]:
    """PushCube (direction +1: push towards +x) and PullCube (-1: pull towards -x): the closed gripper goes
    down beside the cube, moves it ``PUSH_SHORT`` short of the goal's centre (well inside the goal region,
    as the planner does) and holds there. Pushing stops at ``REACH_X``, where the arm's IK gives out."""

    def beside(dz: float) -> Target:
        return lambda b, start: pos(b.obj) + np.array([-direction * (float(b.cube_half_size) + 0.03), 0, dz])

    def push(b: Any, start: np.ndarray) -> np.ndarray:
        goal, obj = pos(b.goal_region), pos(b.obj)
        aim = np.array([goal[0] - direction * PUSH_SHORT, goal[1], obj[2]])
        target = tcp_pos(b) + (aim - obj)
        return np.array([min(target[0], REACH_X) if direction > 0 else target[0], target[1], start[2]])

    return [
        Move("reach", beside(0.05), CLOSED, tol=0.01),
        Move("descend", beside(0.003), CLOSED, tol=0.005, still=0.03, speed=0.2),
        Move("push", push, CLOSED, tol=0.01, still=0.03, speed=0.25),
        Move("hold", _stay(), CLOSED, speed=0.05),
    ]


def stack_cube_moves() -> list[Move]:
    cube_a = lambda b: b.cubeA  # noqa: E731

    def over_b(dz: float) -> Callable[[Any], np.ndarray]:
        return lambda b: pos(b.cubeB) + np.array([0.0, 0.0, 0.04 + dz])

    return [
        Move("reach", _at(cube_a, 0.04), OPEN, tol=0.015, speed=0.35),
        Move("descend", _at(cube_a), OPEN, tol=0.005, still=0.04, speed=0.25),
        Move("grasp", _stay(), CLOSED, steps=5),
        Move("lift", _up(0.045), CLOSED, tol=0.025, speed=0.25),
        Move("carry", _carry(cube_a, over_b(0.02)), CLOSED, tol=0.01, speed=0.35),
        Move("place", _carry(cube_a, over_b(0.002)), CLOSED, tol=0.003, still=0.02, speed=0.15),
        Move("release", _stay(), OPEN, steps=3),
        Move("retreat", _up(0.04), OPEN, tol=0.015, speed=0.2),
        Move("hold", _stay(), OPEN, speed=0.05),
    ]


MOVES: dict[str, tuple[Callable[[], list[Move]], int]] = {  # the plan and its hold steps
    "PickCube-v1": (pick_cube_moves, 10),
    "PushCube-v1": (lambda: _push_moves(+1.0), 8),
    "PullCube-v1": (lambda: _push_moves(-1.0), 8),
    "StackCube-v1": (stack_cube_moves, 3),
}


class SmoothScriptedExpert(ScriptedExpert):
    """``ScriptedExpert``'s tasks and modes with bounded, ramped actions at the planner's pace."""

    max_episode_steps = STEP_LIMIT

    def __init__(self, env_id: str, control_mode: str = "pd_ee_delta_pos"):
        super().__init__(env_id, control_mode)
        plan, self.hold = MOVES[env_id]
        self.phases = plan()
        self.cmd = np.zeros(3)
        self.start = np.zeros(3)

    def reset(self, env: Any, seed: int) -> None:
        super().reset(env, seed)
        self.cmd = np.zeros(3)
        self.start = tcp_pos(env.unwrapped)

    def act(self, env: Any, obs: Any) -> np.ndarray:
        base = env.unwrapped
        tcp = tcp_pos(base)
        while True:
            mv = self.phases[self.phase]
            err = mv.target(base, self.start) - tcp
            if self.phase == len(self.phases) - 1 or not mv.done(err, self.cmd, self.t):
                break
            self.phase += 1
            self.t = 0
            self.start = tcp
        self.t += 1
        self.cmd = profile_step(err, self.cmd, mv)
        rot = np.zeros(3) if base.control_mode == "pd_ee_delta_pose" else np.zeros(0)
        return np.concatenate([self.cmd, rot, [mv.gripper]]).astype(np.float32)

    def episode_done(self) -> bool:
        return self.phase == len(self.phases) - 1 and self.t >= self.hold

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "profile": "smooth", "hold_steps": self.hold}


PROFILES = ("smooth", "fast")


def make_scripted_expert(arg: str | None, env_id: str) -> ScriptedExpert:
    """Registry entry for ``--expert scripted`` (the smooth profile, ``scripted:smooth``) and
    ``--expert scripted:fast`` (``demokit.experts.scripted``'s saturated controllers, for throughput)."""
    if arg not in (None, *PROFILES):
        raise BadInput(
            f"`expert` scripted takes a profile, {' or '.join(PROFILES)}, or nothing (got 'scripted:{arg}')"
        )
    if arg == "fast":
        return ScriptedExpert(env_id)
    return SmoothScriptedExpert(env_id)
