"""subsample: nested seeded splits by group copy; the issue's "Done when" on the PickCube fixture."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from fixture_files import PICK, PUSH, write_subset

from demokit.errors import BadInput
from demokit.hashing import sha256_file
from demokit.names import split_dirname, val_dirname
from demokit.splits import SplitGrid, parse_int_list, subsample

SIZES, SEEDS = (25, 50, 100), range(5)


def _ids(folder: Path) -> list[int]:
    return [e["episode_id"] for e in json.loads((folder / "trajectory.json").read_text())["episodes"]]


@pytest.fixture(scope="module")
def grid(tmp_path_factory) -> tuple[Path, Path]:
    """The Done-when grid written twice by the CLI (two output roots)."""
    from demokit.cli import main

    root = tmp_path_factory.mktemp("grid")
    for name in ("a", "b"):
        rc = main(
            ["subsample", str(PICK), "--sizes", "25,50,100", "--seeds", "0-4", "--out", str(root / name)]
        )
        assert rc == 0
    return root / "a", root / "b"


def test_grid_writes_15_nested_subsets_without_the_repeated_seed(grid):
    a, _ = grid
    assert sorted(p.name for p in a.iterdir()) == sorted(split_dirname(n, s) for n in SIZES for s in SEEDS)
    firsts = set()
    for s in SEEDS:
        ids = {n: _ids(a / split_dirname(n, s)) for n in SIZES}
        assert [len(ids[n]) for n in SIZES] == list(SIZES)
        assert ids[25] == ids[50][:25] and ids[50] == ids[100][:50]
        assert 60 not in ids[100]  # episode 60 repeats episode 59's reset seed 60
        firsts.add(tuple(ids[25]))
        m = json.loads((a / split_dirname(25, s) / "manifest.json").read_text())
        assert m["kind"] == "split" and m["results"]["ids"] == ids[25] and m["seeds"]["split_seed"] == s
        assert m["inputs"][0]["sha256"] == sha256_file(PICK) and m["results"]["eligible"] == 119
        assert m["results"]["excluded"]["duplicate_seed"] == [60]
        assert m["parameters"]["eligibility"]["first_occurrence_of_each_reset_seed"] is True
        assert m["results"]["prefix_of"] == [f"n50-seed{s}", f"n100-seed{s}"]
        assert m["versions"]["mani-skill"] and "subsample" in m["command"]
    assert len(firsts) == 5  # different seeds, different subsets


def test_grid_repeats_with_equal_sha256(grid):
    a, b = grid
    for s in SEEDS:
        for n in SIZES:
            for f in ("trajectory.h5", "trajectory.json"):
                assert sha256_file(a / split_dirname(n, s) / f) == sha256_file(b / split_dirname(n, s) / f)


def test_subset_replays_in_maniskill(grid):
    a, _ = grid
    traj = a / split_dirname(25, 3) / "trajectory.h5"
    cmd = [
        sys.executable,
        "-m",
        "mani_skill.trajectory.replay_trajectory",
        "--traj-path",
        str(traj),
        "--count",
        "2",
    ]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "Replayed 2 episodes, 2/2=100.00% demos saved" in p.stdout


def test_subset_groups_are_the_source_groups(grid):
    import h5py
    import numpy as np

    a, _ = grid
    folder = a / split_dirname(25, 0)
    with h5py.File(PICK) as src, h5py.File(folder / "trajectory.h5") as dst:
        for i in _ids(folder)[:3]:
            g, h = src[f"traj_{i}"], dst[f"traj_{i}"]
            assert np.array_equal(g["actions"][()], h["actions"][()])
            assert np.array_equal(g["env_states/actors/cube"][()], h["env_states/actors/cube"][()])
    info = json.loads((folder / "trajectory.json").read_text())
    src_info = json.loads(PICK.with_suffix(".json").read_text())
    assert info["env_info"] == src_info["env_info"]


def test_val_is_the_tail_and_disjoint_from_every_subset(tmp_path):
    res = subsample(PUSH, tmp_path / "s", SplitGrid.of([10, 20], [1, 2], val=0.1))
    assert {(r.role, r.size, r.seed) for r in res} >= {("validation", 12, 1), ("validation", 12, 2)}
    for seed in (1, 2):
        val = _ids(tmp_path / "s" / val_dirname(seed))
        assert len(val) == 12  # round(0.1 * 118 eligible)
        for n in (10, 20):
            assert not set(val) & set(_ids(tmp_path / "s" / split_dirname(n, seed)))
        m = json.loads((tmp_path / "s" / split_dirname(10, seed) / "manifest.json").read_text())
        assert m["results"]["validation_ids"] == val
    counted = subsample(PUSH, tmp_path / "c", SplitGrid.of(5, 0, val=7))
    assert [r.size for r in counted if r.role == "validation"] == [7]


def test_flags_change_eligibility(tmp_path):
    res = subsample(PICK, tmp_path / "all", SplitGrid.of(120, 0, keep_duplicate_seeds=True))
    assert sorted(res[0].ids) == list(range(120))
    with pytest.raises(BadInput, match="larger than the 119 eligible"):
        subsample(PICK, tmp_path / "no", SplitGrid.of(120, 0))
    assert not (tmp_path / "no").exists()


def _failed_copy(tmp_path: Path) -> Path:
    h5 = write_subset(PUSH, tmp_path / "failed" / "trajectory.h5", [0, 1, 2])
    js = h5.with_suffix(".json")
    meta = json.loads(js.read_text())
    for e in meta["episodes"]:
        e["success"] = False
    js.write_text(json.dumps(meta))
    return h5


@pytest.mark.parametrize(
    "args, message",
    [
        (
            ["--n", "200", "--seed", "0"],
            "--n 200 is larger than the 118 eligible of 120 (2 repeating an earlier reset seed excluded)",
        ),
        (["--n", "0", "--seed", "0"], "--n 0: a subset needs at least 1 episode"),
        (["--n", "-3", "--seed", "0"], "--n -3: a subset needs at least 1 episode"),
        (["--sizes", "25,500", "--seeds", "0-1"], "--n 500 is larger"),
        (["--n", "5", "--seed", "-1"], "split seeds must be >= 0"),
        (["--n", "5", "--val", "1.5"], "--val 1.5"),
        (["--sizes", "5-x"], "expected numbers and ranges"),
    ],
)
def test_impossible_requests_write_nothing(run_cli, tmp_path, args, message):
    out = tmp_path / "out"
    rc, _, err = run_cli("subsample", PUSH, *args, "--out", out)
    assert rc == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_no_eligible_episodes_is_one_line(run_cli, tmp_path):
    src = _failed_copy(tmp_path)
    rc, _, err = run_cli("subsample", src, "--n", "1", "--out", tmp_path / "out")
    assert rc == 2 and "no eligible episodes" in err and "3 failed" in err
    assert not (tmp_path / "out").exists()
    rc, _, _ = run_cli("subsample", src, "--n", "3", "--include-failed", "--out", tmp_path / "out")
    assert rc == 0 and len(_ids(tmp_path / "out" / split_dirname(3, 0))) == 3


def test_existing_output_needs_force(run_cli, tmp_path):
    out = tmp_path / "out"
    assert run_cli("subsample", PUSH, "--n", "3", "--seed", "0", "--out", out)[0] == 0
    rc, _, err = run_cli("subsample", PUSH, "--sizes", "2,3", "--seed", "0", "--out", out)
    assert rc == 2 and "--force" in err and not (out / split_dirname(2, 0)).exists()
    assert run_cli("subsample", PUSH, "--sizes", "2,3", "--seed", "0", "--out", out, "--force")[0] == 0


def test_workspace_defaults(run_cli, tmp_path, monkeypatch):
    from demokit.workspace_init import init_workspace

    ws = init_workspace(tmp_path / "ws", ["PickCube-v1"])
    write_subset(PICK, ws.demo_dir("PickCube-v1", "mp") / "trajectory.h5", list(range(30)))
    monkeypatch.chdir(ws.root / "splits")
    rc, _, err = run_cli("subsample", "--n", "25", "--seed", "3")
    assert rc == 0, err
    out = ws.split_root("PickCube-v1", "mp") / split_dirname(25, 3)
    assert len(_ids(out)) == 25 and (out / "manifest.json").is_file()


def test_outside_a_workspace_out_is_required(run_cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli("subsample", PUSH, "--n", "3")
    assert rc == 2 and "--out" in err


def test_parse_int_list():
    assert parse_int_list("25,50,100", "sizes") == [25, 50, 100]
    assert parse_int_list("0-4", "seeds") == [0, 1, 2, 3, 4]
    assert parse_int_list("0-2,7,1", "seeds") == [0, 1, 2, 7]
    with pytest.raises(BadInput, match="backwards"):
        parse_int_list("4-0", "seeds")


def test_a_bad_record_is_refused_only_where_its_episode_is_copied(tmp_path):
    """subsample checks the length of each episode it copies (``demokit validate`` checks all): a .json
    record that disagrees with its .h5 blocks every subset holding it and no other."""
    from demokit.formats.maniskill.validate import validate

    src = write_subset(PUSH, tmp_path / "src" / "trajectory.h5", list(range(6)))
    order = subsample(src, tmp_path / "probe", SplitGrid.of(6, 0))[0].ids
    bad, first = order[-1], order[0]
    js = src.with_suffix(".json")
    meta = json.loads(js.read_text())
    rec = next(e for e in meta["episodes"] if e["episode_id"] == bad)
    rec["elapsed_steps"] += 5
    js.write_text(json.dumps(meta))

    (res,) = subsample(src, tmp_path / "ok", SplitGrid.of(1, 0))
    assert res.ids == [first] and validate(res.dir / "trajectory.h5") == []
    with pytest.raises(BadInput, match=rf"episode {bad}: the .json says"):
        subsample(src, tmp_path / "bad", SplitGrid.of(6, 0))
    assert not (tmp_path / "bad").exists()
    assert any(p.episode_id == bad and "the .json says" in p.message for p in validate(src))
