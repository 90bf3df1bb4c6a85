"""Paths of the repository's embedded ManiSkill demos (demos/maniskill, read-only for the tests) and small
files made from them (importable from
every test folder: pytest's ``pythonpath`` holds tests/)."""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FIXTURES = REPO / "demos" / "maniskill"
PUSH = FIXTURES / "PushCube-v1" / "motionplanning" / "trajectory.h5"
PICK = FIXTURES / "PickCube-v1" / "motionplanning" / "trajectory.h5"
FIXTURE = {"PushCube-v1": PUSH, "PickCube-v1": PICK}


def write_subset(src_path: Path, out_h5: Path, ids: list[int]) -> Path:
    """A small ManiSkill file holding some fixture episodes, written by demokit's writer."""
    from demokit.formats.maniskill.read import ManiSkillSource
    from demokit.formats.maniskill.write import ManiSkillWriter

    out_h5.parent.mkdir(parents=True, exist_ok=True)
    with (
        ManiSkillSource(src_path) as src,
        ManiSkillWriter(out_h5, src.env_info, "test", "fixture subset") as w,
    ):
        for ep in src.episodes(ids):
            w.write(ep)
    return out_h5
