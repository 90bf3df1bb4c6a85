"""A study's work: each run's stages trained and its final stage's checkpoints evaluated, threads over child
processes when ``jobs`` > 1."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

from demokit.atomic import atomic_file
from demokit.errors import BadInput, DemokitError
from demokit.study.config import StudyConfig
from demokit.workspace import MANIFEST_FILE


def import_before_threads() -> None:
    """Import what training and evaluation import, once, before two threads would import it at once (a
    module imported concurrently can be seen half-initialized)."""
    import pyarrow.compute  # noqa: F401
    import pyarrow.parquet  # noqa: F401
    import torch  # noqa: F401

    import demokit.evaluation  # noqa: F401
    import demokit.training  # noqa: F401
    import demokit.training.trainer  # noqa: F401


class StudyWork:
    """Trains and evaluates one run (condition x seed) at a time per calling thread; a stage shared by runs
    is trained once (a lock per stage folder), every checkpoint of a final stage is evaluated once."""

    def __init__(self, cfg: StudyConfig, out: Path, log):
        self.cfg, self.out, self.log = cfg, out, log
        self.trained = self.skipped = self.evaluated = 0
        self.failed: list[str] = []
        self._locks: dict[str, threading.Lock] = {}
        self._guard = threading.Lock()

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

    def run_logged(self, run: dict[str, Any]) -> None:
        """``run``, with a failure logged and kept (the other runs go on) instead of raised."""
        try:
            self.run(run)
        except DemokitError as e:
            self.failed.append(f"{run['condition']} seed {run['seed']}: {e}")
            self.log(f"FAILED {run['condition']} seed {run['seed']}: {e}")

    def run(self, run: dict[str, Any]) -> None:
        cond = next(c for c in self.cfg.conditions if c.name == run["condition"])
        seed, keys = run["seed"], run["stages"]
        init: Path | None = Path(cond.init) if cond.init else None
        for j, (st, key) in enumerate(zip(cond.stages, keys, strict=True)):
            with self._lock(key):
                self._train(st, key, seed, init, final=j == len(keys) - 1)
            init = self.out / "stages" / key
        self._evaluate(keys[-1], cond.target.task)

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

    def _evaluate(self, key: str, env_id: str) -> None:
        from demokit.training import checkpoint_dirs

        for step, ck in checkpoint_dirs(self.out / "stages" / key):
            f = self.out / "evals" / key / f"step_{step:06d}.json"
            if f.is_file():
                continue
            self.log(f"eval {key} step {step}")
            f.parent.mkdir(parents=True, exist_ok=True)
            if self.cfg.jobs > 1:
                _eval_in_child(self.cfg, ck, env_id, f)
            else:
                _eval_here(self.cfg, ck, env_id, f)
            self.evaluated += 1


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


def _eval_args(cfg: StudyConfig, env_id: str) -> dict[str, Any]:
    from demokit.evaluation.evaluate import DEFAULT_INFERENCE_STEPS

    return {
        "env_id": env_id,
        "episodes": cfg.eval_episodes,
        "max_episode_steps": cfg.max_episode_steps,
        "envs": cfg.eval_envs,
        "inference_steps": cfg.inference_steps or DEFAULT_INFERENCE_STEPS,
        "device": cfg.device,
    }


def _eval_here(cfg: StudyConfig, ck: Path, env_id: str, f: Path) -> None:
    from demokit.evaluation import EvalConfig, evaluate_policy

    rep = evaluate_policy(EvalConfig(policy=ck, **_eval_args(cfg, env_id)))
    with atomic_file(f) as tmp:
        tmp.write_text(json.dumps(rep, indent=2) + "\n")


def _eval_in_child(cfg: StudyConfig, ck: Path, env_id: str, f: Path) -> None:
    """``demokit eval`` in its own process: a study thread must not fork env workers itself."""
    a = _eval_args(cfg, env_id)
    cmd = [sys.executable, "-m", "demokit", "eval", "--policy", str(ck), "--env", env_id]
    cmd += ["--episodes", str(a["episodes"]), "--envs", str(a["envs"]), "--device", a["device"]]
    cmd += ["--inference-steps", str(a["inference_steps"]), "--out", str(f)]
    if a["max_episode_steps"] is not None:
        cmd += ["--max-episode-steps", str(a["max_episode_steps"])]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        last = (p.stderr.strip().splitlines() or ["no output"])[-1]
        raise DemokitError(f"evaluation of {ck} failed (exit {p.returncode}): {last}")
