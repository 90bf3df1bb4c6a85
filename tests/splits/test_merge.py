"""merge: renumbered ids, per-episode origins, duplicate seeds reported, mismatches refused."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from fixture_files import PICK, PUSH, write_subset

from demokit.errors import BadInput
from demokit.hashing import sha256_file
from demokit.splits import merge


@pytest.fixture
def two_push(tmp_path: Path) -> tuple[Path, Path]:
    a = write_subset(PUSH, tmp_path / "a" / "trajectory.h5", [0, 1, 2])
    b = write_subset(PUSH, tmp_path / "b" / "trajectory.h5", [2, 7])
    return a, b


def test_merge_renumbers_and_records_origins(run_cli, tmp_path, two_push):
    a, b = two_push
    rc, _, err = run_cli("merge", a, b, "--out", tmp_path / "m")
    assert rc == 0, err
    assert "5 episodes from 2 files" in err and "1 seeds appear in more than one input" in err
    meta = json.loads((tmp_path / "m" / "trajectory.json").read_text())
    eps = meta["episodes"]
    assert [e["episode_id"] for e in eps] == [0, 1, 2, 3, 4]
    assert [e["origin"]["episode_id"] for e in eps] == [0, 1, 2, 2, 7]
    assert [e["episode_seed"] for e in eps] == [e["origin"]["episode_seed"] for e in eps]
    assert eps[3]["origin"]["file"] == str(b.resolve()) and eps[3]["origin"]["sha256"] == sha256_file(b)
    assert meta["env_info"]["env_id"] == "PushCube-v1"
    m = json.loads((tmp_path / "m" / "manifest.json").read_text())
    assert m["kind"] == "merge" and m["results"]["episodes"] == 5
    assert m["results"]["origins"]["source_id"] == [0, 1, 2, 2, 7]
    assert m["results"]["origins"]["input"] == [0, 0, 0, 1, 1]
    assert m["results"]["duplicate_seeds_across_inputs"] == {"2": [2, 3]}
    assert [i["sha256"] for i in m["inputs"] if i["role"] == "input"] == [sha256_file(a), sha256_file(b)]
    with h5py.File(tmp_path / "m" / "trajectory.h5") as out, h5py.File(b) as src:
        assert sorted(out.keys()) == [f"traj_{i}" for i in range(5)]
        assert np.array_equal(out["traj_4/actions"][()], src["traj_7/actions"][()])


def test_merge_is_deterministic(tmp_path, two_push):
    r1 = merge(list(two_push), tmp_path / "m1")
    r2 = merge(list(two_push), tmp_path / "m2")
    assert sha256_file(r1.h5) == sha256_file(r2.h5)


def test_merge_of_a_merge_keeps_the_chain(tmp_path, two_push):
    a, b = two_push
    first = merge([a, b], tmp_path / "m1")
    again = merge([first.h5, a], tmp_path / "m2")
    eps = json.loads(again.json.read_text())["episodes"]
    assert eps[4]["origin"]["episode_id"] == 4 and eps[4]["origin"]["origin"]["episode_id"] == 7
    m = json.loads(again.manifest.read_text())
    assert m["parents"][0]["kind"] == "merge"


def test_mismatched_env_is_refused(run_cli, tmp_path, two_push):
    pick = write_subset(PICK, tmp_path / "pick" / "trajectory.h5", [0])
    rc, _, err = run_cli("merge", two_push[0], pick, "--out", tmp_path / "m")
    assert rc == 2 and "refusing to merge: the env id differs" in err and "PickCube-v1" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "m").exists()


@pytest.mark.parametrize("key, value", [("control_mode", "pd_ee_delta_pos"), ("obs_mode", "state")])
def test_mismatched_modes_are_refused(tmp_path, two_push, key, value):
    a, b = two_push
    js = b.with_suffix(".json")
    meta = json.loads(js.read_text())
    meta["env_info"]["env_kwargs"][key] = value
    for e in meta["episodes"]:
        e["control_mode"] = meta["env_info"]["env_kwargs"]["control_mode"]
    js.write_text(json.dumps(meta))
    if key == "obs_mode":  # b records what it says (flat state observations), so only the modes differ
        from demokit.layout import layout_for

        width = layout_for(["PushCube-v1"]).tasks["PushCube-v1"].size
        with h5py.File(b, "r+") as f:
            for name in [k for k in f if k.startswith("traj_")]:
                del f[name]["obs"]
                f[name]["obs"] = np.zeros((f[name]["actions"].shape[0] + 1, width), np.float32)
    with pytest.raises(BadInput, match=f"the {key.replace('_', ' ')} differs"):
        merge([a, b], tmp_path / "m")
    assert not (tmp_path / "m").exists()


def test_truncated_input_is_one_line(run_cli, tmp_path, two_push):
    a, b = two_push
    data = b.read_bytes()
    b.write_bytes(data[: len(data) // 3])
    rc, _, err = run_cli("merge", a, b, "--out", tmp_path / "m")
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "m").exists()


def test_merge_needs_two_files(run_cli, tmp_path, two_push):
    rc, _, err = run_cli("merge", two_push[0], "--out", tmp_path / "m")
    assert rc == 2 and "at least two" in err
