"""A study's per-episode outcomes as CSV (one file per run, one per source), so that anyone can redo the
statistics from the committed results without the checkpoints."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from demokit.study.config import Condition, StudyConfig
from demokit.study.evals import run_evals

EPISODE_COLUMNS = (
    "condition",
    "seed",
    "run",
    "phase",  # curve (the run's checkpoints, step 0 = the source zero-shot), forgetting, source
    "env_id",
    "split",  # test or val
    "step",  # target steps trained (0: the source checkpoint before fine-tuning)
    "total_step",  # every gradient step of the chain, pretraining included
    "eval_seed",
    "success_once",
    "success_at_end",
    "episode_length",
)


def run_episode_rows(
    cfg: StudyConfig, out: Path, cond: Condition, seed: int, keys: Sequence[str]
) -> list[dict[str, Any]]:
    """Every evaluated episode of one run, in evaluation order (missing evaluations are left out)."""
    pre = sum(st.steps for st in cond.stages[:-1])
    rows = []
    for job in run_evals(cfg, out, cond, keys):
        if not job.out.is_file():
            continue
        on_target = job.env_id == cond.target.task
        if job.step is None:
            phase, step = ("curve", 0) if on_target else ("source", 0)
        else:
            phase, step = ("forgetting" if job.out.parent.name == "forgetting" else "curve"), job.step
        report = json.loads(job.out.read_text())
        for ep in report["per_seed"]:
            rows.append(
                {
                    "condition": cond.name,
                    "seed": seed,
                    "run": keys[-1],
                    "phase": phase,
                    "env_id": job.env_id,
                    "split": job.split,
                    "step": step,
                    "total_step": pre + step,
                    "eval_seed": ep["seed"],
                    "success_once": int(bool(ep["success_once"])),
                    "success_at_end": int(bool(ep["success_at_end"])),
                    "episode_length": ep["episode_length"],
                }
            )
    return rows
