"""Control and obs modes are checked against the env's own robot and env class before any simulator starts,
by one function (``demokit.envmodes.check_modes``) in every command that takes them: one line, exit 2, the
valid modes listed, the source file's real control mode named."""

from __future__ import annotations

import types

import pytest
from fixture_files import PUSH, patch_everywhere, write_subset

from demokit import envmodes
from demokit.errors import BadInput
from demokit.workspace import WorkspaceDefaults

ENV = "PushCube-v1"


@pytest.fixture
def no_simulator(monkeypatch):
    """Any env build or ManiSkill replay fails the test."""

    def refuse(*a, **k):
        raise AssertionError("a simulator was started")

    import demokit.pipeline  # noqa: F401 (every module that could build an env, loaded: each binding patched)
    import demokit.replay.core as core
    import demokit.sim as sim

    assert patch_everywhere(monkeypatch, sim, "make_env", refuse) >= 3  # sim, envmodes and their importers
    monkeypatch.setattr(core, "executor_for", refuse)  # the shards of ManiSkill replay


def _one_line(rc: int, err: str) -> str:
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and len(lines[0]) < 400, lines
    return lines[0]


def test_replay_refuses_an_unknown_control_mode_before_any_simulator(run_cli, tmp_path, no_simulator):
    src = write_subset(PUSH, tmp_path / "src" / "trajectory.h5", [0])
    envmodes.env_modes(ENV)  # remembered (as on any machine that ran demokit once)
    line = _one_line(*run_cli("replay", src, "-c", "not_a_mode", "-o", "state", "--out", tmp_path / "o")[::2])
    assert "--control-mode 'not_a_mode'" in line and "pd_ee_{delta_pos,delta_pose," in line
    assert "is in pd_joint_pos" in line and "pd_ee_delta_pos source" not in line  # the source's real mode
    line = _one_line(
        *run_cli("replay", src, "-c", "pd_ee_delta_pos", "-o", "bogus", "--out", tmp_path / "o")[::2]
    )
    assert "--obs-mode 'bogus'" in line and "state_dict" in line and "rgb, depth" in line
    assert not (tmp_path / "o").exists()


def test_generate_refuses_bad_modes_before_the_expert_runs(run_cli, tmp_path, no_simulator):
    envmodes.env_modes(ENV)
    base = ("generate", "--env", ENV, "--expert", "scripted", "--n", "1", "--out", tmp_path / "g")
    assert "--control-mode 'nope'" in _one_line(*run_cli(*base, "--control-mode", "nope")[::2])
    assert "--obs-mode 'rgb+nope'" in _one_line(*run_cli(*base, "--obs-mode", "rgb+nope")[::2])
    assert not (tmp_path / "g").exists()


def test_eval_refuses_a_policy_whose_control_mode_the_env_lacks(tmp_path, no_simulator):
    from demokit.evaluation.evaluate import EvalConfig, eval_plan
    from demokit.manifest import Manifest
    from demokit.manifest_types import ExportManifest

    m = Manifest.of(ExportManifest(control_mode="pd_bogus", layout={}))
    ckpt = types.SimpleNamespace(layout=object(), manifest=m, run_dir=tmp_path, pretrained=tmp_path)
    import demokit.evaluation.evaluate as ev

    ev.layout_for_env, saved = (lambda layout, env: layout), ev.layout_for_env
    try:
        with pytest.raises(BadInput, match="`control_mode` 'pd_bogus' is not a control mode of PushCube-v1"):
            eval_plan(ckpt, EvalConfig(policy=tmp_path, env_id=ENV))
    finally:
        ev.layout_for_env = saved


def test_pipeline_checks_its_modes_before_any_step(tmp_path, monkeypatch, no_simulator):
    import demokit.pipeline as pipeline
    import demokit.pipeline.main_job as main_job

    monkeypatch.setattr(main_job, "CONTROL_MODE", "not_a_mode")
    monkeypatch.setattr(main_job, "STEPS", [("boom", lambda ws, cfg: pytest.fail("a step ran"))])
    ws = types.SimpleNamespace(tasks=[ENV], root=tmp_path / "ws", defaults=WorkspaceDefaults())
    monkeypatch.setattr(main_job, "open_workspace", lambda cfg: (ws, None))
    with pytest.raises(BadInput, match="'not_a_mode' is not a control mode of PushCube-v1"):
        pipeline.run_pipeline(pipeline.PipelineConfig(workspace=tmp_path / "ws"))


def test_modes_come_from_the_agent_class_without_an_env(monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("an env was built")

    monkeypatch.setattr(envmodes, "make_env", refuse)
    m = envmodes._registry_modes(ENV)
    assert m["robot"] == "panda" and m["control_modes"][:2] == ["pd_joint_delta_pos", "pd_joint_pos"]
    assert "pd_ee_delta_pos" in m["control_modes"] and "any_textures" in m["obs_modes"]
    assert envmodes._class_control_modes("no_such_robot") is None


@pytest.mark.parametrize(
    "mode",
    ["state", "state_dict", "none", "rgb", "rgbd", "rgb+depth", "state+rgb", "pointcloud", "sensor_data",
     "depth+segmentation+state_dict", "bogus", "rgb+bogus", "any_textures", ""],
)  # fmt: skip
def test_obs_rule_is_maniskills(mode):
    from mani_skill.envs.utils.observations import parse_obs_mode_to_struct

    try:
        parse_obs_mode_to_struct(mode)
        theirs = mode != "any_textures"  # BaseEnv takes it by name, then cannot parse it
    except AssertionError:
        theirs = False
    assert envmodes.obs_mode_ok(mode, envmodes.env_modes(ENV)) == theirs
