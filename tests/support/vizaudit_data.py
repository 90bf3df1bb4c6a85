"""Data for the viz/audit/card tests: clean copies of fixture episodes, planted defects, state observations."""

from __future__ import annotations

import copy
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
from fixture_files import PICK, PUSH, write_subset

# PickCube fixture episodes with distinct seeds and no defects (lengths 71-86 steps).
CLEAN_IDS = [0, 1, 3, 4, 6, 7, 10, 12]
CLEAN_LIMIT = 150  # the clean copy's env step limit; planting a long episode exceeds it


def edit_copy(
    src: Path,
    out_h5: Path,
    ids: list[int],
    edit: Callable[[list], None] | None = None,
    env_info_edit: Callable[[dict], None] | None = None,
) -> Path:
    """Copy episodes ``ids`` of ``src`` through demokit's reader and writer, editing them on the way."""
    from demokit.formats.maniskill.read import ManiSkillSource
    from demokit.formats.maniskill.write import ManiSkillWriter

    out_h5.parent.mkdir(parents=True, exist_ok=True)
    with ManiSkillSource(src) as s:
        eps = list(s.episodes(ids))
        info = copy.deepcopy(s.env_info)
    if env_info_edit is not None:
        env_info_edit(info)
    if edit is not None:
        edit(eps)
    with ManiSkillWriter(out_h5, info, "test", "fixture copy with a planted defect") as w:
        for ep in eps:
            ep.record.elapsed_steps = ep.num_steps
            w.write(ep)
    return out_h5


def clean_copy(out_h5: Path, edit=None) -> Path:
    def limit(info: dict) -> None:
        info["max_episode_steps"] = CLEAN_LIMIT

    return edit_copy(PICK, out_h5, CLEAN_IDS, edit, limit)


def map_tree(tree, fn):
    return {k: map_tree(v, fn) if isinstance(v, dict) else fn(v) for k, v in tree.items()}


def splice(ep, actions: np.ndarray, state_index: np.ndarray) -> None:
    """Replace an episode's actions and re-index its per-state arrays (T+1) and per-step flags (T)."""
    step_index = np.minimum(state_index[:-1], ep.num_steps - 1)
    ep.actions = actions.astype(np.float32)
    ep.env_states = map_tree(ep.env_states, lambda v: v[state_index])
    for flag in ("success", "terminated", "truncated", "fail"):
        v = getattr(ep, flag)
        if v is not None:
            setattr(ep, flag, v[step_index])
    if ep.rewards is not None:
        ep.rewards = ep.rewards[step_index]


def state_obs_file(cache: Path, n: int = 2) -> Path:
    """PushCube fixture episodes replayed by ManiSkill to state observations + pd_ee_delta_pos (cached)."""
    out = cache / "trajectory.state.pd_ee_delta_pos.physx_cpu.h5"
    if out.is_file() and out.with_suffix(".json").is_file():
        return out
    write_subset(PUSH, cache / "trajectory.h5", list(range(n)))
    cmd = [
        sys.executable, "-m", "mani_skill.trajectory.replay_trajectory", "--traj-path", str(cache / "trajectory.h5"),
        "--save-traj", "--obs-mode", "state", "-c", "pd_ee_delta_pos", "-b", "physx_cpu", "--count", str(n),
    ]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True)
    return out
