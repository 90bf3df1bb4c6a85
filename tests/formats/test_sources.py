import json
import subprocess
import sys

import numpy as np
from fixture_files import PICK, PUSH, write_subset

from demokit.formats.maniskill.read import ManiSkillSource
from demokit.hashing import sha256_file
from demokit.registry import open_source


def test_reader_yields_fixture_episodes_lazily():
    with ManiSkillSource(PUSH) as src:
        assert len(src) == 120
        assert src.env_id == "PushCube-v1" and src.control_mode == "pd_joint_pos" and src.obs_mode == "none"
        ep = next(iter(src))
        t = ep.num_steps
        assert ep.actions.shape == (t, 8) and ep.actions.dtype == np.float32
        assert ep.env_states["articulations"]["panda"].shape == (t + 1, 31)
        assert ep.env_states["actors"]["cube"].shape == (t + 1, 13)
        assert ep.success.shape == (t,) and ep.final_success()
        assert ep.flat_obs() is None  # obs_mode none: an empty obs group
        assert ep.record.episode_seed == 0 and ep.record.reset_kwargs["seed"] == 0
        assert ep.record.elapsed_steps == t


def test_writer_round_trip_and_deterministic_bytes(tmp_path):
    a = write_subset(PICK, tmp_path / "a" / "trajectory.h5", [3, 1, 4])
    b = write_subset(PICK, tmp_path / "b" / "trajectory.h5", [3, 1, 4])
    assert sha256_file(a) == sha256_file(b)
    assert a.with_suffix(".json").read_bytes() == b.with_suffix(".json").read_bytes()
    with ManiSkillSource(PICK) as orig, open_source(a) as copy:
        assert copy.ids == [3, 1, 4]
        for e0, e1 in zip(orig.episodes([3, 1, 4]), copy, strict=True):
            assert e0.record == e1.record
            np.testing.assert_array_equal(e0.actions, e1.actions)
            np.testing.assert_array_equal(e0.env_states["actors"]["cube"], e1.env_states["actors"]["cube"])
            np.testing.assert_array_equal(e0.success, e1.success)


def test_copy_from_equals_write(tmp_path):
    from demokit.formats.maniskill.write import ManiSkillWriter

    written = write_subset(PUSH, tmp_path / "w" / "trajectory.h5", [5, 6])
    copied = tmp_path / "c" / "trajectory.h5"
    copied.parent.mkdir()
    with ManiSkillSource(PUSH) as src, ManiSkillWriter(copied, src.env_info, "test", "fixture subset") as w:
        for rec in src.records[5:7]:
            w.copy_from(src.h5, rec)
    with ManiSkillSource(written) as x, ManiSkillSource(copied) as y:
        for e0, e1 in zip(x, y, strict=True):
            np.testing.assert_array_equal(e0.actions, e1.actions)
            np.testing.assert_array_equal(
                e0.env_states["articulations"]["panda"], e1.env_states["articulations"]["panda"]
            )


def test_demokit_written_subset_replays_in_maniskill(tmp_path):
    sub = write_subset(PUSH, tmp_path / "sub" / "trajectory.h5", [0, 7])
    cmd = [
        sys.executable,
        "-m",
        "mani_skill.trajectory.replay_trajectory",
        "--traj-path",
        str(sub),
        "--save-traj",
        "--obs-mode",
        "state",
        "-b",
        "physx_cpu",
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    replayed = sub.parent / "trajectory.state.pd_joint_pos.physx_cpu.json"
    data = json.loads(replayed.read_text())
    assert [e["episode_id"] for e in data["episodes"]] == [0, 1]  # ManiSkill renumbers its outputs
    assert all(e["success"] for e in data["episodes"])
    with ManiSkillSource(replayed) as r:
        ep = next(iter(r))
        assert ep.obs.shape == (ep.num_steps + 1, 35)


def test_one_format_detector_for_every_path(tmp_path):
    """Formats are told from files alone; a folder neither format claims is None."""
    from demokit.formats.maniskill.detect import is_maniskill
    from demokit.registry import export_format

    lerobot, zarr, neither = tmp_path / "l", tmp_path / "z", tmp_path / "n"
    (lerobot / "meta").mkdir(parents=True)
    (lerobot / "meta" / "info.json").write_text("{}")
    (zarr / "data").mkdir(parents=True)
    (zarr / ".zgroup").write_text("{}")
    neither.mkdir()
    (neither / ".zgroup").write_text("{}")  # a bare group: no meta/ nor data/
    assert [export_format(p) for p in (lerobot, zarr, neither, PUSH)] == ["lerobot", "zarr", None, None]
    assert is_maniskill(PUSH) and is_maniskill(PUSH.parent) and not is_maniskill(lerobot)


def test_open_source_gives_a_source(push_small):
    from demokit.formats.base import Source

    with open_source(push_small) as src:
        assert isinstance(src, Source)
        assert src.format == "maniskill" and list(src.lengths()) == [len(e.actions) for e in src.episodes()]


def test_lerobot_loads_in_threads_take_turns(tmp_path_factory, monkeypatch):
    """Two threads opening LeRobot exports at once (a study's two trainings checking their data) load one at a
    time: LeRobot's loader shares tqdm's class-wide lock, which one thread deleted under the other."""
    import threading
    import time
    from concurrent.futures import ThreadPoolExecutor

    import lerobot.datasets.lerobot_dataset as lerobot_dataset
    from exports_helpers import short_export

    root = short_export(tmp_path_factory)
    real, inside, most = lerobot_dataset.LeRobotDataset, [0], [0]
    count = threading.Lock()

    def counted(*args, **kwargs):
        with count:
            inside[0] += 1
            most[0] = max(most[0], inside[0])
        time.sleep(0.2)
        try:
            return real(*args, **kwargs)
        finally:
            with count:
                inside[0] -= 1

    monkeypatch.setattr(lerobot_dataset, "LeRobotDataset", counted)
    with ThreadPoolExecutor(4) as pool:
        lengths = list(pool.map(lambda _: len(open_source(root)), range(4)))
    assert lengths == [3] * 4 and most[0] == 1
