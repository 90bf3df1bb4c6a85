"""A study's summary: one curve per run, metrics per condition, the plot and study.json, from the
evaluations done so far; and the small result files copied out."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

from demokit.atomic import atomic_file
from demokit.hashing import sha256_file
from demokit.manifest import process_command, stack_versions
from demokit.manifest_types.study_kind import StudyManifest
from demokit.study.config import StudyConfig
from demokit.study.episode_csv import EPISODE_COLUMNS, run_episode_rows
from demokit.study.metrics import condition_metrics, fmt
from demokit.study.plot import plot_curves
from demokit.study.provenance import study_provenance
from demokit.study.run_plan import plan_study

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


def summarize(
    cfg: StudyConfig, out: Path, command: str | None = None
) -> tuple[list[dict[str, Any]], dict, dict[str, Path]]:
    """Curves, metrics, plot and study.json from the evaluations in ``out`` so far (runs not evaluated yet
    are left out), e.g. to look at or commit a study that is still running."""
    curves: dict[str, dict[int, list[tuple[int, float]]]] = {}
    files: dict[str, Path] = {}
    for run in plan_study(cfg, out):
        key = run.key
        episodes = run_episode_rows(cfg, out, run.condition, run.seed, run.stages)
        if episodes:
            files[f"episodes {key}"] = _write_csv(out / "episodes" / f"{key}.csv", episodes, EPISODE_COLUMNS)
        rows = _curve_rows(out, key)
        if not rows:
            continue
        files[key] = _write_curve(out / "curves" / f"{key}.csv", rows)
        curves.setdefault(run.condition.name, {})[run.seed] = [(r["step"], r[cfg.metric]) for r in rows]
    metrics = [
        {"condition": name, **condition_metrics(by_seed, cfg.success_threshold)}
        for name, by_seed in curves.items()
    ]
    files.update(_write_summary(cfg, out, metrics, curves, command or process_command()))
    return metrics, curves, files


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


def _write_csv(path: Path, rows: list[dict[str, Any]], columns) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path, force=True) as tmp:
        tmp.write_text(_csv_text(rows, columns))
    return path


def _write_curve(path: Path, rows: list[dict[str, Any]]) -> Path:
    return _write_csv(path, rows, CSV_COLUMNS)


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


def _write_summary(cfg: StudyConfig, out: Path, metrics, curves, command: str) -> dict[str, Path]:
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
    manifest = StudyManifest(
        name=cfg.name,
        config=cfg.path.name,
        config_sha256=sha256_file(cfg.path),
        command=command,
        versions=stack_versions(),
        metric=cfg.metric,
        success_threshold=cfg.success_threshold,
        metrics=metrics,
        curves={c: {str(s): v for s, v in by.items()} for c, by in curves.items()},
        **study_provenance(cfg),
    )
    with atomic_file(paths["study_json"], force=True) as tmp:
        tmp.write_text(manifest.to_json())
    return paths
