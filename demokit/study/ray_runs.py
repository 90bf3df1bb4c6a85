"""A study's runs as tasks on an executor (``demokit study --executor ray``): each run's training is a Ray
task, and each checkpoint's evaluations (its seed sets, and the forgetting score at the last one) another,
each asking for a GPU when the study trains on CUDA (``num_gpus=1``), a CPU otherwise, as many at once as
the study's ``jobs`` and the cluster allow.

Three phases, each waiting for the one before: stages shared by several runs (a source pretraining and its
own evaluations) must be trained once, so they go first, one task per shared chain prefix; then every run's
training, which finds its prefix done; then every checkpoint evaluation of the runs that trained. Each task
works in the study folder on shared storage, with the same skipping of finished stages and evaluations as a
local run, so a stopped study resumes, and results equal a local run's.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from demokit.errors import DemokitError
from demokit.execution import ExecutorSpec, MapOptions, executor_for
from demokit.runs import RunEval
from demokit.study.config import StudyConfig
from demokit.study.run_plan import StudyRun
from demokit.study.work import StudyWork, study_run_spec

PREFIX, TRAIN = "prefix", "train"


@dataclasses.dataclass(frozen=True)
class RunTask:
    """One training task: the study, its folder, a run (condition x seed, its stage keys) and its part:
    PREFIX (all stages but the last, and the evaluations shared with other runs) or TRAIN (every stage)."""

    cfg: StudyConfig
    out: str
    run: StudyRun
    command: str  # the study's command line (its trainings' manifests record it)
    part: str = TRAIN


@dataclasses.dataclass(frozen=True)
class EvalTask:
    """One evaluation task: the evaluations of one checkpoint of a run (its seed sets; at the last, the
    forgetting score too)."""

    cfg: StudyConfig
    out: str
    run: StudyRun
    evals: tuple[RunEval, ...]
    command: str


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


def do_task(task: RunTask | EvalTask) -> TaskCounts:
    """In a worker: the task through ``StudyWork``, its log lines kept for the driver."""

    counts = TaskCounts()
    work = StudyWork(task.cfg, Path(task.out), counts.log.append, command=task.command)
    try:
        if isinstance(task, EvalTask):
            work.score(list(task.evals))
        elif task.part == PREFIX:
            _prefix(work, task.run)
        else:
            work.run_logged(task.run, evaluate=False)
    except DemokitError as e:
        work.failed.append(f"{task.run.condition.name} seed {task.run.seed}: {e}")
        counts.log.append(f"FAILED {work.failed[-1]}")
    finally:
        work.close()
    counts.trained, counts.skipped, counts.evaluated = work.trained, work.skipped, work.evaluated
    counts.failed = list(work.failed)
    return counts


def eval_tasks(cfg: StudyConfig, out: Path, runs: list[StudyRun], command: str) -> list[EvalTask]:
    """One task per checkpoint that still lacks an evaluation, of the runs whose last stage is trained (a
    failed training was reported in its own phase); the evaluations shared by runs are the prefix phase's."""
    tasks = []
    for run in runs:
        spec = study_run_spec(cfg, out, run, command)
        if not spec.stage_done(spec.stages[-1]):
            continue
        missing = [e for e in spec.evals if not e.shared and not e.is_done()]
        for step in dict.fromkeys(e.checkpoint for e in missing):
            evals = tuple(e for e in missing if e.checkpoint == step)
            tasks.append(EvalTask(cfg, str(out), run, evals, command))
    return tasks


def _prefix(work: Any, run: StudyRun) -> None:
    """All stages of ``run`` but its last, and the evaluations other runs share (the source's own)."""
    spec = work.spec(run)
    work.count(spec.train(lock=work.lock, upto=-1, log=work.log))
    spec.evaluate(work.score, lock=work.lock, shared_only=True)


def shared_prefixes(runs: list[StudyRun]) -> list[StudyRun]:
    """One run per distinct chain prefix (the runs with more than one stage), in run order."""
    seen: dict[tuple[str, ...], StudyRun] = {}
    for run in runs:
        if len(run.stages) > 1:
            seen.setdefault(run.stages[:-1], run)
    return list(seen.values())


def run_on_executor(
    cfg: StudyConfig, out: Path, runs: list[StudyRun], spec: ExecutorSpec, log, command: str
) -> TaskCounts:
    """The shared prefixes, then every run, as executor tasks; the counts a local run would give (a prefix
    stage the first phase trained is not also a reuse) and the failures of all of them."""
    ex = executor_for(spec)
    cpus, gpus = resources(cfg)
    opts = MapOptions(workers=max(1, cfg.jobs), num_cpus=cpus, num_gpus=gpus)
    ex.check_storage([out.parent])
    folder = Path(out.resolve())
    prefixes = _phase(
        ex, [RunTask(cfg, str(folder), r, command, PREFIX) for r in shared_prefixes(runs)], opts, log
    )
    total = _phase(ex, [RunTask(cfg, str(folder), r, command) for r in runs], opts, log)
    evals = _phase(ex, eval_tasks(cfg, folder, runs, command), opts, log)
    total.trained += prefixes.trained
    total.skipped -= prefixes.trained  # each run of a prefix found it done; locally the first trains it
    total.evaluated += prefixes.evaluated + evals.evaluated
    total.failed = prefixes.failed + total.failed + evals.failed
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
