"""Bad input: one clear line on stderr naming the file and the problem, exit 2, no traceback."""

import json
import shutil

import h5py
import pytest
from fixture_files import PUSH, write_subset


def _assert_one_line_error(rc, out, err, *fragments):
    assert rc == 2, (rc, out, err)
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for f in fragments:
        assert f in lines[0], lines[0]


@pytest.fixture
def copy(tmp_path):
    h5 = write_subset(PUSH, tmp_path / "t" / "trajectory.h5", [0, 1, 2])
    return h5


def test_missing_json(copy, run_cli):
    copy.with_suffix(".json").unlink()
    _assert_one_line_error(*run_cli("info", copy), str(copy), ".json", "missing")


def test_truncated_h5(copy, run_cli):
    data = copy.read_bytes()
    copy.write_bytes(data[: len(data) // 2])
    _assert_one_line_error(*run_cli("validate", copy), str(copy), "truncated or corrupt")


def test_corrupt_h5(copy, run_cli):
    copy.write_bytes(b"\x00not hdf5" * 1000)
    _assert_one_line_error(*run_cli("info", copy), str(copy), "truncated or corrupt")


def test_json_missing_an_episode(copy, run_cli):
    js = copy.with_suffix(".json")
    meta = json.loads(js.read_text())
    meta["episodes"] = meta["episodes"][:2]
    js.write_text(json.dumps(meta))
    _assert_one_line_error(*run_cli("info", copy), str(copy), "traj_2", "not in the .json")
    rc, _, err = run_cli("validate", copy)
    assert rc == 2 and "group traj_2 is in the .h5 but not in the .json" in err


def test_json_length_changed(copy, run_cli):
    js = copy.with_suffix(".json")
    meta = json.loads(js.read_text())
    meta["episodes"][1]["elapsed_steps"] += 5
    js.write_text(json.dumps(meta))
    _assert_one_line_error(*run_cli("info", copy), "episode 1", "steps")


def test_h5_missing_an_episode(copy, run_cli):
    with h5py.File(copy, "a") as f:
        del f["traj_1"]
    _assert_one_line_error(*run_cli("info", copy), "episode 1", "no group traj_1")


def test_directory_instead_of_file(tmp_path, run_cli):
    (tmp_path / "empty").mkdir()
    _assert_one_line_error(*run_cli("info", tmp_path / "empty"), "is a directory")


def test_no_such_file(tmp_path, run_cli):
    _assert_one_line_error(*run_cli("validate", tmp_path / "nope.h5"), "no such file")


def test_unknown_env_id(copy, run_cli):
    js = copy.with_suffix(".json")
    meta = json.loads(js.read_text())
    meta["env_info"]["env_id"] = "PushCubeX-v9"
    js.write_text(json.dumps(meta))
    _assert_one_line_error(*run_cli("info", copy), "unknown ManiSkill env id 'PushCubeX-v9'")


def test_nan_is_reported_by_validate(copy, run_cli):
    with h5py.File(copy, "a") as f:
        f["traj_2/actions"][4, 1] = float("nan")
    rc, _, err = run_cli("validate", copy)
    assert rc == 2 and "episode 2: actions has NaN/Inf at steps 4" in err


def test_debug_shows_traceback(copy, run_cli):
    from demokit.errors import BadInput

    copy.with_suffix(".json").unlink()
    with pytest.raises(BadInput):
        run_cli("--debug", "info", copy)


def test_valid_copy_validates(copy, run_cli, tmp_path):
    rc, _, err = run_cli("validate", copy)
    assert rc == 0, err
    shutil.rmtree(copy.parent)


def _narrow_first_episode(h5):
    with h5py.File(h5, "r+") as f:
        a = f["traj_0/actions"][()]
        del f["traj_0/actions"]
        f["traj_0/actions"] = a[:, :3]


def test_the_action_size_comes_from_the_controller_not_episode_0(copy, run_cli):
    """Episode 0 is the odd one: it is blamed, with where the file's action size comes from."""
    _narrow_first_episode(copy)
    rc, out, err = run_cli("validate", copy)
    assert rc == 2
    assert out.splitlines() == [
        f"{copy}: episode 0: actions have 3 columns, the file's action size is 8 (PushCube-v1 under pd_joint_pos)"
    ], out


def test_without_a_known_controller_the_majority_sets_the_action_size(copy, run_cli):
    _narrow_first_episode(copy)
    js = copy.with_suffix(".json")
    meta = json.loads(js.read_text())
    meta["env_info"]["env_id"] = "PushCubeX-v9"
    js.write_text(json.dumps(meta))
    rc, out, err = run_cli("validate", copy)
    assert rc == 2
    lines = out.splitlines()
    assert "unknown ManiSkill env id 'PushCubeX-v9'" in lines[0]
    assert lines[1:] == [
        f"{copy}: episode 0: actions have 3 columns, the file's action size is 8 (the width of 2 of 3 episodes)"
    ], out


def test_a_newline_in_a_path_is_quoted_and_stays_on_one_line(tmp_path, run_cli):
    h5 = write_subset(PUSH, tmp_path / "a\nb" / "trajectory.h5", [0, 1])

    def quoted(p):
        return "'" + str(p).replace("\n", "\\n") + "'"

    rc, _, err = run_cli("validate", h5)
    assert rc == 0 and err.count("\n") == 1 and f"{quoted(h5)}: valid" in err, err
    rc, _, err = run_cli("subsample", h5, "--n", "1", "--seed", "0", "--out", tmp_path / "o\nut")
    assert rc == 0 and err.count("\n") == 1 and quoted(tmp_path / "o\nut") in err, err
    h5.with_suffix(".json").write_text("{")
    for command in ("info", "validate"):
        rc, _, err = run_cli(command, h5)
        _assert_one_line_error(rc, "", err, f"{quoted(h5.with_suffix('.json'))}: not valid JSON")
