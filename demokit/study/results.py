"""A study's small results (no checkpoints) copied out to be committed, and copied back in to resume.

``copy_results`` writes the summary files, the per-run curves and episode CSVs, and every evaluation report
of the study's plan (``evals/``, ``source_evals/``), with the checkpoint paths in them made relative to the
study folder. ``restore_results`` copies those reports back into a study folder that lacks them: a run
whose every evaluation is restored is done and is not trained again, so a study committed part-way resumes
on a machine that has none of its checkpoints.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from demokit.atomic import atomic_file
from demokit.study.config import StudyConfig
from demokit.study.evals import run_evals
from demokit.study.run_plan import plan_study

RESULT_FILES = ("metrics.csv", "metrics.md", "curves.png", "study.json")
REPORT_PATH_FIELDS = ("policy", "run")  # checkpoint paths inside an evaluation report


def report_files(cfg: StudyConfig, out: Path) -> list[Path]:
    """Every evaluation report the study's plan has, relative to the study folder (done or not)."""
    files = {
        job.out.relative_to(out)
        for run in plan_study(cfg, out)
        for job in run_evals(cfg, out, run.condition, run.stages)
    }
    return sorted(files)


def copy_results(out: Path, dest: Path, cfg: StudyConfig | None = None) -> list[Path]:
    """The small results of a study folder copied to ``dest``; with ``cfg``, its evaluation reports too."""
    dest.mkdir(parents=True, exist_ok=True)
    copied = []
    for name in RESULT_FILES:
        if (out / name).is_file():
            shutil.copyfile(out / name, dest / name)
            copied.append(dest / name)
    for sub in ("curves", "episodes"):
        (dest / sub).mkdir(exist_ok=True)
        for f in sorted((out / sub).glob("*.csv")):
            shutil.copyfile(f, dest / sub / f.name)
            copied.append(dest / sub / f.name)
    for rel in report_files(cfg, out) if cfg else []:
        if (out / rel).is_file():
            copied.append(_copy_report(out / rel, dest / rel, out))
    return copied


def _copy_report(src: Path, dest: Path, out: Path) -> Path:
    """One evaluation report, its checkpoint paths relative to the study folder (no machine paths)."""
    report = json.loads(src.read_text())
    for field in REPORT_PATH_FIELDS:
        value = report.get(field)
        if isinstance(value, str) and os.path.isabs(value):
            report[field] = _relative(Path(value), out)
    text = json.dumps(report, indent=2) + "\n"
    if dest.is_file() and dest.read_text() == text:
        return dest
    dest.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(dest, force=True) as tmp:
        tmp.write_text(text)
    return dest


def _relative(path: Path, out: Path) -> str:
    for base in (out.resolve(), out.absolute()):
        try:
            return path.relative_to(base).as_posix()
        except ValueError:
            pass
    try:
        return path.resolve().relative_to(out.resolve()).as_posix()
    except ValueError:
        return path.name


def restore_results(results: Path, cfg: StudyConfig, out: Path) -> int:
    """Evaluation reports of the study's plan found in ``results`` and missing in ``out``, copied in."""
    restored = 0
    for rel in report_files(cfg, out):
        src, dest = results / rel, out / rel
        if src.is_file() and not dest.is_file():
            dest.parent.mkdir(parents=True, exist_ok=True)
            with atomic_file(dest, force=False) as tmp:
                shutil.copyfile(src, tmp)
            restored += 1
    return restored
