"""Files that lie and still look valid: the header against ManiSkill and the data (demokit.consistency), run
by validate and by every command that reads the file, before anything is written."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest
from fixture_files import PICK, PUSH, write_subset


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> Path:
    return write_subset(PUSH, tmp_path_factory.mktemp("lies") / "base" / "trajectory.h5", [0, 1])


def _edit_json(h5: Path, fn: Callable[[dict], None]) -> None:
    js = h5.with_suffix(".json")
    meta = json.loads(js.read_text())
    fn(meta)
    js.write_text(json.dumps(meta))


def _seeds(offset: int) -> Callable[[Path], None]:
    def edit(h5: Path) -> None:
        def fn(m: dict) -> None:
            for i, e in enumerate(m["episodes"]):
                e["reset_kwargs"]["seed"] = offset + i
                e["episode_seed"] = offset + i

        _edit_json(h5, fn)

    return edit


def other_env(h5: Path) -> None:
    """The .json says PickCube-v1 over PushCube's data (its states name goal_region, not goal_site)."""
    _edit_json(h5, lambda m: m["env_info"].update(env_id="PickCube-v1"))


def relabelled_mode(h5: Path) -> None:
    """Absolute joint targets (pd_joint_pos) relabelled as pd_joint_delta_pos (actions in [-1, 1])."""

    def fn(m: dict) -> None:
        m["env_info"]["env_kwargs"]["control_mode"] = "pd_joint_delta_pos"
        for e in m["episodes"]:
            e["control_mode"] = "pd_joint_delta_pos"

    _edit_json(h5, fn)


def no_control_mode(h5: Path) -> None:
    def fn(m: dict) -> None:
        del m["env_info"]["env_kwargs"]["control_mode"]
        for e in m["episodes"]:
            del e["control_mode"]

    _edit_json(h5, fn)


def obs_mode_over_no_obs(h5: Path) -> None:
    """The .json says obs_mode state over a file recorded without observations (obs_mode none)."""
    _edit_json(h5, lambda m: m["env_info"]["env_kwargs"].update(obs_mode="state"))


def pointcloud_over_flat_state(h5: Path) -> None:
    """Flat state observations (T+1, D), the .json claiming a point cloud."""
    with h5py.File(h5, "r+") as f:
        for name in [k for k in f if k.startswith("traj_")]:
            del f[name]["obs"]
            f[name]["obs"] = np.zeros((f[name]["actions"].shape[0] + 1, 35), np.float32)
    _edit_json(h5, lambda m: m["env_info"]["env_kwargs"].update(obs_mode="pointcloud"))


def one_episode_lost_an_actor(h5: Path) -> None:
    """The cube's states deleted from episode 1: the other episode (and the env) have it."""
    with h5py.File(h5, "r+") as f:
        del f["traj_1/env_states/actors/cube"]


def one_record_lost_a_key(h5: Path) -> None:
    """Episode 1's record loses its success key (episode 0's has one)."""
    _edit_json(h5, lambda m: m["episodes"][1].pop("success"))


def one_episode_lost_a_dataset(h5: Path) -> None:
    with h5py.File(h5, "r+") as f:
        del f["traj_1/terminated"]


def null_seed(h5: Path) -> None:
    _edit_json(h5, lambda m: m["episodes"][1]["reset_kwargs"].update(seed=None))


def default_mode_assumed(h5: Path) -> None:
    """env_kwargs lose their control mode: the env would be made with PushCube's default, pd_joint_delta_pos,
    over pd_joint_pos records."""
    _edit_json(h5, lambda m: m["env_info"]["env_kwargs"].pop("control_mode"))


def null_success(h5: Path) -> None:
    _edit_json(h5, lambda m: m["episodes"][1].update(success=None))


def max_steps_past_int32(h5: Path) -> None:
    _edit_json(h5, lambda m: m["env_info"].update(max_episode_steps=2**64))


def null_default_mode(h5: Path) -> None:
    _edit_json(h5, lambda m: m["env_info"]["env_kwargs"].update(control_mode=None))


def reset_seed_not_episode_seed(h5: Path) -> None:
    _edit_json(h5, lambda m: m["episodes"][1]["reset_kwargs"].update(seed=m["episodes"][1]["episode_seed"] + 1))


def no_max_steps(h5: Path) -> None:
    _edit_json(h5, lambda m: m["env_info"].pop("max_episode_steps"))


def unknown_obs_mode(h5: Path) -> None:
    _edit_json(h5, lambda m: m["env_info"]["env_kwargs"].update(obs_mode="x"))


