"""Data for the train/eval/study tests, built once per test session and shared (memoized here, so every
test module that asks gets the same folders): state-obs replays of fixture episodes, their LeRobot exports
(demokit.export) and one tiny policy trained on the PickCube export with LeRobot's trainer."""

from __future__ import annotations

from pathlib import Path

import pytest
from fixture_files import FIXTURE, write_subset

IDS = [0, 1]  # two fixture episodes per task: PickCube 74 steps each, PushCube 71-72
CONTROL_MODE = "pd_ee_delta_pos"
UNION = ["PickCube-v1", "PushCube-v1"]
TRAIN_STEPS = 2  # checkpoints at steps 1 and 2 (save_every 1)
_MEMO: dict[str, Path] = {}


def _base(factory: pytest.TempPathFactory) -> Path:
    if "base" not in _MEMO:
        _MEMO["base"] = factory.mktemp("trainkit")
    return _MEMO["base"]


def state_replay(factory: pytest.TempPathFactory, env_id: str) -> Path:
    """A state-obs pd_ee_delta_pos copy of two fixture episodes (demokit.replay: ManiSkill's replay tool),
    with its replay manifest beside it."""
    key = f"replay-{env_id}"
    if key not in _MEMO:
        from demokit.replay import ReplayOptions, replay_file

        folder = _base(factory) / env_id
        src = write_subset(FIXTURE[env_id], folder / "source" / "trajectory.h5", IDS)
        res = replay_file(src, folder / "replayed", ReplayOptions(CONTROL_MODE, "state"))
        _MEMO[key] = res.h5
    return _MEMO[key]


def lerobot_export(factory: pytest.TempPathFactory, env_id: str, union: bool = True) -> Path:
    """The export engineer's LeRobot export of ``env_id``'s replay; ``union``: padded to both tasks with
    union stats (the transfer setup), else the task's own layout."""
    from demokit.export.run import export_dataset
    key = f"export-{env_id}-{union}"
    if key not in _MEMO:
        out = _base(factory) / f"export-{env_id}-{'union' if union else 'own'}"
        kw = {}
        if union:
            other = next(e for e in UNION if e != env_id)
            kw = {"pad_to": UNION, "stats_from": [state_replay(factory, other)]}
        export_dataset([state_replay(factory, env_id)], "lerobot", out, **kw)
        _MEMO[key] = out
    return _MEMO[key]


def trained_run(factory: pytest.TempPathFactory) -> Path:
    """A tiny diffusion policy (preset small) trained TRAIN_STEPS steps on the PickCube union export."""
    if "run" not in _MEMO:
        from demokit.training import TrainConfig, train_policy

        out = _base(factory) / "run-pick"
        train_policy(
            TrainConfig(
                dataset=lerobot_export(factory, "PickCube-v1"),
                out=out,
                preset="small",
                steps=TRAIN_STEPS,
                save_every=1,
                seed=0,
            )
        )
        _MEMO["run"] = out
    return _MEMO["run"]
