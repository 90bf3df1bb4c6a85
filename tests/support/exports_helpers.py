"""Data for the export tests, built once per test session: state-obs replays of fixture episodes made by
ManiSkill's own replay tool, a copy with one episode cut shorter than a policy horizon, and exports."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fixture_files import FIXTURE, write_subset

IDS = [0, 2]  # PickCube: 74 and 50 steps; PushCube: 71 and 72
CONTROL_MODE = "pd_ee_delta_pos"
UNION = ["PickCube-v1", "PushCube-v1"]
SHORT = 6  # frames of the short episode (shorter than a 16-step horizon)
_MEMO: dict[str, Path] = {}


def base(factory: pytest.TempPathFactory) -> Path:
    if "base" not in _MEMO:
        _MEMO["base"] = factory.mktemp("exports")
    return _MEMO["base"]


def replay(folder: Path, src: Path, obs_mode: str, count: int) -> Path:
    cmd = [
        sys.executable, "-m", "mani_skill.trajectory.replay_trajectory", "--traj-path", str(src),
        "--save-traj", "--obs-mode", obs_mode, "-c", CONTROL_MODE, "-b", "physx_cpu", "--count", str(count),
    ]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True, cwd=folder)
    return folder / f"trajectory.{obs_mode}.{CONTROL_MODE}.physx_cpu.h5"


def state_replay(factory: pytest.TempPathFactory, env_id: str) -> Path:
    """A state-obs pd_ee_delta_pos copy of two fixture episodes."""
    key = f"replay-{env_id}"
    if key not in _MEMO:
        folder = base(factory) / env_id
        src = write_subset(FIXTURE[env_id], folder / "trajectory.h5", IDS)
        _MEMO[key] = replay(folder, src, "state", len(IDS))
    return _MEMO[key]


def with_short_episode(factory: pytest.TempPathFactory) -> Path:
    """The PickCube replay plus a third episode cut to SHORT steps (T+1 observations kept consistent)."""
    if "short" not in _MEMO:
        from demokit.formats.maniskill.read import ManiSkillSource
        from demokit.formats.maniskill.write import ManiSkillWriter

        out = base(factory) / "short" / "trajectory.h5"
        out.parent.mkdir(parents=True, exist_ok=True)
        with (
            ManiSkillSource(state_replay(factory, "PickCube-v1")) as src,
            ManiSkillWriter(out, src.env_info, "test", "short episode") as w,
        ):
            eps = list(src.episodes())
            for ep in eps:
                w.write(ep)
            w.write(cut_episode(eps[0], SHORT, episode_id=99))
        _MEMO["short"] = out
    return _MEMO["short"]


def cut_episode(ep, steps: int, episode_id: int | None = None):
    """``ep`` cut to its first ``steps`` steps (T+1 observations and states kept consistent)."""
    from demokit.episode import slice_tree

    rid = ep.record.episode_id if episode_id is None else episode_id
    return dataclasses.replace(
        ep,
        record=dataclasses.replace(ep.record, episode_id=rid, elapsed_steps=steps),
        actions=ep.actions[:steps],
        obs=ep.obs[: steps + 1],
        env_states=slice_tree(ep.env_states, slice(0, steps + 1)),
        success=ep.success[:steps],
        terminated=ep.terminated[:steps],
        truncated=ep.truncated[:steps],
    )


def cut_copy(src: Path, out: Path, steps: int) -> Path:
    """A copy of ``src`` with every episode cut to ``steps`` steps."""
    from demokit.formats.maniskill.read import ManiSkillSource
    from demokit.formats.maniskill.write import ManiSkillWriter

    out.parent.mkdir(parents=True, exist_ok=True)
    with ManiSkillSource(src) as s, ManiSkillWriter(out, s.env_info, "test", "episodes cut short") as w:
        for ep in s.episodes():
            w.write(cut_episode(ep, steps))
    return out


def with_nan(factory: pytest.TempPathFactory) -> Path:
    """The PushCube replay with one NaN in an observation."""
    if "nan" not in _MEMO:
        import shutil

        import h5py

        src = state_replay(factory, "PushCube-v1")
        out = base(factory) / "nan" / "trajectory.h5"
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(src, out)
        shutil.copy(src.with_suffix(".json"), out.with_suffix(".json"))
        with h5py.File(out, "r+") as f:
            obs = f["traj_0/obs"]
            row = obs[3]
            row[5] = np.nan
            obs[3] = row
        _MEMO["nan"] = out
    return _MEMO["nan"]


def union_export(factory: pytest.TempPathFactory, env_id: str, fmt: str = "lerobot") -> Path:
    """``env_id``'s replay exported padded to both tasks, union stats over both tasks' data."""
    from demokit.export.run import export_dataset

    key = f"export-{env_id}-{fmt}"
    if key not in _MEMO:
        other = next(e for e in UNION if e != env_id)
        out = base(factory) / f"{fmt}-{env_id}"
        export_dataset(
            [state_replay(factory, env_id)], fmt, out, pad_to=UNION,
            stats_from=[state_replay(factory, other)],
        )  # fmt: skip
        _MEMO[key] = out
    return _MEMO[key]


def short_export(factory: pytest.TempPathFactory, fmt: str = "lerobot") -> Path:
    """The PickCube replay with its SHORT-frame third episode, exported (no padding, its own stats)."""
    from demokit.export.run import export_dataset

    out = base(factory) / f"short-{fmt}"
    if not out.exists():  # tests/export/test_export.py's short_exports writes the same folders
        export_dataset([with_short_episode(factory)], fmt, out)
    return out
