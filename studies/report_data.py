"""A v2 study's committed per-episode CSVs (studies/results/<study>/episodes/<run>.csv, the columns of
demokit.study.episode_csv) read into runs, and the per-run summaries report.py aggregates: the checkpoint chosen
on the validation seeds and scored on the test seeds, the final checkpoint, the mean of the last three,
the normalized area under the learning curve, and the first step reaching the success threshold."""

from __future__ import annotations

import csv
import dataclasses
import re
import statistics
from collections import defaultdict
from pathlib import Path
from typing import Any

from stats import normalized_auc

from demokit.study.episode_csv import EPISODE_COLUMNS

METRICS = ("success_once", "success_at_end")
SUMMARIES = ("chosen", "final", "last3", "auc")
CURVE, FORGETTING, SOURCE = "curve", "forgetting", "source"
TEST, VAL = "test", "val"
_INT_COLUMNS = ("seed", "step", "total_step", "eval_seed", "success_once", "success_at_end", "episode_length")
_CONDITION = re.compile(
    r"^(?P<mode>\S+) (?:(?P<source>\S+) n(?P<source_size>\d+)->)?(?P<target>\S+) n(?P<size>\d+)$"
)


@dataclasses.dataclass
class Cell:
    """One evaluation (a checkpoint on one task and seed set): episodes, successes, total steps."""

    n: int = 0
    success_once: int = 0
    success_at_end: int = 0
    total_step: int = 0

    def rate(self, metric: str) -> float:
        return getattr(self, metric) / self.n


@dataclasses.dataclass
class Run:
    """One run (condition x seed): its evaluations by (phase, split, step)."""

    condition: str
    seed: int
    key: str
    cells: dict[tuple[str, str, int], Cell] = dataclasses.field(default_factory=dict)

    def rate(self, phase: str, split: str, step: int, metric: str) -> float | None:
        cell = self.cells.get((phase, split, step))
        return None if cell is None else cell.rate(metric)

    def steps(self, split: str = TEST) -> list[int]:
        """The curve's evaluated steps on ``split`` (0: the source zero-shot, transfer only)."""
        return sorted(s for ph, sp, s in self.cells if ph == CURVE and sp == split)


@dataclasses.dataclass(frozen=True)
class Design:
    """What every complete run has: trained checkpoints (step > 0) on test and validation seeds."""

    steps: tuple[int, ...]
    threshold: float = 0.8


def parse_condition(name: str) -> dict[str, Any]:
    """mode, target, size (target demos), source and source_size (None for scratch) of a condition name
    (demokit.study.config's "scratch PushCube-v1 n25", "transfer PickCube-v1 n25->PushCube-v1 n25")."""
    m = _CONDITION.match(name)
    if not m:
        raise ValueError(f"condition {name!r}: not a grid condition name")
    d = m.groupdict()
    size = int(d["size"])
    source_size = int(d["source_size"]) if d["source_size"] else None
    return {**d, "size": size, "source_size": source_size}


def condition_order(name: str) -> tuple:
    c = parse_condition(name)
    return (c["target"], c["size"], c["mode"] != "scratch", c["mode"], c["source_size"] or 0)


def read_episodes(folder: Path) -> list[dict[str, Any]]:
    """Every row of ``folder``/episodes/*.csv, integer columns as ints; a file whose header is not
    demokit's EPISODE_COLUMNS is refused."""
    rows = []
    for f in sorted((folder / "episodes").glob("*.csv")):
        with f.open(newline="") as fh:
            reader = csv.DictReader(fh)
            if tuple(reader.fieldnames or ()) != EPISODE_COLUMNS:
                raise ValueError(f"{f}: columns {reader.fieldnames}, expected {list(EPISODE_COLUMNS)}")
            for row in reader:
                rows.append({k: int(v) if k in _INT_COLUMNS else v for k, v in row.items()})
    return rows


def build_runs(rows: list[dict[str, Any]]) -> dict[str, Run]:
    """Runs by key from episode rows; the same episode twice is refused (it would count twice)."""
    runs: dict[str, Run] = {}
    seen: set[tuple] = set()
    for r in rows:
        ident = (r["run"], r["phase"], r["split"], r["step"], r["eval_seed"])
        if ident in seen:
            raise ValueError(f"episode {ident} appears twice")
        seen.add(ident)
        run = runs.setdefault(r["run"], Run(r["condition"], r["seed"], r["run"]))
        cell = run.cells.setdefault((r["phase"], r["split"], r["step"]), Cell(total_step=r["total_step"]))
        cell.n += 1
        cell.success_once += r["success_once"]
        cell.success_at_end += r["success_at_end"]
    return runs


def infer_design(runs: dict[str, Run], threshold: float = 0.8) -> Design:
    """The trained checkpoints any run has (for results without their study TOML, e.g. test fixtures)."""
    return Design(tuple(sorted({s for r in runs.values() for s in r.steps() if s > 0})), threshold)


def design_from_config(path: Path) -> Design:
    from demokit.study.config import load_study
    from demokit.study.evals import checkpoint_steps

    cfg = load_study(path)
    return Design(tuple(checkpoint_steps(cfg.steps, cfg.eval_every)), cfg.success_threshold)


def is_complete(run: Run, design: Design) -> bool:
    return all((CURVE, split, s) in run.cells for split in (TEST, VAL) for s in design.steps)


def choose_checkpoint(steps: list[int], val: list[float]) -> int:
    """The step of the best validation success_once; ties go to the earliest checkpoint."""
    return steps[val.index(max(val))]


def first_reaching(run: Run, design: Design) -> tuple[int, bool]:
    """(step, True): the first test checkpoint (step 0 included where evaluated) whose success_once
    reaches the threshold; (last step, False) when none does (censored there)."""
    for s in sorted({0, *design.steps}):
        rate = run.rate(CURVE, TEST, s, "success_once")
        if rate is not None and rate >= design.threshold - 1e-12:
            return s, True
    return design.steps[-1], False


def run_summary(run: Run, design: Design) -> dict[str, Any]:
    """A complete run's numbers: the checkpoint chosen on validation success_once, then per metric the
    test score there, at the final checkpoint, the mean of the last three and the normalized AUC (all
    over the trained checkpoints, step 0 left out), and the steps to the threshold."""
    steps = list(design.steps)
    val = [run.rate(CURVE, VAL, s, "success_once") for s in steps]
    chosen = choose_checkpoint(steps, val)
    reached_at, reached = first_reaching(run, design)
    out: dict[str, Any] = {
        "condition": run.condition,
        "seed": run.seed,
        "run": run.key,
        "chosen_step": chosen,
        "chosen_val_success_once": max(val),
        "threshold_step": reached_at,
        "threshold_reached": reached,
    }
    for m in METRICS:
        test = [run.rate(CURVE, TEST, s, m) for s in steps]
        out[m] = {
            "chosen": test[steps.index(chosen)],
            "final": test[-1],
            "last3": statistics.fmean(test[-3:]),
            "auc": normalized_auc(steps, test),
            "best": max(test),
        }
    return out


def by_condition(runs: dict[str, Run]) -> dict[str, list[Run]]:
    """Runs per condition (conditions in grid order: target, size, scratch first, source size), by seed."""
    out: dict[str, list[Run]] = defaultdict(list)
    for r in runs.values():
        out[r.condition].append(r)
    return {c: sorted(out[c], key=lambda r: r.seed) for c in sorted(out, key=condition_order)}