LIES = {
    "seed-2**32": (_seeds(2**32), "outside ManiSkill's seed range"),
    "seed-2**63": (_seeds(2**63), "outside ManiSkill's seed range"),
    "env-id-of-other-states": (other_env, "goal_region, which PickCube-v1 does not have"),
    "control-mode-relabelled": (relabelled_mode, "outside pd_joint_delta_pos's bounds"),
    "no-control-mode": (no_control_mode, "no control mode"),
    "obs-mode-state-over-no-obs": (obs_mode_over_no_obs, "obs_mode is 'state', but episode 0's obs holds no"),
    "obs-mode-pointcloud-over-flat": (pointcloud_over_flat_state, "holds flat observations"),
    "an-episode-lost-an-actor": (one_episode_lost_an_actor, "episode 1: env_states/actors lack cube"),
    "a-record-lost-a-key": (one_record_lost_a_key, "episode 1: record lacks success, which the other"),
    "an-episode-lost-a-dataset": (one_episode_lost_a_dataset, "episode 1: holds no terminated, which the other"),
    "null-success": (null_success, "episode 1: record's success is None, where the other episodes' records hold a bool"),
    "max-steps-2**64": (max_steps_past_int32, "max_episode_steps is 18446744073709551616, expected a whole"),
    "null-default-mode": (null_default_mode, "default pd_joint_delta_pos, but the episodes were recorded"),
    "reset-seed-not-episode-seed": (reset_seed_not_episode_seed, "episode 1: reset_kwargs.seed 2 is not the episode_seed 1"),
    "no-max-steps": (no_max_steps, "env_info has no max_episode_steps"),
    "unknown-obs-mode": (unknown_obs_mode, "obs_mode 'x' is not an obs mode of PushCube-v1"),
    "null-seed": (null_seed, "episode 1: reset_kwargs.seed is None, expected a whole number"),
    "default-mode-assumed": (default_mode_assumed, "default pd_joint_delta_pos, but the episodes were recorded"),
}
COMMANDS = {
    "validate": ["validate", "{h5}"],
    "info": ["info", "{h5}"],
    "subsample": ["subsample", "{h5}", "--n", "1", "--seed", "0", "--out", "{out}"],
    "merge": ["merge", "{h5}", "{h5}", "--out", "{out}"],
    "export": ["export", "{h5}", "--format", "zarr", "--out", "{out}"],
    "audit": ["audit", "{h5}", "--out", "{out}"],
    "replay": ["replay", "{h5}", "-c", "pd_ee_delta_pos", "--out", "{out}"],
}


@pytest.mark.parametrize("command", list(COMMANDS))
@pytest.mark.parametrize("lie", list(LIES))
def test_a_lying_header_is_refused_by_every_command(base, tmp_path, run_cli, lie, command):
    h5 = tmp_path / "in" / "trajectory.h5"
    shutil.copytree(base.parent, h5.parent)
    edit, fragment = LIES[lie]
    edit(h5)
    out = tmp_path / "out"
    rc, stdout, err = run_cli(*[a.format(h5=h5, out=out) for a in COMMANDS[command]])
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, (rc, stdout, err)
    assert len(lines) == 1 and "Traceback" not in err, err
    assert str(h5.with_suffix("")) in lines[0] and fragment in lines[0], lines[0]
    assert not out.exists()


def test_sound_files_pass_the_consistency_check(tmp_path):
    """The embedded demos of both tasks, and a seed at the top of the range, are consistent."""
    from demokit.consistency import consistency_problems
    from demokit.formats.maniskill.read import ManiSkillSource

    for src_path in (PUSH, PICK):
        with ManiSkillSource(src_path) as src:
            assert consistency_problems(src) == []
    h5 = write_subset(PUSH, tmp_path / "t" / "trajectory.h5", [0, 1])
    _seeds(2**32 - 2)(h5)
    with ManiSkillSource(h5) as src:
        assert consistency_problems(src) == []


def test_state_names_come_from_the_env():
    from demokit.envfacts import env_facts

    assert "goal_site" in env_facts("PickCube-v1", "pd_joint_pos").state_names_of("actors")
    push = env_facts("PushCube-v1", "pd_joint_pos")
    assert "goal_region" in push.state_names_of("actors")
    assert push.state_names_of("articulations") == {"panda"}


def test_actions_just_past_the_bounds_are_accepted(tmp_path):
    """Planners and clipping leave actions on the bounds: a margin of 5% of each range is allowed."""
    from demokit.consistency import consistency_problems
    from demokit.formats.maniskill.read import ManiSkillSource

    h5 = write_subset(PUSH, tmp_path / "t" / "trajectory.h5", [0, 1])
    relabelled_mode(h5)
    with h5py.File(h5, "r+") as f:
        for name in ("traj_0", "traj_1"):
            a = f[f"{name}/actions"]
            a[...] = np.clip(a[()], -1.04, 1.04)
    with ManiSkillSource(h5) as src:
        assert consistency_problems(src) == []


def test_missing_states_rule_leaves_per_episode_objects_alone():
    """An episode lacking an object the env has and the other episodes name is named; an episode that names an
    object the env lacks (tasks that build another object per episode) is not."""
    from types import SimpleNamespace

    from demokit.consistency import _missing_names

    facts = SimpleNamespace(env_id="T-v1", state_names_of=lambda kind: frozenset({"table", "ycb-a"}))
    lost = [(0, {"actors": {"table", "ycb-a"}}), (1, {"actors": {"table"}}), (2, {"actors": {"table", "ycb-a"}})]
    assert [ep for ep, _ in _missing_names(lost, facts)] == [1]
    per_episode_object = [(0, {"actors": {"table", "ycb-a"}}), (1, {"actors": {"table", "ycb-b"}})]
    assert _missing_names(per_episode_object, facts) == []
    two = [(0, {"actors": {"table", "ycb-a"}}), (1, {"actors": {"table"}})]
    assert [ep for ep, _ in _missing_names(two, facts)] == [1]
