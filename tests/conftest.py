"""Fixtures shared by several test folders (each folder's own fixtures live in its conftest.py or its module)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from fixture_files import PUSH, write_subset
from trainkit_data import lerobot_export, trained_run
from vizaudit_data import state_obs_file

# Every process a test starts runs the checkout under test too, not an editable install made from another
# checkout (git worktrees sharing one .venv): pyproject's pythonpath covers this process only.
_CHECKOUT = str(Path(__file__).resolve().parent.parent)
os.environ["PYTHONPATH"] = os.pathsep.join([_CHECKOUT, *filter(None, [os.environ.get("PYTHONPATH")])])
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")

@pytest.fixture
def push_small(tmp_path: Path) -> Path:
    return write_subset(PUSH, tmp_path / "push" / "trajectory.h5", [0, 1, 2])


@pytest.fixture
def run_cli(capsys):
    """Run the demokit CLI in-process; returns (exit code, stdout, stderr)."""
    from demokit.cli import main

    def _run(*args: str) -> tuple[int, str, str]:
        rc = main([str(a) for a in args])
        out = capsys.readouterr()
        return rc, out.out, out.err

    return _run


@pytest.fixture(scope="session")
def run(tmp_path_factory):
    """One tiny policy trained with LeRobot's trainer on a PickCube export (evaluation/, training/, study/)."""
    return trained_run(tmp_path_factory)


@pytest.fixture(scope="session")
def pick_export(tmp_path_factory):
    return lerobot_export(tmp_path_factory, "PickCube-v1")


@pytest.fixture(scope="module")
def state_obs(request):
    """Two PushCube episodes replayed by ManiSkill to state obs + pd_ee_delta_pos (cached across runs)."""
    return state_obs_file(request.config.cache.mkdir("demokit-viz-state-obs"))


def pytest_collection_modifyitems(config, items):
    """tests/pipeline/ runs after tests/study/ (its place before it moved into its folder): a main job run in
    the test process leaves SAPIEN's renderer set up so that a later in-process evaluation cannot create its
    own ("failed to create renderer on device cpu"); tests/viz before a study test does the same. Open: the
    leak itself, not the order, is the defect."""
    def folder(item) -> str:
        return Path(item.path).relative_to(Path(__file__).parent).parts[0]

    study = [i for i, item in enumerate(items) if folder(item) == "study"]
    after = study[-1] + 0.5 if study else -1
    rank = {id(item): after if folder(item) == "pipeline" else i for i, item in enumerate(items)}
    items.sort(key=lambda item: rank[id(item)])
