"""A ManiSkill file that exports without a simulator: five PushCube fixture episodes with stand-in flat state
observations and rewards (shared by the fuzz, determinism, integrity, I/O-error, export-worker and Ray tests)."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
from fixture_files import PUSH, write_subset

IDS = [0, 1, 2, 3, 4]


def state_obs_file(h5: Path) -> Path:
    """Five PushCube fixture episodes with stand-in flat state observations of the task's width and
    rewards (obs_mode state): exportable without a simulator."""
    from demokit.layout import layout_for

    write_subset(PUSH, h5, IDS)
    width = layout_for(["PushCube-v1"]).tasks["PushCube-v1"].size
    rng = np.random.default_rng(0)
    with h5py.File(h5, "r+") as f:
        for i in IDS:
            g = f[f"traj_{i}"]
            del g["obs"]
            g["obs"] = rng.normal(size=(g["actions"].shape[0] + 1, width)).astype(np.float32)
            g["rewards"] = rng.normal(size=g["actions"].shape[0]).astype(np.float32)
    edit_json(h5, lambda m: m["env_info"]["env_kwargs"].update(obs_mode="state"))
    return h5


def edit_json(h5: Path, fn: Callable[[dict], None]) -> None:
    """``fn`` applied to the ``.json`` beside ``h5``, written back."""
    js = h5.with_suffix(".json")
    meta = json.loads(js.read_text())
    fn(meta)
    js.write_text(json.dumps(meta))
