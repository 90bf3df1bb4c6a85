"""EnvFacts: every fact about an (env, control mode) from one env build, cached once on disk."""

from __future__ import annotations

import dataclasses
import json

import pytest

from demokit import envfacts
from demokit.envfacts import EnvFacts, Kinematics, env_facts

FAKE = EnvFacts(
    env_id="PushCube-v1",
    control_mode="pd_joint_pos",
    state_fields=(("agent/qpos", 9), ("extra/goal_pos", 3)),
    action_dim=2,
    action_low=(-1.0, -1.0),
    action_high=(1.0, 1.0),
    action_parts=(("arm", 0, 1), ("gripper", 1, 2)),
    control_freq=20.0,
    max_episode_steps=50,
    kinematics=Kinematics("robot.urdf", "tcp", 9),
)


@pytest.fixture
def builds(tmp_path, monkeypatch):
    """A private cache and a counted, fake env build."""
    monkeypatch.setenv("DEMOKIT_CACHE", str(tmp_path))
    calls: list[tuple[str, str]] = []

    def derive(env_id, control_mode):
        calls.append((env_id, control_mode))
        return dataclasses.replace(FAKE, env_id=env_id, control_mode=control_mode or "pd_joint_pos")

    monkeypatch.setattr(envfacts, "_derive", derive)
    env_facts.cache_clear()
    yield calls
    env_facts.cache_clear()


def test_one_build_then_the_disk_cache(builds, tmp_path):
    first = env_facts("PushCube-v1", "pd_ee_delta_pos")
    env_facts.cache_clear()
    assert env_facts("PushCube-v1", "pd_ee_delta_pos") == first
    assert builds == [("PushCube-v1", "pd_ee_delta_pos")]
    files = sorted(p.name for p in (tmp_path / "envfacts").iterdir())
    assert len(files) == 1 and files[0].startswith(f"PushCube-v1-pd_ee_delta_pos-v{envfacts.VERSION}-mani_skill-")


def test_the_default_mode_is_also_stored_under_its_name(builds, tmp_path):
    assert env_facts("PushCube-v1").control_mode == "pd_joint_pos"
    env_facts.cache_clear()
    env_facts("PushCube-v1", "pd_joint_pos")
    assert builds == [("PushCube-v1", "")]
    assert len(list((tmp_path / "envfacts").iterdir())) == 2


@pytest.mark.parametrize("content", ["{not json", json.dumps({"version": 0}), json.dumps({"version": 1})])
def test_an_unreadable_or_old_cache_file_is_derived_again(builds, content):
    path = envfacts.cache_path("PushCube-v1", "pd_joint_pos")
    path.parent.mkdir(parents=True)
    path.write_text(content)
    assert env_facts("PushCube-v1", "pd_joint_pos") == FAKE
    assert len(builds) == 1
    assert EnvFacts.from_dict(json.loads(path.read_text())) == FAKE


def test_action_names_from_the_controller_parts():
    ee = dataclasses.replace(
        FAKE, control_mode="pd_ee_delta_pos", action_dim=4, action_parts=(("arm", 0, 3), ("gripper", 3, 4))
    )
    ee = dataclasses.replace(ee, action_low=(-1.0,) * 4, action_high=(1.0,) * 4)
    assert ee.action_names == ["ee.dx", "ee.dy", "ee.dz", "gripper"]


def test_the_old_entry_points_read_the_same_facts():
    """task_fields, export.env_facts, action_spec and robot_kinematics are views of one EnvFacts."""
    from demokit.action_spec import action_spec
    from demokit.export.inputs import env_facts as export_facts
    from demokit.layout import task_fields
    from demokit.viz.kinematics import robot_kinematics

    facts = env_facts("PushCube-v1", "pd_ee_delta_pos")
    assert export_facts("PushCube-v1", "pd_ee_delta_pos") == (4, 20)
    assert action_spec("PushCube-v1", "pd_ee_delta_pos").names == facts.action_names
    assert action_spec("PushCube-v1", "pd_ee_delta_pos").names == ["ee.dx", "ee.dy", "ee.dz", "gripper"]
    default = env_facts("PushCube-v1")
    assert [(f.name, f.size) for f in task_fields("PushCube-v1").fields] == list(default.state_fields)
    assert task_fields("PushCube-v1").size == 35
    assert robot_kinematics("PushCube-v1") == default.kinematics
    assert default.max_episode_steps == 50
