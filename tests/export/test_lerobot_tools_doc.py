"""docs/lerobot_tools.md's commands, run as written (the bash block, with its SPLIT= line pointing at a small
file) on a 5-episode export: LeRobot's ``lerobot-edit-dataset`` deletes, splits and merges in the
``$HF_LEROBOT_HOME`` layout the page describes."""

from __future__ import annotations

import dataclasses
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from chain_data import chain
from fixture_files import REPO

DOC = REPO / "docs" / "lerobot_tools.md"
EPISODES = 5


def _five_episodes(src: Path, out: Path) -> Path:
    """The chain's 2 episodes copied to episodes 0-4 (ids and reset seeds renumbered)."""
    from demokit.formats.maniskill.read import ManiSkillSource
    from demokit.formats.maniskill.write import ManiSkillWriter

    out.parent.mkdir(parents=True)
    with ManiSkillSource(src) as s, ManiSkillWriter(out, s.env_info, "test", "five episodes") as w:
        eps = list(s.episodes())
        for i in range(EPISODES):
            ep = eps[i % len(eps)]
            w.write(
                dataclasses.replace(ep, record=dataclasses.replace(ep.record, episode_id=i, episode_seed=i))
            )
    return out


def _block() -> str:
    (block,) = re.findall(r"```bash\n(.*?)```", DOC.read_text(), re.S)
    return block


@pytest.mark.slow
def test_the_pages_commands_run_as_written(tmp_path_factory, tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata

    h5 = _five_episodes(chain(tmp_path_factory)["split"] / "trajectory.h5", tmp_path / "in" / "trajectory.h5")
    script = re.sub(r"^SPLIT=.*$", f"SPLIT={h5}", _block(), count=1, flags=re.M)
    bin_dir = Path(sys.executable).parent
    prelude = f'demokit() {{ "{sys.executable}" -m demokit "$@"; }}\n'
    env = {**os.environ, "PATH": f"{bin_dir}:{os.environ['PATH']}", "PYTHONPATH": str(REPO),
           "HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1"}  # fmt: skip
    r = subprocess.run(
        ["bash", "-euo", "pipefail", "-c", prelude + script], cwd=tmp_path, env=env,
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    home = tmp_path / "lerobot_home"
    counts = {
        name: LeRobotDatasetMetadata(f"demokit/{name}", root=home / "demokit" / name).total_episodes
        for name in ("push-n25", "push-n25-clean", "push-n25_train", "push-n25_val", "push-n25-merged")
    }
    assert counts == {"push-n25": 5, "push-n25-clean": 3, "push-n25_train": 4, "push-n25_val": 1,
                      "push-n25-merged": 5}  # fmt: skip
    clean = LeRobotDataset("demokit/push-n25-clean", root=home / "demokit" / "push-n25-clean")
    assert clean.meta.robot_type == "panda" and len(clean) == clean.meta.total_frames > 0
