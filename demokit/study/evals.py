"""Which evaluations a study run needs, where each one lives in the study folder, and whether a run is done.

Every evaluation is one ``EvalJob``: a checkpoint scored on one task with one seed set (``test`` or ``val``).
Its report goes to a fixed file, so a finished evaluation is never redone::

    evals/<key>/step_<n>.json            test seeds, each checkpoint of the run's last stage
    evals/<key>/val/step_<n>.json        validation seeds (when the config has val_episodes)
    evals/<key>/forgetting/step_<n>.json the last checkpoint on the source task (source_eval)
    source_evals/<source key>/<env>/<split>.json   a source checkpoint on the target task (step 0, shared
                                         by every run fine-tuned from it) and on its own task (source_eval)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

from demokit.study.config import Condition, StudyConfig

TEST, VAL = "test", "val"


@dataclasses.dataclass(frozen=True)
class EvalJob:
    """One evaluation: ``checkpoint`` (None: the last checkpoint of ``stage``) of a study stage."""

    stage: str  # the stage folder's key
    step: int | None  # the checkpoint's step (None: the stage's last)
    env_id: str
    split: str  # TEST or VAL
    out: Path


def checkpoint_steps(steps: int, every: int) -> list[int]:
    """The steps a final stage saves a checkpoint at: every ``every`` steps and the last."""
    return sorted({*range(every, steps + 1, every), steps})


def splits(cfg: StudyConfig) -> list[tuple[str, int, int]]:
    """(split, first seed, episodes) of each seed set the study evaluates on."""
    out = [(TEST, cfg.test_seed, cfg.eval_episodes)]
    return out + ([(VAL, cfg.val_seed, cfg.val_episodes)] if cfg.val_episodes else [])


def _split_dir(base: Path, split: str) -> Path:
    return base if split == TEST else base / split


def run_evals(cfg: StudyConfig, out: Path, cond: Condition, keys: Sequence[str]) -> list[EvalJob]:
    """Every evaluation a run (condition x seed, its stage keys) needs, in the order they are done."""
    key, target = keys[-1], cond.target
    base = out / "evals" / key
    jobs = []
    if cfg.eval_step0 and len(keys) > 1:
        jobs += source_evals(cfg, out, keys[-2], target.task)
    for step in checkpoint_steps(target.steps, cfg.eval_every):
        for split, _, _ in splits(cfg):
            f = _split_dir(base, split) / f"step_{step:06d}.json"
            jobs.append(EvalJob(key, step, target.task, split, f))
    if cfg.source_eval and len(keys) > 1:
        source = cond.stages[-2]
        jobs += source_evals(cfg, out, keys[-2], source.task, (TEST,))
        f = base / "forgetting" / f"step_{target.steps:06d}.json"
        jobs.append(EvalJob(key, target.steps, source.task, TEST, f))
    return jobs


def source_evals(
    cfg: StudyConfig, out: Path, source_key: str, env_id: str, only: tuple[str, ...] | None = None
) -> list[EvalJob]:
    """A source stage's last checkpoint scored on ``env_id`` (shared by every run fine-tuned from it)."""
    folder = out / "source_evals" / source_key / env_id
    return [
        EvalJob(source_key, None, env_id, split, folder / f"{split}.json")
        for split, _, _ in splits(cfg)
        if only is None or split in only
    ]
