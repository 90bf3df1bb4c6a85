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

import csv
import dataclasses
import io
import json
import re
import shutil
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from demokit.atomic import atomic_file
from demokit.errors import BadInput, DemokitError, OutputExists
from demokit.hashing import sha256_file
from demokit.manifest import current_command, stack_versions
from demokit.outguard import output_lock
from demokit.study.config import Condition, StudyConfig, load_study
from demokit.study.metrics import condition_metrics, fmt
from demokit.study.plot import plot_curves
from demokit.workspace import MANIFEST_FILE

CSV_COLUMNS = (
    "step",
    "success_once",
    "success_once_lo",
    "success_once_hi",
    "success_at_end",
    "success_at_end_lo",
    "success_at_end_hi",
    "episodes",
    "mean_episode_length",
    "max_episode_steps",
)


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


def _slug(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", s)


def stage_keys(cond: Condition, seed: int, eval_every: int) -> list[str]:
    """Folder names of a condition's stages; a prefix shared by two chains has one name (trained once)."""
    prefix = ""
    if cond.init:
        from demokit.training import resolve_checkpoint

        prefix = f"init-{sha256_file(resolve_checkpoint(cond.init).pretrained / 'model.safetensors')[:8]}"
    keys = []
    for j, st in enumerate(cond.stages):
        part = f"{st.task}-n{st.size}{'-mix50' if st.mix else ''}-{st.steps}st" + (
            f"-ev{eval_every}" if j == len(cond.stages) - 1 else ""
        )
        prefix = f"{prefix}__{part}" if prefix else part
        keys.append(_slug(f"{prefix}-seed{seed}"))
    return keys


def _remove_partials(folder: Path) -> list[str]:
    removed = []
    for p in folder.rglob(".*.tmp-*") if folder.is_dir() else []:
        removed.append(str(p.relative_to(folder)))
        shutil.rmtree(p) if p.is_dir() else p.unlink()
    return removed


def default_out(cfg: StudyConfig) -> Path:
    from demokit.workspace import find_workspace

    ws = find_workspace(cfg.path.parent)
    return (ws.dir("runs") if ws else cfg.path.parent / "runs") / f"study-{cfg.name}"


def _check_config(cfg: StudyConfig, out: Path, force: bool) -> None:
    copy = out / "study.toml"
    text = cfg.path.read_text()
    if copy.is_file() and copy.read_text() != text and not force:
        raise OutputExists(
            f"{out}: holds a study run with a different config; pass another --out, or --force to continue "
            "this folder with the new config"
        )
    out.mkdir(parents=True, exist_ok=True)
    copy.write_text(text)


def _datasets(cfg: StudyConfig) -> set[Path]:
    return {
        cfg.dataset(st.task, st.size, seed, st.mix)
        for cond in cfg.conditions
        for seed in cfg.seeds
        for st in cond.stages
    }


def _missing_datasets(cfg: StudyConfig) -> list[str]:
    return sorted(str(p) for p in _datasets(cfg) if not (p / "meta" / "info.json").is_file())


def plan_study(cfg: StudyConfig, out: Path) -> list[dict[str, Any]]:
    """Every run (condition x seed) with its stages and whether each is done."""
    rows = []
    for cond in cfg.conditions:
        for seed in cfg.seeds:
            keys = stage_keys(cond, seed, cfg.eval_every)
            rows.append(
                {
                    "condition": cond.name,
                    "seed": seed,
                    "stages": keys,
                    "done": [(out / "stages" / k / MANIFEST_FILE).is_file() for k in keys],
                    "curve": str(out / "curves" / f"{keys[-1]}.csv"),
                }
            )
    return rows


def run_study(
    config: Path | str, out: Path | str | None = None, force: bool = False, log=lambda msg: None
) -> StudyResult:
    """Run (or resume) the study described by ``config``: ``jobs`` runs at a time, then curves and metrics."""
    t0 = time.perf_counter()
    cfg = load_study(config)
    out = Path(out) if out else default_out(cfg)
    missing = _missing_datasets(cfg)
    if missing:
        raise BadInput(
            f"{len(missing)} dataset(s) of the study are missing, first {missing[0]}: export the splits "
            "(demokit export --format lerobot, with one --pad-to layout for transfer) or fix [datasets] template"
        )
    with output_lock(out, [cfg.path, *_datasets(cfg)]):  # one study process per run folder
        return _run(cfg, out, force, log, t0)


def _run(cfg: StudyConfig, out: Path, force: bool, log, t0: float) -> StudyResult:
    _check_config(cfg, out, force)
    partial = _remove_partials(out)
    for p in partial:
        log(f"partial run removed, will redo: {p}")
    work = _StudyWork(cfg, out, log)
    runs = _seed_major(plan_study(cfg, out))
    if cfg.jobs > 1:
        _import_before_threads()
        with ThreadPoolExecutor(cfg.jobs) as pool:
            list(pool.map(work.run_logged, runs))
    else:
        for run in runs:
            work.run_logged(run)
    metrics, curves, files = summarize(cfg, out)
    if work.failed:
        raise DemokitError(
            f"{len(work.failed)} of {len(runs)} runs failed (the others are done and summarized; re-run to "
            f"retry them), first: {work.failed[0]}"
        )
    runs_n = sum(len(c) for c in curves.values())
    return StudyResult(
        out, runs_n, work.trained, work.skipped, work.evaluated, partial, metrics, files, time.perf_counter() - t0
    )


def summarize(cfg: StudyConfig, out: Path) -> tuple[list[dict[str, Any]], dict, dict[str, Path]]:
    """Curves, metrics, plot and study.json from the evaluations in ``out`` so far (runs not evaluated yet
    are left out), e.g. to look at or commit a study that is still running."""
    curves: dict[str, dict[int, list[tuple[int, float]]]] = {}
    files: dict[str, Path] = {}
    for run in plan_study(cfg, out):
        key = run["stages"][-1]
        rows = _curve_rows(out, key)
        if not rows:
            continue
        files[key] = _write_curve(out / "curves" / f"{key}.csv", rows)
        curves.setdefault(run["condition"], {})[run["seed"]] = [(r["step"], r[cfg.metric]) for r in rows]
    metrics = [
        {"condition": name, **condition_metrics(by_seed, cfg.success_threshold)}
        for name, by_seed in curves.items()
    ]
    files.update(_write_summary(cfg, out, metrics, curves))
    return metrics, curves, files


def _import_before_threads() -> None:
    """Import what training and evaluation import, once, before two threads would import it at once (a
    module imported concurrently can be seen half-initialized)."""
    import pyarrow.compute  # noqa: F401
    import pyarrow.parquet  # noqa: F401
    import torch  # noqa: F401

    import demokit.evaluation  # noqa: F401
    import demokit.training  # noqa: F401
    import demokit.training.trainer  # noqa: F401


def _seed_major(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Runs ordered seed-major: every condition's first seed, then every condition's second, and so on, so a
    study stopped part-way has covered each condition before it repeats any (the order within a seed is the
    grid's). Side-by-side jobs wait at most once per seed on that seed's shared source stage."""
    return sorted(runs, key=lambda r: r["seed"])


class _StudyWork:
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
        if (d / MANIFEST_FILE).is_file():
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


def _curve_rows(out: Path, key: str) -> list[dict[str, Any]]:
    rows = []
    for f in sorted((out / "evals" / key).glob("step_*.json")):
        rep = json.loads(f.read_text())
        rows.append(
            {
                "step": int(f.stem.removeprefix("step_")),
                "success_once": rep["success_once"]["rate"],
                "success_once_lo": rep["success_once"]["ci95"][0],
                "success_once_hi": rep["success_once"]["ci95"][1],
                "success_at_end": rep["success_at_end"]["rate"],
                "success_at_end_lo": rep["success_at_end"]["ci95"][0],
                "success_at_end_hi": rep["success_at_end"]["ci95"][1],
                "episodes": rep["episodes"],
                "mean_episode_length": rep["episode_length"]["mean"],
                "max_episode_steps": rep["max_episode_steps"],
            }
        )
    return rows


def _csv_text(rows: list[dict[str, Any]], columns) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def _write_curve(path: Path, rows: list[dict[str, Any]]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path, force=True) as tmp:
        tmp.write_text(_csv_text(rows, CSV_COLUMNS))
    return path


METRIC_COLUMNS = (
    "condition",
    "seeds",
    "saturation_mean",
    "saturation_sd",
    "steps_to_threshold_mean",
    "steps_to_threshold_sd",
    "reached_threshold",
)


def metrics_markdown(cfg: StudyConfig, metrics: list[dict[str, Any]]) -> str:
    head = (
        f"# Study {cfg.name}: {cfg.metric}, threshold {cfg.success_threshold:g}\n\n"
        "| condition | seeds | saturation (mean ± sd) | steps to threshold (mean ± sd) | reached |\n"
        "|---|---|---|---|---|\n"
    )
    body = "".join(
        f"| {m['condition']} | {m['seeds']} | {fmt(m['saturation_mean'])} ± {fmt(m['saturation_sd'])} | "
        f"{fmt(m['steps_to_threshold_mean'], 0)} ± {fmt(m['steps_to_threshold_sd'], 0)} | "
        f"{m['reached_threshold']} |\n"
        for m in metrics
    )
    return head + body


def _write_summary(cfg: StudyConfig, out: Path, metrics, curves) -> dict[str, Path]:
    paths = {"metrics_csv": out / "metrics.csv", "metrics_md": out / "metrics.md", "plot": out / "curves.png"}
    with atomic_file(paths["metrics_csv"], force=True) as tmp:
        tmp.write_text(_csv_text(metrics, METRIC_COLUMNS))
    with atomic_file(paths["metrics_md"], force=True) as tmp:
        tmp.write_text(metrics_markdown(cfg, metrics))
    with atomic_file(paths["plot"], force=True) as tmp:
        plot_curves(
            curves, tmp, cfg.metric, f"{cfg.name}: {cfg.metric} vs. training step", cfg.success_threshold
        )
    paths["study_json"] = out / "study.json"
    with atomic_file(paths["study_json"], force=True) as tmp:
        tmp.write_text(
            json.dumps(
                {
                    "name": cfg.name,
                    "config": cfg.path.name,
                    "config_sha256": sha256_file(cfg.path),
                    "command": current_command(),
                    "versions": stack_versions(),
                    "metric": cfg.metric,
                    "success_threshold": cfg.success_threshold,
                    "metrics": metrics,
                    "curves": {c: {str(s): v for s, v in by.items()} for c, by in curves.items()},
                },
                indent=2,
            )
            + "\n"
        )
    return paths


RESULT_FILES = ("metrics.csv", "metrics.md", "curves.png", "study.json")


def copy_results(out: Path, dest: Path) -> list[Path]:
    """The small results of a study folder (no checkpoints) copied to ``dest``, e.g. to commit them."""
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "curves").mkdir(exist_ok=True)
    copied = []
    for name in RESULT_FILES:
        if (out / name).is_file():
            shutil.copyfile(out / name, dest / name)
            copied.append(dest / name)
    for f in sorted((out / "curves").glob("*.csv")):
        shutil.copyfile(f, dest / "curves" / f.name)
        copied.append(dest / "curves" / f.name)
    return copied
