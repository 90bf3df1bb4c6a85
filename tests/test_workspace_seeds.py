import tomllib

import pytest
from fixture_files import PICK, PUSH

from demokit import seeds
from demokit.errors import OutputExists
from demokit.names import SUBDIRS
from demokit.workspace import find_workspace
from demokit.workspace_init import init_workspace


def test_init_writes_toml_and_tree(tmp_path, run_cli):
    rc, _, err = run_cli("init", tmp_path / "ws", "--source", PICK, "--source", PUSH)
    assert rc == 0, err
    data = tomllib.loads((tmp_path / "ws" / "demokit.toml").read_text())
    assert data["tasks"]["envs"] == ["PickCube-v1", "PushCube-v1"]
    assert data["sources"]["PushCube-v1"] == [str(PUSH.resolve())]
    assert all((tmp_path / "ws" / d).is_dir() for d in SUBDIRS)
    rc, _, err = run_cli("init", tmp_path / "ws", "--env", "PickCube-v1")
    assert rc == 2 and "--force" in err
    ws = find_workspace(tmp_path / "ws" / "splits")
    assert ws is not None and ws.root == (tmp_path / "ws").resolve()


def test_init_refuses_without_force(tmp_path):
    init_workspace(tmp_path, ["PushCube-v1"])
    with pytest.raises(OutputExists):
        init_workspace(tmp_path, ["PushCube-v1"])
    init_workspace(tmp_path, ["PickCube-v1"], force=True)


def test_generation_seeds_skip_reserved(tmp_path):
    ws = init_workspace(tmp_path, [], [str(PUSH)])
    reserved = seeds.workspace_seeds(ws)
    import json

    fixture_seeds = {e["episode_seed"] for e in json.loads(PUSH.with_suffix(".json").read_text())["episodes"]}
    assert reserved == fixture_seeds and max(reserved) == 120
    got = seeds.take_seeds(100, 30, reserved)
    free_below = sorted(set(range(100, 121)) - reserved)
    assert got[: len(free_below)] == free_below and got[len(free_below)] == 121
    assert len(set(got)) == 30 and not set(got) & reserved
    assert seeds.take_seeds(100, 30, reserved) == got  # deterministic


def test_eval_seeds_disjoint_from_training():
    train = [seeds.EVAL_SEED_BASE, seeds.EVAL_SEED_BASE + 2]
    ev = seeds.eval_seeds(3, train)
    assert ev == [seeds.EVAL_SEED_BASE + 1, seeds.EVAL_SEED_BASE + 3, seeds.EVAL_SEED_BASE + 4]


def test_duplicate_seeds():
    assert seeds.duplicate_seeds([(0, 5), (1, 6), (2, 5), (3, None)]) == {5: [0, 2]}
