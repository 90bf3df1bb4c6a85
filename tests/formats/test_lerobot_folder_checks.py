"""`demokit validate` on any LeRobot v3.0 dataset, not only demokit's: one written by LeRobot's own
``LeRobotDataset.create`` + ``add_frame`` path (with a video feature), then each defect injected into a copy;
every defect is one line naming the file, exit 2."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

DATA = "data/chunk-000/file-000.parquet"
EPISODES = "meta/episodes/chunk-000/file-000.parquet"
VIDEO = "videos/observation.images.cam/chunk-000/file-000.mp4"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    """Three episodes (5, 6 and 7 frames at 10 fps) of state, action and one camera, as LeRobot records."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path_factory.mktemp("lerobot-made") / "ds"
    features = {
        "observation.state": {"dtype": "float32", "shape": (3,), "names": ["a", "b", "c"]},
        "action": {"dtype": "float32", "shape": (2,), "names": ["x", "y"]},
        "observation.images.cam": {"dtype": "video", "shape": (32, 32, 3), "names": ["height", "width", "channels"]},
    }  # fmt: skip
    ds = LeRobotDataset.create("local/recorded", fps=10, root=root, features=features, robot_type="toy")
    rng = np.random.default_rng(0)
    for ep in range(3):
        for _ in range(5 + ep):
            ds.add_frame({
                "observation.state": rng.normal(size=3).astype(np.float32),
                "action": rng.normal(size=2).astype(np.float32),
                "observation.images.cam": rng.integers(0, 255, (32, 32, 3), dtype=np.uint8),
                "task": "push",
            })  # fmt: skip
        ds.save_episode()
    ds.finalize()
    return root


def _column(root: Path, rel: str, name: str, edit: Callable[[np.ndarray], None]) -> None:
    """Rewrite one column of a parquet file after ``edit`` changed its values in place."""
    table = pq.read_table(root / rel)
    col = table[name].combine_chunks()
    if pa.types.is_fixed_size_list(col.type):
        values = col.flatten().to_numpy().reshape(len(col), -1).copy()
        edit(values)
        new = pa.FixedSizeListArray.from_arrays(
            pa.array(values.reshape(-1), col.type.value_type), values.shape[1]
        )
    else:
        values = col.to_numpy(zero_copy_only=False).copy()
        edit(values)
        new = pa.array(values, col.type)
    pq.write_table(table.set_column(table.schema.get_field_index(name), name, new), root / rel)


def _json(root: Path, rel: str, edit: Callable[[dict], None]) -> None:
    data = json.loads((root / rel).read_text())
    edit(data)
    (root / rel).write_text(json.dumps(data))


def _split_data_file(root: Path) -> None:
    """The data in two files of one chunk, the second with float64 actions (a bad aggregation)."""
    table = pq.read_table(root / DATA)
    pq.write_table(table.slice(0, 11), root / DATA)
    rest = table.slice(11)
    i = rest.schema.get_field_index("action")
    pq.write_table(rest.set_column(i, "action", rest["action"].cast(pa.list_(pa.float64(), 2))),
                   root / "data/chunk-000/file-001.parquet")  # fmt: skip


def _set(i: int, value) -> Callable[[np.ndarray], None]:
    def edit(a: np.ndarray) -> None:
        a.flat[i] = value

    return edit


DEFECTS: dict[str, tuple[Callable[[Path], None], str, str]] = {
    # name: (damage, the file the line names, words the line holds)
    "timestamp off its fps": (lambda r: _column(r, DATA, "timestamp", _set(7, 0.25)), "data", "timestamp"),
    "frame_index gap": (lambda r: _column(r, DATA, "frame_index", _set(13, 9)), "data", "frame_index"),
    "episode_index not contiguous": (
        lambda r: _column(r, DATA, "episode_index", _set(6, 0)),
        "data",
        "episode_index",
    ),  # fmt: skip
    "index not 0..N-1": (lambda r: _column(r, DATA, "index", _set(4, 99)), "data", "column index"),
    "non-finite state": (
        lambda r: _column(r, DATA, "observation.state", _set(5, np.nan)),
        DATA,
        "observation.state has NaN/Inf at frames 1",
    ),
    "stats not finite": (
        lambda r: _json(r, "meta/stats.json", lambda s: s["action"].update(mean=[None, 0.0])),
        "meta/stats.json",
        "action",
    ),  # fmt: skip
    "stats out of range": (
        lambda r: _json(
            r,
            "meta/stats.json",
            lambda s: s["observation.state"].update(
                max=s["observation.state"]["min"], mean=s["observation.state"]["min"]
            ),
        ),
        "meta/stats.json",
        "outside",
    ),
    "negative std": (
        lambda r: _json(r, "meta/stats.json", lambda s: s["action"].update(std=[-1.0, 1.0])),
        "meta/stats.json",
        "std",
    ),  # fmt: skip
    "fps zero": (lambda r: _json(r, "meta/info.json", lambda i: i.update(fps=0)), "meta/info.json", "'fps' is 0"),
    "video file missing": (lambda r: (r / VIDEO).unlink(), VIDEO, "missing"),
    "video span past the file": (
        lambda r: [
            _column(r, EPISODES, f"videos/observation.images.cam/{k}", _set(2, v))
            for k, v in (("from_timestamp", 8.0), ("to_timestamp", 8.7))
        ],
        VIDEO,
        "lasts",
    ),  # fmt: skip
    "video span not length/fps": (
        lambda r: _column(r, EPISODES, "videos/observation.images.cam/to_timestamp", _set(1, 1.6)),
        VIDEO,
        "frames at 10 fps",
    ),  # fmt: skip
    "chunks disagree on a type": (_split_data_file, "data/chunk-000/file-001.parquet", "columns differ"),
    "a declared feature missing": (
        lambda r: _json(
            r,
            "meta/info.json",
            lambda i: i["features"].update(
                {"observation.velocity": {"dtype": "float32", "shape": [2], "names": None}}
            ),
        ),
        DATA,
        "observation.velocity",
    ),
    "total_frames wrong": (
        lambda r: _json(r, "meta/info.json", lambda i: i.update(total_frames=17)),
        "meta/info.json",
        "total_frames",
    ),  # fmt: skip
    "episode table against the data": (
        lambda r: _column(r, EPISODES, "length", _set(1, 5)),
        "meta/episodes",
        "length",
    ),  # fmt: skip
}


def test_a_dataset_lerobot_recorded_is_valid(recorded, run_cli):
    rc, _, err = run_cli("validate", recorded)
    assert rc == 0 and err.strip() == f"{recorded}: valid", err


@pytest.mark.parametrize("name", sorted(DEFECTS))
def test_each_defect_is_one_line_naming_the_file(recorded, tmp_path, run_cli, name):
    damage, names, words = DEFECTS[name]
    root = tmp_path / "ds"
    shutil.copytree(recorded, root)
    damage(root)
    rc, _, err = run_cli("validate", root)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert str(root / names) in lines[0] or f"{root}: {names}" in lines[0], lines[0]
    assert words in lines[0], lines[0]
