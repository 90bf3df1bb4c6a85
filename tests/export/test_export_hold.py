"""`export --hold N`: each episode ends with N frames of its final state and the action that holds still,
marked in the manifest; the frames before them are the unheld export's."""

from __future__ import annotations

import json

import numpy as np
import pytest
import zarr
from exports_helpers import CONTROL_MODE, state_replay

from demokit.export.hold import hold_action
from demokit.registry import open_source

HOLD = 5


def _zarr(path):
    root = zarr.open_group(str(path), mode="r")
    return {k: np.asarray(root["data"][k]) for k in root["data"]}, np.asarray(root["meta"]["episode_ends"])


def test_hold_appends_the_final_state_with_a_still_action(tmp_path_factory, tmp_path, run_cli):
    src = state_replay(tmp_path_factory, "PickCube-v1")
    plain, held = tmp_path / "plain", tmp_path / "held"
    assert run_cli("export", src, "--format", "zarr", "--out", plain)[0] == 0
    rc, _, err = run_cli("export", src, "--format", "zarr", "--hold", HOLD, "--out", held)
    assert rc == 0, err
    (a, a_ends), (b, b_ends) = _zarr(plain), _zarr(held)
    lengths = np.diff(np.concatenate([[0], a_ends]))
    assert list(np.diff(np.concatenate([[0], b_ends]))) == [n + HOLD for n in lengths]
    with open_source(src) as s:
        episodes = list(s.episodes())
    start_a = start_b = 0
    for ep, n in zip(episodes, lengths, strict=True):
        for key in (k for k in a if k != "done"):  # the episode's own frames are untouched
            np.testing.assert_array_equal(b[key][start_b : start_b + n], a[key][start_a : start_a + n])
        done = b["done"][start_b : start_b + n + HOLD] if "done" in b else None
        assert done is None or (done[-1] and not done[:-1].any())  # done moves to the last held frame
        tail = b["action"][start_b + n : start_b + n + HOLD]
        last = np.asarray(ep.actions)[-1]
        assert np.all(tail[:, :3] == 0) and np.all(tail[:, 3] == last[3])  # ee deltas 0, gripper as it was
        states = b["state"][start_b + n : start_b + n + HOLD]
        assert np.all(states == states[0])  # one repeated final observation
        start_a, start_b = start_a + n, start_b + n + HOLD
    m = json.loads((held / "manifest.json").read_text())
    assert m["parameters"]["hold"] == HOLD and "holds still" in m["results"]["hold_rule"]
    assert "hold" not in json.loads((plain / "manifest.json").read_text())["parameters"]
    # the card says so
    assert f"**Held final state:** each episode ends with {HOLD} added frames" in (held / "README.md").read_text()
    assert "Held final state" not in (plain / "README.md").read_text()
    # own statistics describe the file, held frames included
    stats = json.loads((held / "stats.json").read_text())
    assert stats != json.loads((plain / "stats.json").read_text())


@pytest.mark.parametrize(
    ("mode", "last", "want"),
    [
        ("pd_ee_delta_pos", [0.2, -0.1, 0.05, -1.0], [0.0, 0.0, 0.0, -1.0]),
        ("pd_joint_pos", [0.1] * 7 + [0.04], [0.1] * 7 + [0.04]),
    ],
)
def test_hold_action_per_controller_kind(mode, last, want):
    np.testing.assert_allclose(hold_action("PickCube-v1", mode, np.array(last)), want, rtol=0, atol=1e-7)


def test_negative_hold_is_one_line(tmp_path_factory, tmp_path, run_cli):
    src = state_replay(tmp_path_factory, "PickCube-v1")
    rc, _, err = run_cli("export", src, "--format", "zarr", "--hold", "-1", "--out", tmp_path / "x")
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert CONTROL_MODE == "pd_ee_delta_pos"
