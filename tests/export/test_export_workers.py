"""``--workers 2`` LeRobot export equals the single-writer export: frame for frame, meta/episodes row for row,
and meta/stats.json key for key (sorted, whatever PYTHONHASHSEED)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from stand_in_data import state_obs_file


def _rows(root: Path, pattern: str) -> dict[str, list]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.concat_tables([pq.read_table(p) for p in sorted(root.glob(pattern))])
    return table.to_pydict()


@pytest.fixture(scope="module")
def exports(tmp_path_factory) -> dict[int, Path]:
    from demokit.export.run import export_dataset

    root = tmp_path_factory.mktemp("workers")
    h5 = state_obs_file(root / "in" / "trajectory.h5")
    out = {}
    for w in (1, 2):
        out[w] = root / f"w{w}"
        export_dataset([h5], "lerobot", out[w], workers=w, card=False, repo_id="demokit/workers")
    return out


@pytest.mark.parametrize("pattern", ["data/**/*.parquet", "meta/episodes/**/*.parquet"])
def test_two_workers_equal_one_writer(exports, pattern):
    one, two = _rows(exports[1], pattern), _rows(exports[2], pattern)
    assert list(one) == list(two)
    for column in one:
        if column.startswith(("data/", "meta/")):  # which file a row lives in (shards write their own)
            continue
        assert one[column] == two[column], column
    if "stats/index/min" in one:  # the second shard's episodes are numbered on from the first's
        assert one["stats/index/min"] == [[a] for a in one["dataset_from_index"]]


def test_stats_json_is_sorted_and_equal(exports):
    texts = [(exports[w] / "meta" / "stats.json").read_text() for w in (1, 2)]
    stats = [json.loads(t) for t in texts]
    assert list(stats[0]) == sorted(stats[0]) and all(list(v) == sorted(v) for v in stats[0].values())
    assert stats[0].keys() == stats[1].keys()
    assert stats[0]["index"] == stats[1]["index"] and stats[0]["episode_index"] == stats[1]["episode_index"]


def test_info_json_names_the_robot_with_any_worker_count(exports):
    """LeRobot's ``robot_type``, set through ``LeRobotDataset.create`` (and kept by ``aggregate_datasets``)."""
    for w in (1, 2):
        assert json.loads((exports[w] / "meta" / "info.json").read_text())["robot_type"] == "panda"
