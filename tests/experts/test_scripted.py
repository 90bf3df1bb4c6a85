"""The scripted experts' profiles: the smooth default's actions, pace, success and determinism in the real
simulator (a few seeds per task); the fast profile still there, unchanged."""

from __future__ import annotations

import numpy as np
import pytest

from demokit.errors import BadInput
from demokit.experts import make_expert
from demokit.experts.scripted import ScriptedExpert
from demokit.experts.scripted_smooth import ACCEL, BOUND, STEP_LIMIT, Move, SmoothScriptedExpert, profile_step

TASKS = ["PickCube-v1", "PushCube-v1", "PullCube-v1", "StackCube-v1"]
SEEDS = (5000, 5001)  # not the seeds the controllers were tuned on (0-99)


def _episode(env, expert, seed: int) -> tuple[np.ndarray, bool, list[str]]:
    """Play one episode as the generator does: (actions, final success, phase of each step)."""
    obs, _ = env.reset(seed=seed)
    expert.reset(env, seed)
    actions, phases = [], []
    while True:
        actions.append(expert.act(env, obs))
        phases.append(expert.phases[expert.phase].name)
        obs, _, terminated, truncated, info = env.step(actions[-1])
        success = bool(info["success"][0])
        if (success and expert.episode_done()) or (bool(terminated) and not success) or bool(truncated):
            return np.array(actions), success, phases


@pytest.fixture(scope="module")
def episodes():
    """Each task's smooth episodes on SEEDS, the first seed played twice (determinism)."""
    from demokit.sim import make_env

    out = {}
    for task in TASKS:
        expert = make_expert("scripted", task)
        env = make_env(task, obs_mode="none", control_mode="pd_ee_delta_pos", max_episode_steps=STEP_LIMIT)
        out[task] = [_episode(env, expert, s) for s in (*SEEDS, SEEDS[0])]
        env.close()
    return out


@pytest.mark.parametrize("task", TASKS)
def test_smooth_episodes_succeed_at_the_planners_pace_with_bounded_ramped_actions(episodes, task):
    for actions, success, _ in episodes[task]:
        assert success
        assert 45 <= len(actions) <= STEP_LIMIT  # the planner's demos: about 50-100 steps
        arm = actions[:, :3]
        assert np.abs(arm).max() <= BOUND + 1e-6
        assert np.abs(np.diff(arm, axis=0)).max() <= ACCEL + 1e-6  # no jumps: ramps of ACCEL at most
        assert np.abs(arm[0]).max() <= ACCEL + 1e-6  # starts from rest
        assert set(np.unique(actions[:, -1])) <= {-1.0, 1.0}


@pytest.mark.parametrize("task", TASKS)
def test_smooth_episodes_end_holding_still(episodes, task):
    hold = SmoothScriptedExpert(task).hold
    for actions, _, phases in episodes[task]:
        assert phases[-1] == SmoothScriptedExpert(task).phases[-1].name
        assert phases[-hold:] == [phases[-1]] * hold  # the demo shows the last phase for `hold` steps
        assert np.abs(actions[-1, :3]).max() < 0.06  # at rest


@pytest.mark.parametrize("task", ["PickCube-v1", "StackCube-v1"])
def test_grasps_settle_before_lifting(episodes, task):
    """The TCP stops at the cube, the gripper closes there for several steps, then the arm lifts."""
    for actions, _, phases in episodes[task]:
        grasp = [i for i, p in enumerate(phases) if p == "grasp"]
        assert len(grasp) >= 5 and np.all(actions[grasp, -1] == -1.0)
        assert np.abs(actions[grasp[0] - 1, :3]).max() <= 0.03  # came to rest before closing
        assert np.abs(actions[grasp, :3]).max() <= 0.05


@pytest.mark.parametrize("task", TASKS)
def test_smooth_expert_is_deterministic_for_a_seed(episodes, task):
    first, _, _ = episodes[task][0]
    again, _, _ = episodes[task][2]
    np.testing.assert_array_equal(first, again)


def test_profiles_by_spec():
    smooth, fast = make_expert("scripted", "PickCube-v1"), make_expert("scripted:fast", "PickCube-v1")
    assert isinstance(smooth, SmoothScriptedExpert) and smooth.max_episode_steps == STEP_LIMIT
    assert isinstance(make_expert("scripted:smooth", "PickCube-v1"), SmoothScriptedExpert)
    assert type(fast) is ScriptedExpert and fast.max_episode_steps is None and fast.episode_done()
    assert smooth.describe()["profile"] == "smooth"
    with pytest.raises(BadInput, match="takes a profile"):
        make_expert("scripted:slow", "PickCube-v1")
    with pytest.raises(BadInput, match="no scripted controller"):
        make_expert("scripted", "PegInsertionSide-v1")


def test_fast_profile_keeps_its_short_saturated_episodes():
    """The fast profile is the old controller: PickCube in under 25 steps, actions up to the full range."""
    from demokit.sim import make_env

    expert = make_expert("scripted:fast", "PickCube-v1")
    env = make_env("PickCube-v1", obs_mode="none", control_mode="pd_ee_delta_pos")
    actions, success, _ = _episode(env, expert, SEEDS[0])
    env.close()
    assert success and len(actions) < 25 and np.abs(actions[:, :3]).max() > 0.6


def test_profile_step_ramps_bounds_and_slows_down():
    move = Move("m", lambda b, s: s, 1.0, speed=0.3)
    cmd = np.zeros(3)
    for _ in range(20):  # far away: ramps up by ACCEL a step to the cruising speed, never past BOUND
        new = profile_step(np.array([1.0, 0.0, 0.0]), cmd, move)
        assert np.abs(new - cmd).max() <= ACCEL + 1e-9 and np.abs(new).max() <= BOUND
        cmd = new
    assert cmd[0] == pytest.approx(0.3)
    near = profile_step(np.array([0.002, 0.0, 0.0]), np.array([0.02, 0.0, 0.0]), move)
    assert 0 < near[0] <= 0.5 * 0.002 / 0.1 + 1e-9  # the proportional limit near the target
    fast_move = Move("m", lambda b, s: s, 1.0, speed=5.0)
    assert (
        np.abs(profile_step(np.array([9.0, -9.0, 9.0]), np.array([0.34, -0.34, 0.34]), fast_move)).max()
        <= BOUND
    )
