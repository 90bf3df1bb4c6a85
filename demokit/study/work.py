"""A study's work: each run's stages trained and its final stage's checkpoints evaluated, threads over child
processes when ``jobs`` > 1."""

from __future__ import annotations

import dataclasses
import json
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any

from demokit import children
from demokit.errors import BadInput, DemokitError
from demokit.evaluation import EvalConfig
from demokit.evaluation.evaluate import DEFAULT_INFERENCE_STEPS
from demokit.evaluation.warm import WarmEvaluator
from demokit.manifest import Manifest, process_command
from demokit.manifest_types.run_kinds import TrainingManifest
from demokit.names import MANIFEST_FILE
from demokit.runs import LAST, RunEval, RunSpec, StageOutcome
from demokit.study.config import StudyConfig
from demokit.study.eval_child import run_spec, spec_entry
from demokit.study.evals import EvalJob, run_evals, splits
from demokit.study.run_plan import StudyRun
from demokit.training.presets import preset
from demokit.training.trainer import TrainConfig


def import_before_threads() -> None:
    """Import what training and evaluation import, once, before two threads would import it at once (a
    module imported concurrently can be seen half-initialized), and make what they share."""
    import pyarrow.compute  # noqa: F401
    import pyarrow.parquet  # noqa: F401
    import torch  # noqa: F401
    from tqdm.std import tqdm

    # tqdm's class lock, made once here: `datasets`' thread_map deletes a lock it made itself on leaving,
    # under another thread's bar ("type object 'tqdm' has no attribute '_lock'" with jobs = 2)
    tqdm.get_lock()

    import demokit.evaluation  # noqa: F401
    import demokit.training  # noqa: F401
    import demokit.training.trainer  # noqa: F401


class StudyWork:
    """Trains and evaluates one run (condition x seed) at a time per calling thread, each as its ``RunSpec``;
    a stage shared by runs is trained once (a lock per stage folder), every checkpoint of a final stage is
    evaluated once."""

    def __init__(self, cfg: StudyConfig, out: Path, log, after_run=None, command: str | None = None):
        self.cfg, self.out, self.log = cfg, out, log
        self.command = command or process_command()  # what its trainings' manifests record
        self.after_run = after_run  # called after each run trained and evaluated here (not after a skip)
        self.trained = self.skipped = self.evaluated = 0
        self.failed: list[str] = []
        self._locks: dict[str, threading.Lock] = {}
        self._guard = threading.Lock()
        self._warm: Any = None  # jobs 1: one WarmEvaluator for every run's evaluations (``close``)

    def lock(self, key: str) -> threading.Lock:
        with self._guard:
            return self._locks.setdefault(key, threading.Lock())

    def check_finished(self, runs: list[StudyRun]) -> None:
        """Refuse at the start, not run by run, when a finished stage was trained with other options."""
        for run in runs:
            for st, key in zip(run.condition.stages, run.stages, strict=True):
                d = self.out / "stages" / key
                if (d / MANIFEST_FILE).is_file():
                    check_stage_options(d, self.cfg.preset, st.steps, self.cfg.batch_size)

    def spec(self, run: StudyRun) -> RunSpec:
        return study_run_spec(self.cfg, self.out, run, self.command)

    def run_logged(self, run: StudyRun, evaluate: bool = True) -> None:
        """``run``, with a failure logged and kept (the other runs go on) instead of raised."""
        try:
            if self.run(run, evaluate) and self.after_run:
                self.after_run()
        except DemokitError as e:
            self.failed.append(f"{run.condition.name} seed {run.seed}: {e}")
            self.log(f"FAILED {run.condition.name} seed {run.seed}: {e}")

    def run(self, run: StudyRun, evaluate: bool = True) -> bool:
        """Train and (unless not ``evaluate``) evaluate what ``run`` lacks; False when it was done already
        (every evaluation there: no stage needs training again)."""
        outcomes = self.spec(run).train_and_evaluate(self.score, self.lock, self.log, evaluate)
        if outcomes is None:
            self.skipped += 1
            return False
        self.count(outcomes)
        return True

    def count(self, outcomes: list[StageOutcome]) -> None:
        """Stages trained here, and those found done (reused)."""
        for outcome in outcomes:
            if outcome.result is None:
                self.skipped += 1
            else:
                self.trained += 1

    def score(self, evals: list[RunEval]) -> None:
        """``evals`` not done yet, all by one warm evaluator: in a child process of their own when ``jobs``
        > 1, else in this process by the one kept for every run (the env pool started once)."""
        entries = []
        for ev in (e for e in evals if not e.is_done()):
            self.log(f"eval {ev.label}")
            entries.append(spec_entry(ev.config(), ev.out))
        if not entries:
            return
        if self.cfg.jobs > 1:
            _eval_in_child(entries)
        else:
            self._warm = self._warm or WarmEvaluator()
            run_spec(entries, self._warm)
        self.evaluated += len(entries)

    def close(self) -> None:
        """The warm evaluator's env workers stopped (jobs 1; with more jobs each child closes its own)."""
        warm, self._warm = self._warm, None
        if warm is not None:
            warm.close()


