"""Shared test fixtures: the read-only ManiSkill fixtures in ../shared and small files made from them."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("DEMOKIT_SHARED", REPO.parent / "shared"))
FIXTURES = SHARED / "fixtures" / "maniskill"
PUSH = FIXTURES / "PushCube-v1" / "motionplanning" / "trajectory.h5"
PICK = FIXTURES / "PickCube-v1" / "motionplanning" / "trajectory.h5"
FIXTURE = {"PushCube-v1": PUSH, "PickCube-v1": PICK}


def write_subset(src_path: Path, out_h5: Path, ids: list[int]) -> Path:
    """A small ManiSkill file holding some fixture episodes, written by demokit's writer."""
    from demokit.converters.maniskill import ManiSkillWriter
    from demokit.sources.maniskill import ManiSkillSource

    out_h5.parent.mkdir(parents=True, exist_ok=True)
    with (
        ManiSkillSource(src_path) as src,
        ManiSkillWriter(out_h5, src.env_info, "test", "fixture subset") as w,
    ):
        for ep in src.episodes(ids):
            w.write(ep)
    return out_h5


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
    """The tiny trained PickCube policy run shared by the train and eval tests (tests/trainkit_data.py)."""
    from trainkit_data import trained_run

    return trained_run(tmp_path_factory)


@pytest.fixture(scope="session")
def pick_export(tmp_path_factory):
    """The LeRobot export of two PickCube fixture episodes replayed to state observations."""
    from trainkit_data import lerobot_export

    return lerobot_export(tmp_path_factory, "PickCube-v1")
