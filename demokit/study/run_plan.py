"""A study's plan: its stage folder names (chains share their prefixes), its runs and their order, and the
checks made before any training (the config that ran in the folder, the datasets it needs)."""

from __future__ import annotations

import dataclasses
import re
import shutil
from pathlib import Path
from typing import Any

from demokit.errors import OutputExists
from demokit.hashing import sha256_file
from demokit.names import MANIFEST_FILE
from demokit.study.config import Condition, StudyConfig
from demokit.training import resolve_checkpoint


def _slug(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", s)


def stage_keys(cond: Condition, seed: int, eval_every: int) -> list[str]:
    """Folder names of a condition's stages; a prefix shared by two chains has one name (trained once)."""
    prefix = ""
    if cond.init:
        prefix = f"init-{sha256_file(resolve_checkpoint(cond.init).pretrained / 'model.safetensors')[:8]}"
    keys = []
    for j, st in enumerate(cond.stages):
        part = f"{st.task}-n{st.size}{'-mix50' if st.mix else ''}-{st.steps}st" + (
            f"-ev{eval_every}" if j == len(cond.stages) - 1 else ""
        )
        prefix = f"{prefix}__{part}" if prefix else part
        keys.append(_slug(f"{prefix}-seed{seed}"))
    return keys


def remove_partials(folder: Path) -> list[str]:
    removed = []
    for p in folder.rglob(".*.tmp-*") if folder.is_dir() else []:
        removed.append(str(p.relative_to(folder)))
        shutil.rmtree(p) if p.is_dir() else p.unlink()
    return removed


def check_config(cfg: StudyConfig, out: Path, force: bool) -> None:
    copy = out / "study.toml"
    text = cfg.path.read_text()
    if copy.is_file() and copy.read_text() != text and not force:
        raise OutputExists(
            f"{out}: holds a study run with a different config; pass another `out`, or `force` to continue "
            "this folder with the new config"
        )
    out.mkdir(parents=True, exist_ok=True)
    copy.write_text(text)


def datasets(cfg: StudyConfig) -> set[Path]:
    return {
        cfg.dataset(st.task, st.size, seed, st.mix)
        for cond in cfg.conditions
        for seed in cfg.seeds
        for st in cond.stages
    }


def missing_datasets(cfg: StudyConfig) -> list[str]:
    return sorted(str(p) for p in datasets(cfg) if not (p / "meta" / "info.json").is_file())


@dataclasses.dataclass(frozen=True)
class StudyRun:
    """One run of a study: a condition with one seed, its stage folder keys (the last one names the run)."""

    condition: Condition
    seed: int
    stages: tuple[str, ...]
    done: tuple[bool, ...]  # which stages are trained
    curve: str  # its curve's CSV

    @property
    def key(self) -> str:
        return self.stages[-1]

    def as_dict(self) -> dict[str, Any]:
        """As ``demokit study --dry-run --json`` prints it (the condition by name)."""
        return {
            "condition": self.condition.name,
            "seed": self.seed,
            "stages": list(self.stages),
            "done": list(self.done),
            "curve": self.curve,
        }


def plan_study(cfg: StudyConfig, out: Path) -> list[StudyRun]:
    """Every run (condition x seed) with its stages and whether each is done."""
    rows = []
    for cond in cfg.conditions:
        for seed in cfg.seeds:
            keys = tuple(stage_keys(cond, seed, cfg.eval_every))
            done = tuple((out / "stages" / k / MANIFEST_FILE).is_file() for k in keys)
            rows.append(StudyRun(cond, seed, keys, done, str(out / "curves" / f"{keys[-1]}.csv")))
    return rows


def seed_major(runs: list[StudyRun]) -> list[StudyRun]:
    """Runs ordered seed-major: every condition's first seed, then every condition's second, and so on, so a
    study stopped part-way has covered each condition before it repeats any (the order within a seed is the
    grid's). Side-by-side jobs wait at most once per seed on that seed's shared source stage."""
    return sorted(runs, key=lambda r: r.seed)
