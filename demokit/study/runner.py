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
import time
from pathlib import Path
from typing import Any

from demokit.atomic import atomic_file
from demokit.errors import BadInput, OutputExists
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
        part = f"{st.task}-n{st.size}-{st.steps}st" + (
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
        cfg.dataset(st.task, st.size, seed)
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
    """Run (or resume) the study described by ``config``."""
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
    from demokit.training import TrainConfig, train_policy

    _check_config(cfg, out, force)
    partial = _remove_partials(out)
    for p in partial:
        log(f"partial run removed, will redo: {p}")
    trained = skipped = evaluated = 0
    curves: dict[str, dict[int, list[tuple[int, float]]]] = {}
    files: dict[str, Path] = {}
    for run in plan_study(cfg, out):
        cond = next(c for c in cfg.conditions if c.name == run["condition"])
        seed, keys = run["seed"], run["stages"]
        init: Path | None = Path(cond.init) if cond.init else None
        for j, (st, key) in enumerate(zip(cond.stages, keys, strict=True)):
            d = out / "stages" / key
            final = j == len(keys) - 1
            if (d / MANIFEST_FILE).is_file():
                skipped += 1
            else:
                log(f"train {key}")
                train_policy(
                    TrainConfig(
                        dataset=cfg.dataset(st.task, st.size, seed),
                        out=d,
                        preset=cfg.preset,
                        steps=st.steps,
                        batch_size=cfg.batch_size,
                        device=cfg.device,
                        init_from=init,
                        seed=seed,
                        save_every=cfg.eval_every if final else None,
                    )
                )
                trained += 1
            init = d
        rows, n = _evaluate_stage(cfg, out, keys[-1], cond.target.task, log)
        evaluated += n
        files[keys[-1]] = _write_curve(out / "curves" / f"{keys[-1]}.csv", rows)
        curves.setdefault(cond.name, {})[seed] = [(r["step"], r[cfg.metric]) for r in rows]
    metrics = [
        {"condition": name, **condition_metrics(by_seed, cfg.success_threshold)}
        for name, by_seed in curves.items()
    ]
    files.update(_write_summary(cfg, out, metrics, curves))
    return StudyResult(
        out,
        sum(len(c) for c in curves.values()),
        trained,
        skipped,
        evaluated,
        partial,
        metrics,
        files,
        time.perf_counter() - t0,
    )


def _evaluate_stage(cfg: StudyConfig, out: Path, key: str, env_id: str, log) -> tuple[list[dict], int]:
    from demokit.evaluation import EvalConfig, evaluate_policy
    from demokit.training import checkpoint_dirs

    rows, n = [], 0
    for step, ck in checkpoint_dirs(out / "stages" / key):
        f = out / "evals" / key / f"step_{step:06d}.json"
        if not f.is_file():
            log(f"eval {key} step {step}")
            rep = evaluate_policy(
                EvalConfig(
                    policy=ck,
                    env_id=env_id,
                    episodes=cfg.eval_episodes,
                    max_episode_steps=cfg.max_episode_steps,
                    workers=cfg.workers,
                    device=cfg.device,
                )
            )
            f.parent.mkdir(parents=True, exist_ok=True)
            with atomic_file(f) as tmp:
                tmp.write_text(json.dumps(rep, indent=2) + "\n")
            n += 1
        rep = json.loads(f.read_text())
        rows.append(
            {
                "step": step,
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
    return rows, n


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
                    "config": str(cfg.path),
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
