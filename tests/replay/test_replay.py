"""replay: ManiSkill's own replay, worker-independent output, drops recorded with their reason."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from fixture_files import PUSH, write_subset

from demokit.errors import BadInput
from demokit.hashing import sha256_file
from demokit.replay import ReplayOptions, replay_file, shard_plan, shard_size_for

TARGET = "pd_ee_delta_pos"


def _with_short(out_h5: Path, full: list[int], short: int, steps: int = 8) -> Path:
    """PushCube episodes ``full`` as recorded, then episode ``short`` cut to its first ``steps`` actions (a
    replay of it cannot succeed: the cube has not moved yet)."""
    import dataclasses

    from demokit.episode import slice_tree
    from demokit.formats.maniskill.read import ManiSkillSource
    from demokit.formats.maniskill.write import ManiSkillWriter

    out_h5.parent.mkdir(parents=True)
    with ManiSkillSource(PUSH) as src, ManiSkillWriter(out_h5, src.env_info, "test", "short episode") as w:
        for ep in src.episodes(full + [short]):
            if ep.episode_id == short:
                ep.actions = ep.actions[:steps]
                ep.env_states = slice_tree(ep.env_states, slice(0, steps + 1))
                for flag in ("success", "terminated", "truncated", "fail"):
                    if getattr(ep, flag) is not None:
                        setattr(ep, flag, getattr(ep, flag)[:steps])
                ep.record = dataclasses.replace(ep.record, elapsed_steps=steps, success=False)
            w.write(ep)
    return out_h5


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    """PushCube episode 0 and a cut-short episode 2, to pd_ee_delta_pos + state, with 1 and 2 workers."""
    root = tmp_path_factory.mktemp("replay")
    src = _with_short(root / "src" / "trajectory.h5", [0], 2)
    r1 = replay_file(src, root / "w1", ReplayOptions(TARGET, "state", workers=1, shard_size=1))
    r2 = replay_file(src, root / "w2", ReplayOptions(TARGET, "state", workers=2, shard_size=1))
    return r1, r2


def test_workers_do_not_change_the_output(converted):
    r1, r2 = converted
    assert sha256_file(r1.h5) == sha256_file(r2.h5)
    assert sha256_file(r1.json) == sha256_file(r2.json)


def test_converted_file_records_the_new_modes(converted):
    r1, _ = converted
    meta = json.loads(r1.json.read_text())
    src = json.loads(PUSH.with_suffix(".json").read_text())["episodes"]
    kw = meta["env_info"]["env_kwargs"]
    assert kw["control_mode"] == TARGET and kw["obs_mode"] == "state"
    assert meta["env_info"]["env_id"] == "PushCube-v1"
    assert [e["episode_id"] for e in meta["episodes"]] == [0]
    for e in meta["episodes"]:
        assert e["control_mode"] == TARGET and e["success"] is True
        assert e["episode_seed"] == src[e["episode_id"]]["episode_seed"]
        assert e["reset_kwargs"] == src[e["episode_id"]]["reset_kwargs"]
    with h5py.File(r1.h5) as f:
        g = f["traj_0"]
        t = g["actions"].shape[0]
        assert g["actions"].shape == (t, 4)  # 3 end-effector deltas + gripper
        assert g["obs"].shape == (t + 1, 35) and g["obs"].dtype == np.float32
        assert np.isfinite(g["obs"][()]).all()
        assert g["env_states/actors/cube"].shape[0] == t + 1


def test_replay_manifest_records_the_drop_and_the_id_map(converted):
    r1, _ = converted
    assert r1.converted == 1 and [d["source_id"] for d in r1.dropped] == [2]
    m = json.loads(r1.manifest.read_text())
    assert m["kind"] == "replay"
    res = m["results"]
    assert res["episodes_in"] == 2 and res["converted"] == 1
    d = res["dropped"][0]
    assert (
        d["source_id"] == 2
        and d["reason_code"] == "replay_failed"
        and "did not end in success" in d["reason"]
    )
    assert d["steps_before"] == 8 and d["steps_after"] == 8
    assert res["id_map"]["episode_id"] == [0] and res["id_map"]["source_id"] == [0]
    src = json.loads(PUSH.with_suffix(".json").read_text())["episodes"][:1]
    assert res["lengths_before"]["total"] == sum(e["elapsed_steps"] for e in src) + 8
    assert res["lengths_after"]["total"] == sum(res["id_map"]["steps_after"])
    p = m["parameters"]
    assert p["maniskill_replay"]["entry"] == "mani_skill.trajectory.replay_trajectory.main"
    assert p["maniskill_replay"]["args"]["target_control_mode"] == TARGET
    assert p["shard_sizes"] == [1, 1] and p["source_control_mode"] == "pd_joint_pos"
    assert m["outputs"][0]["sha256"] == sha256_file(r1.h5)
    assert m["inputs"][0]["sha256"] == sha256_file(r1.out.parent / "src" / "trajectory.h5")


def test_shard_plan_depends_on_the_episode_count_only():
    assert [len(r) for r in shard_plan(120)] == [30] * 4
    assert [len(r) for r in shard_plan(4)] == [1, 1, 1, 1]
    assert shard_size_for(1000) == 32
    assert [list(r) for r in shard_plan(5, 2)] == [[0, 1], [2, 3], [4]]


def test_no_successful_replay_writes_nothing_unless_kept(tmp_path):
    src = _with_short(tmp_path / "short" / "trajectory.h5", [], 3)
    with pytest.raises(BadInput, match="none of the 1 episodes replayed successfully"):
        replay_file(src, tmp_path / "out", ReplayOptions(TARGET, "state"))
    assert not (tmp_path / "out").exists()
    kept = replay_file(src, tmp_path / "kept", ReplayOptions(TARGET, "state", keep_failed=True))
    assert kept.converted == 1 and kept.dropped == []
    assert json.loads(kept.json.read_text())["episodes"][0]["success"] is False


def test_bad_target_mode_is_one_line_and_writes_nothing(run_cli, tmp_path):
    out = tmp_path / "out"
    rc, _, err = run_cli("replay", PUSH, "--control-mode", "pd_nonsense", "--count", "1", "--out", out)
    assert rc == 2 and len(err.strip().splitlines()) == 1, err  # refused before ManiSkill's replay starts
    assert "--control-mode 'pd_nonsense' is not a control mode of PushCube-v1" in err and "in pd_joint_pos" in err
    assert not out.exists()


def test_cli_requires_out_outside_a_workspace(run_cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli("replay", PUSH, "--control-mode", TARGET)
    assert rc == 2 and "--out" in err
    rc, _, err = run_cli("replay", PUSH, "--control-mode", TARGET, "--count", "0", "--out", tmp_path / "o")
    assert rc == 2 and "--count 0" in err and not (tmp_path / "o").exists()


@pytest.mark.slow
def test_state_dict_and_rgb_obs(tmp_path):
    short = write_subset(PUSH, tmp_path / "short" / "trajectory.h5", [2])
    sd = replay_file(short, tmp_path / "sd", ReplayOptions(TARGET, "state_dict"))
    with h5py.File(sd.h5) as f:
        assert "agent" in f["traj_0/obs"] and "extra" in f["traj_0/obs"]
    rgb = replay_file(short, tmp_path / "rgb", ReplayOptions(None, "rgb"))
    meta = json.loads(rgb.json.read_text())
    assert meta["env_info"]["env_kwargs"]["obs_mode"] == "rgb"
    with h5py.File(rgb.h5) as f:
        t = f["traj_0/actions"].shape[0]
        cams = f["traj_0/obs/sensor_data"]
        img = cams[next(iter(cams))]["rgb"]
        assert img.shape[0] == t + 1 and img.shape[-1] == 3 and img.dtype == np.uint8


@pytest.mark.slow
def test_full_pushcube_conversion(tmp_path):
    r = replay_file(PUSH, tmp_path / "all", ReplayOptions(TARGET, "state", workers=2))
    # ManiSkill's single-process replay keeps 119 of 120 here (simulator state carries over between the
    # episodes of one env, so which episodes fail depends on the split); demokit's fixed shards of 30 keep all
    # 120, whatever --workers is.
    # measured (bench/results/replay.md): ManiSkill -n 1 keeps 119/120, -n 2 and demokit keep 120/120
    assert r.episodes_in == 120 and r.converted == 120 and r.dropped == []
