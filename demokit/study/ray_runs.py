"""A study's runs as tasks on an executor (``demokit study --executor ray``): each training and its
evaluations run in a Ray task that asks for a GPU when the study trains on CUDA (``num_gpus=1``), a CPU
otherwise, as many at once as the study's ``jobs`` and the cluster allow.

Stages shared by several runs (a source pretraining and its own evaluations) must be trained once, so they go
first, one task per shared chain prefix; then every run, which finds its prefix done. Each task works in the
study folder on shared storage, with the same skipping of finished stages and evaluations as a local run, so
a stopped study resumes, and results equal a local run's.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from demokit.execution import ExecutorSpec, MapOptions, executor_for
from demokit.study.config import StudyConfig
from demokit.study.evals import run_evals


@dataclasses.dataclass(frozen=True)
class RunTask:
    """One task: the study, its folder, a run (condition x seed, its stage keys) and whether only the run's
    shared prefix (all stages but the last, and the evaluations shared with other runs) is to be done."""

    cfg: StudyConfig
    out: str
    run: dict[str, Any]
    prefix_only: bool = False


@dataclasses.dataclass
class TaskCounts:
    trained: int = 0
    skipped: int = 0
    evaluated: int = 0
    failed: list[str] = dataclasses.field(default_factory=list)
    log: list[str] = dataclasses.field(default_factory=list)


def resources(cfg: StudyConfig) -> tuple[float, float]:
    """(num_cpus, num_gpus) of one run's task: a GPU when the study trains on CUDA, else a CPU."""
    return (1.0, 1.0) if cfg.device == "cuda" else (1.0, 0.0)


def do_task(task: RunTask) -> TaskCounts:
    """In a worker: the run (or its shared prefix) through ``StudyWork``, its log lines kept for the driver."""
    from demokit.study.work import StudyWork

    counts = TaskCounts()
    work = StudyWork(task.cfg, Path(task.out), counts.log.append)
    try:
        if task.prefix_only:
            _prefix(work, task.run)
        else:
            work.run_logged(task.run)
    finally:
        work.close()
    counts.trained, counts.skipped, counts.evaluated = work.trained, work.skipped, work.evaluated
    counts.failed = list(work.failed)
    return counts


def _prefix(work: Any, run: dict[str, Any]) -> None:
    """All stages of ``run`` but its last, and the evaluations other runs share (the source's own)."""
    cond = next(c for c in work.cfg.conditions if c.name == run["condition"])
    keys, init = run["stages"], Path(cond.init) if cond.init else None
    for st, key in zip(cond.stages[:-1], keys[:-1], strict=True):
        work._train(st, key, run["seed"], init, final=False)
        init = work.out / "stages" / key
    work._evaluate([j for j in run_evals(work.cfg, work.out, cond, keys) if j.step is None])


def shared_prefixes(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One run per distinct chain prefix (the runs with more than one stage), in run order."""
    seen: dict[tuple[str, ...], dict[str, Any]] = {}
    for run in runs:
        if len(run["stages"]) > 1:
            seen.setdefault(tuple(run["stages"][:-1]), run)
    return list(seen.values())


def run_on_executor(
    cfg: StudyConfig, out: Path, runs: list[dict[str, Any]], spec: ExecutorSpec, log
) -> TaskCounts:
    """The shared prefixes, then every run, as executor tasks; the counts a local run would give (a prefix
    stage the first phase trained is not also a reuse) and the failures of all of them."""
    ex = executor_for(spec)
    cpus, gpus = resources(cfg)
    opts = MapOptions(workers=max(1, cfg.jobs), num_cpus=cpus, num_gpus=gpus)
    ex.check_storage([out.parent])
    folder = str(out.resolve())
    prefixes = _phase(
        ex, [RunTask(cfg, folder, r, prefix_only=True) for r in shared_prefixes(runs)], opts, log
    )
    total = _phase(ex, [RunTask(cfg, folder, r) for r in runs], opts, log)
    total.trained += prefixes.trained
    total.skipped -= prefixes.trained  # each run of a prefix found it done; locally the first trains it
    total.evaluated += prefixes.evaluated
    total.failed = prefixes.failed + total.failed
    return total


def _phase(ex: Any, tasks: list[RunTask], opts: MapOptions, log) -> TaskCounts:
    total = TaskCounts()
    for c in ex.map(do_task, tasks, opts):
        for line in c.log:
            log(line)
        total.trained += c.trained
        total.skipped += c.skipped
        total.evaluated += c.evaluated
        total.failed += c.failed
    return total
