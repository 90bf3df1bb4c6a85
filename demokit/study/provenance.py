"""What a study ran with, for study.json: demokit's commit, the training preset's values, the evaluation's
sampler, executed actions and seed sets (the TOML's hash is recorded beside them)."""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any

from demokit import children
from demokit.evaluation.evaluate import DEFAULT_INFERENCE_STEPS, DEFAULT_SAMPLER
from demokit.study.config import StudyConfig
from demokit.study.evals import splits
from demokit.training.presets import preset

CHECKOUT = Path(__file__).resolve().parents[2]


def demokit_commit() -> str:
    """The checkout's commit, with ``+dirty`` when tracked files differ from it ("" outside git)."""
    try:
        head = children.run(["git", "rev-parse", "HEAD"], cwd=CHECKOUT, timeout=30)
        dirty = children.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], cwd=CHECKOUT, timeout=30
        )
    except (OSError, subprocess.SubprocessError):
        return ""
    if head.returncode != 0:
        return ""
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def study_provenance(cfg: StudyConfig) -> dict[str, Any]:

    values = preset(cfg.preset).values()
    return {
        "commit": demokit_commit(),
        "preset_values": values,
        "evaluation": {
            "sampler": DEFAULT_SAMPLER,
            "inference_steps": cfg.inference_steps or DEFAULT_INFERENCE_STEPS,
            "action_steps": values.get("policy", {}).get("n_action_steps"),
            "max_episode_steps": cfg.max_episode_steps,
            "envs": cfg.eval_envs,
            "seed_sets": {
                split: {"first_seed": first, "episodes": n, "skips": "every training seed of the run"}
                for split, first, n in splits(cfg)
            },
            "zero_shot_step0": cfg.eval_step0,
            "source_and_forgetting": cfg.source_eval,
        },
    }
