"""A study's work: each run's stages trained and its final stage's checkpoints evaluated, threads over child
processes when ``jobs`` > 1."""

from __future__ import annotations

import json
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any

from demokit import children
from demokit.errors import BadInput, DemokitError
from demokit.names import MANIFEST_FILE
from demokit.study.config import StudyConfig
from demokit.study.eval_child import run_spec, spec_entry
from demokit.study.evals import EvalJob, run_evals, run_is_done, splits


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
    """Trains and evaluates one run (condition x seed) at a time per calling thread; a stage shared by runs
    is trained once (a lock per stage folder), every checkpoint of a final stage is evaluated once."""

    def __init__(self, cfg: StudyConfig, out: Path, log, after_run=None):
        self.cfg, self.out, self.log = cfg, out, log
        self.after_run = after_run  # called after each run trained and evaluated here (not after a skip)
        self.trained = self.skipped = self.evaluated = 0
        self.failed: list[str] = []
        self._locks: dict[str, threading.Lock] = {}
        self._guard = threading.Lock()
        self._warm: Any = None  # jobs 1: one WarmEvaluator for every run's evaluations (``close``)

    def _lock(self, key: str) -> threading.Lock:
        with self._guard:
            return self._locks.setdefault(key, threading.Lock())

    def check_finished(self, runs: list[dict[str, Any]]) -> None:
        """Refuse at the start, not run by run, when a finished stage was trained with other options."""
        for run in runs:
            cond = next(c for c in self.cfg.conditions if c.name == run["condition"])
            for st, key in zip(cond.stages, run["stages"], strict=True):
                d = self.out / "stages" / key
                if (d / MANIFEST_FILE).is_file():
                    check_stage_options(d, self.cfg.preset, st.steps, self.cfg.batch_size)

    def run_logged(self, run: dict[str, Any], evaluate: bool = True) -> None:
        """``run``, with a failure logged and kept (the other runs go on) instead of raised."""
        try:
            if self.run(run, evaluate) and self.after_run:
                self.after_run()
        except DemokitError as e:
            self.failed.append(f"{run['condition']} seed {run['seed']}: {e}")
            self.log(f"FAILED {run['condition']} seed {run['seed']}: {e}")

    def run(self, run: dict[str, Any], evaluate: bool = True) -> bool:
        """Train and (unless not ``evaluate``) evaluate what ``run`` lacks; False when it was done already."""
        cond = next(c for c in self.cfg.conditions if c.name == run["condition"])
        seed, keys = run["seed"], run["stages"]
        jobs = run_evals(self.cfg, self.out, cond, keys)
        if run_is_done(jobs):  # every evaluation is there: no stage needs training again
            self.skipped += 1
            return False
        init: Path | None = Path(cond.init) if cond.init else None
        for j, (st, key) in enumerate(zip(cond.stages, keys, strict=True)):
            with self._lock(key):
                self._train(st, key, seed, init, final=j == len(keys) - 1)
            init = self.out / "stages" / key
        if evaluate:
            self._evaluate(jobs)
        return True

    def _train(self, st, key: str, seed: int, init: Path | None, final: bool) -> None:
        from demokit.training import TrainConfig, train_policy

        d = self.out / "stages" / key
        if (d / MANIFEST_FILE).is_file():  # trained as it would be now: check_finished
            self.skipped += 1
            return
        self.log(f"train {key}")
        cfg = self.cfg
        train_policy(
            TrainConfig(
                dataset=cfg.dataset(st.task, st.size, seed, st.mix),
                out=d,
                preset=cfg.preset,
                steps=st.steps,
                batch_size=cfg.batch_size,
                device=cfg.device,
                init_from=init,
                seed=seed,
                save_every=cfg.eval_every if final else None,
                jobs=cfg.jobs,
            )
        )
        self.trained += 1

    def _evaluate(self, jobs: list[EvalJob]) -> None:
        """The run's missing evaluations; a source's own (shared by the runs fine-tuned from it) under that
        source's lock, so two runs never score it twice."""
        shared = [j for j in jobs if j.step is None]
        for stage in dict.fromkeys(j.stage for j in shared):
            with self._lock(f"evaluate {stage}"):
                self.score([j for j in shared if j.stage == stage])
        self.score([j for j in jobs if j.step is not None])

    def score(self, jobs: list[EvalJob]) -> None:
        """``jobs`` not done yet, all by one warm evaluator: in a child process of their own when ``jobs`` >
        1, else in this process by the one kept for every run (the env pool started once)."""
        entries = []
        for job in (j for j in jobs if not j.out.is_file()):
            step = "last" if job.step is None else job.step
            self.log(f"eval {job.stage} step {step} on {job.env_id} ({job.split})")
            entries.append(spec_entry(eval_config(self.cfg, self._checkpoint(job), job), job.out))
        if not entries:
            return
        if self.cfg.jobs > 1:
            _eval_in_child(entries)
        else:
            from demokit.evaluation.warm import WarmEvaluator

            self._warm = self._warm or WarmEvaluator()
            run_spec(entries, self._warm)
        self.evaluated += len(entries)

    def close(self) -> None:
        """The warm evaluator's env workers stopped (jobs 1; with more jobs each child closes its own)."""
        warm, self._warm = self._warm, None
        if warm is not None:
            warm.close()

    def _checkpoint(self, job: EvalJob) -> Path:
        from demokit.training import checkpoint_dirs

        found = dict(checkpoint_dirs(self.out / "stages" / job.stage))
        step = max(found) if job.step is None and found else job.step
        if step not in found:
            raise DemokitError(f"{self.out / 'stages' / job.stage}: no checkpoint at step {step}")
        return found[step]


def check_stage_options(stage: Path, preset_name: str, steps: int, batch_size: int | None) -> None:
    """A finished stage is reused only if it was trained as it would be now: the same preset values, steps
    and batch size (a preset changed since, or an edited config, must not mix old runs into the results)."""
    from demokit.manifest import Manifest
    from demokit.manifest_types.run_kinds import TrainingManifest
    from demokit.training.presets import preset

    done = TrainingManifest.from_manifest(Manifest.read(stage / MANIFEST_FILE))
    now = preset(preset_name)
    wanted = {"preset": preset_name, "steps": steps, "batch_size": batch_size or now["batch_size"]}
    recorded = {"preset": done.preset, "steps": done.steps, "batch_size": done.batch_size}
    recorded_values, now_values = _flat(done.preset_values), _flat(json.loads(json.dumps(now)))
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
    from demokit.evaluation import EvalConfig
    from demokit.evaluation.evaluate import DEFAULT_INFERENCE_STEPS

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
