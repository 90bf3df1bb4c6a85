"""The shape of a study config: its tables, their keys and each key's kind (``demokit.table_check``),
checked before any of it is read."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from demokit.table_check import (
    COUNT,
    COUNT0,
    COUNTS,
    FLAG,
    SEED,
    SEEDS,
    SHARE,
    SOURCE_SIZES,
    TEXT,
    TEXTS,
    check_tables,
)

TABLES: dict[str, dict[str, str]] = {
    "study": {
        "name": TEXT,
        "preset": TEXT,
        "device": TEXT,
        "metric": TEXT,
        "steps": COUNT,
        "source_steps": COUNT,
        "eval_every": COUNT,
        "eval_episodes": COUNT,
        "max_episode_steps": COUNT,
        "eval_envs": COUNT,
        "workers": COUNT,
        "inference_steps": COUNT,
        "jobs": COUNT,
        "batch_size": COUNT,
        "val_episodes": COUNT0,
        "test_seed": SEED,
        "val_seed": SEED,
        "seeds": SEEDS,
        "success_threshold": SHARE,
        "eval_step0": FLAG,
        "source_eval": FLAG,
    },  # fmt: skip
    "datasets": {"template": TEXT, "mix_template": TEXT, "root": TEXT},
    "grid": {
        "targets": TEXTS,
        "target_sizes": COUNTS,
        "sources": TEXTS,
        "source_sizes": SOURCE_SIZES,
        "modes": TEXTS,
        "source_checkpoint": TEXT,
    },  # fmt: skip
}
CHAINS = {"tasks": TEXTS, "sizes": COUNTS}  # each [[chains]] entry


def check_study_shape(raw: dict[str, Any], path: Path) -> None:
    """Every table and key of the parsed config ``raw`` known and of its kind, or BadInput naming ``path``."""
    check_tables(raw, TABLES, str(path), arrays={"chains": CHAINS})