def study_run_spec(cfg: StudyConfig, out: Path, run: StudyRun, command: str) -> RunSpec:
    """``run`` as a ``RunSpec``: its stages (the last saving a checkpoint every ``eval_every``), each
    fine-tuned from the one before, and every evaluation it needs (``study.evals``)."""
    init: Path | None = Path(run.condition.init) if run.condition.init else None
    stages = []
    for j, (st, key) in enumerate(zip(run.condition.stages, run.stages, strict=True)):
        folder = out / "stages" / key
        final = j == len(run.stages) - 1
        stages.append(
            TrainConfig(
                dataset=cfg.dataset(st.task, st.size, run.seed, st.mix),
                out=folder,
                preset=cfg.preset,
                steps=st.steps,
                batch_size=cfg.batch_size,
                device=cfg.device,
                init_from=init,
                seed=run.seed,
                save_every=cfg.eval_every if final else None,
                jobs=cfg.jobs,
                command=command,
            )
        )
        init = folder
    evals = tuple(run_eval(cfg, out, job, command) for job in run_evals(cfg, out, run.condition, run.stages))
    return RunSpec(run.key, tuple(stages), evals)


def run_eval(cfg: StudyConfig, out: Path, job: EvalJob, command: str) -> RunEval:
    """One of a run's evaluations: a checkpoint of its stage (a source's last one, shared by the runs
    fine-tuned from it) with the study's episodes, seeds, step limit and sampler."""
    step = LAST if job.step is None else job.step
    return RunEval(
        settings=dataclasses.replace(eval_config(cfg, out / "stages" / job.stage, job), command=command),
        out=job.out,
        checkpoint=step,
        shared=job.stage if job.step is None else None,
        label=f"{job.stage} step {step} on {job.env_id} ({job.split})",
    )


def check_stage_options(stage: Path, preset_name: str, steps: int, batch_size: int | None) -> None:
    """A finished stage is reused only if it was trained as it would be now: the same preset values, steps
    and batch size (a preset changed since, or an edited config, must not mix old runs into the results)."""

    done = TrainingManifest.from_manifest(Manifest.read(stage / MANIFEST_FILE))
    now = preset(preset_name)
    wanted = {"preset": preset_name, "steps": steps, "batch_size": batch_size or now.batch_size}
    recorded = {"preset": done.preset, "steps": done.steps, "batch_size": done.batch_size}
    recorded_values, now_values = _flat(done.preset_values), _flat(now.values())
    diffs = [f"{k}: {recorded[k]} there, {v} now" for k, v in wanted.items() if recorded[k] != v]
    keys = sorted(set(recorded_values) | set(now_values))
    diffs += [
        f"{k}: {recorded_values.get(k)} there, {now_values.get(k)} now"
        for k in keys
        if recorded_values.get(k) != now_values.get(k)
    ]
    if diffs:
        raise BadInput(
            f"{stage}: this finished stage was trained with other options ({'; '.join(diffs[:3])}); "
            "give the study a new `out` folder, or remove the stage to retrain it"
        )


def _flat(values: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in values.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def eval_config(cfg: StudyConfig, checkpoint: Path, job: EvalJob):
    """The evaluation of ``checkpoint`` for ``job``: the study's episodes, seeds, step limit and sampler."""

    _, first_seed, episodes = next(s for s in splits(cfg) if s[0] == job.split)
    return EvalConfig(
        policy=checkpoint,
        env_id=job.env_id,
        episodes=episodes,
        seed=first_seed,
        envs=cfg.eval_envs,
        max_episode_steps=cfg.max_episode_steps,
        device=cfg.device,
        inference_steps=cfg.inference_steps or DEFAULT_INFERENCE_STEPS,
    )


def _eval_in_child(entries: list[dict[str, Any]]) -> None:
    """The evaluations in their own process (``demokit.study.eval_child``): a study thread must not fork
    env workers itself. The spec travels as a JSON file, never as CLI flags."""
    with tempfile.TemporaryDirectory(prefix="demokit-study-eval-") as tmp:
        spec = Path(tmp) / "spec.json"
        spec.write_text(json.dumps(entries))
        p = children.run([sys.executable, "-m", "demokit.study.eval_child", str(spec)])
    if p.returncode != 0:
        last = (p.stderr.strip().splitlines() or ["no output"])[-1]
        raise DemokitError(f"evaluation of {entries[0]['policy']} failed (exit {p.returncode}): {last}")
