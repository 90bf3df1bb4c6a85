"""Running a study: every stage trained once (chains share their prefixes), every checkpoint of an evaluated
stage scored in the simulator, then curves, metrics and the plot. Resumable: finished stages and evaluations
are skipped; partial ones (a temporary sibling left by an interrupted run) are removed and redone.

Layout of a study folder::

    study.toml                     the config that ran (a different config in the same folder is refused)
    stages/<key>/                  demokit train run folders (<key> names the chain prefix and seed)
    evals/<key>/step_<n>.json      one evaluation per checkpoint
    curves/<key>.csv               success vs. training step of one run (condition x seed)
    metrics.csv, metrics.md        per condition: saturation success and steps to threshold, mean and sd
    curves.png                     success vs. step, one line per condition, shaded spread
    study.json                     everything above in one file, with versions and the command
"""

from __future__ import annotations

import dataclasses
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from demokit.errors import BadInput, DemokitError
from demokit.execution import LOCAL, ExecutorSpec
from demokit.manifest import process_command
from demokit.outguard import output_lock
from demokit.study.config import StudyConfig, load_study
from demokit.study.ray_runs import run_on_executor
from demokit.study.results import copy_results, restore_results
from demokit.study.run_plan import (
    StudyRun,
    check_config,
    datasets,
    missing_datasets,
    plan_study,
    remove_partials,
    seed_major,
    stage_keys,
)
from demokit.study.summary import summarize
from demokit.study.work import StudyWork, import_before_threads

__all__ = [
    "StudyOptions",
    "StudyResult",
    "copy_results",
    "plan_study",
    "run_study",
    "stage_keys",
    "summarize",
]


@dataclasses.dataclass
class StudyResult:
    out: Path
    runs: int
    trained: int
    skipped: int
    evaluated: int
    partial_removed: list[str]
    metrics: list[dict[str, Any]]
    files: dict[str, Path]
    seconds: float


@dataclasses.dataclass(frozen=True)
class StudyOptions:
    """How a study runs (none of it changes its results): ``force`` continues a folder run with another
    config; the executor its runs go on; ``results``, where its small results are copied after every run;
    ``command``, the line its manifests and study.json record (None: this process's, ``process_command``)."""

    force: bool = False
    executor: ExecutorSpec = LOCAL
    results: Path | str | None = None
    command: str | None = None


def run_study(
    config: Path | str, out: Path | str, options: StudyOptions | None = None, log=lambda msg: None
) -> StudyResult:
    """Run (or resume) the study described by ``config``: ``jobs`` runs at a time (threads over local child
    processes, or Ray tasks with the ray executor), then curves and metrics. With ``results``, the
    evaluations committed there are restored first (those runs are done) and the small results are copied
    there after every finished run (``demokit study``'s default ``out``: ``demokit.resolve.study``)."""
    t0 = time.perf_counter()
    opts = options or StudyOptions()
    cfg = load_study(config)
    out = Path(out)
    missing = missing_datasets(cfg)
    if missing:
        raise BadInput(
            f"{len(missing)} dataset(s) of the study are missing, first {missing[0]}: export the splits "
            "(demokit export --format lerobot, with one --pad-to layout for transfer) or fix [datasets] template"
        )
    with output_lock(out, [cfg.path, *datasets(cfg)]):  # one study process per run folder
        return _run(cfg, out, opts, log, t0)


def _run(cfg: StudyConfig, out: Path, opts: StudyOptions, log, t0: float) -> StudyResult:
    check_config(cfg, out, opts.force)
    partial = remove_partials(out)
    for p in partial:
        log(f"partial run removed, will redo: {p}")
    results, command = Path(opts.results) if opts.results else None, opts.command or process_command()
    if results and results.is_dir():
        restored = restore_results(results, cfg, out)
        if restored:
            log(f"{restored} evaluation reports restored from {results}")
    work = StudyWork(cfg, out, log, after_run=_results_writer(cfg, out, results, command), command=command)
    runs = seed_major(plan_study(cfg, out))
    work.check_finished(runs)
    try:
        _do_runs(cfg, out, runs, work, opts.executor, log)
    finally:
        work.close()
    metrics, curves, files = summarize(cfg, out, command)
    if results:
        copy_results(out, results, cfg)
    if work.failed:
        raise DemokitError(
            f"{len(work.failed)} of {len(runs)} runs failed (the others are done and summarized; re-run to "
            f"retry them), first: {work.failed[0]}"
        )
    runs_n = sum(len(c) for c in curves.values())
    return StudyResult(
        out,
        runs_n,
        work.trained,
        work.skipped,
        work.evaluated,
        partial,
        metrics,
        files,
        time.perf_counter() - t0,
    )


def _do_runs(cfg: StudyConfig, out: Path, runs: list[StudyRun], work: StudyWork, executor, log) -> None:
    """Every run, on the executor, on ``jobs`` threads or one after another."""
    if executor.kind != "local":
        done = run_on_executor(cfg, out, runs, executor, log, work.command)
        work.trained, work.skipped, work.evaluated, work.failed = (
            done.trained, done.skipped, done.evaluated, done.failed,
        )  # fmt: skip
    elif cfg.jobs > 1:
        import_before_threads()
        pool = ThreadPoolExecutor(cfg.jobs)
        try:
            list(pool.map(work.run_logged, runs))
        finally:  # stopped (demokit.children): the runs not started never start
            pool.shutdown(wait=True, cancel_futures=True)
    else:
        for run in runs:
            work.run_logged(run)


def _results_writer(cfg: StudyConfig, out: Path, results: Path | None, command: str):
    """After each finished run: the summary so far, copied to ``results`` (one writer at a time)."""
    if results is None:
        return None
    lock = threading.Lock()

    def write() -> None:
        with lock:
            summarize(cfg, out, command)
            copy_results(out, results, cfg)

    return write
