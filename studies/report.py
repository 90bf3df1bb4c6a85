"""The tables of STUDY.md from the committed study results (studies/results/<name>/study.json): per
condition, saturation success (best over training) mean ± sd over seeds, and steps to 50% and to 80%
success_once (mean ± sd over the seeds that reached it, and how many did).

    .venv/bin/python studies/report.py            # prints the markdown tables
    .venv/bin/python studies/report.py --write    # replaces the generated block of STUDY.md
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from demokit.manifest_types import StudyManifest
from demokit.study.metrics import saturation, steps_to_threshold

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ("cpu_transfer", "cpu_source_size")
BEGIN, END = "<!-- report.py: begin -->", "<!-- report.py: end -->"


def _mean_sd(xs: list[float], digits: int) -> str:
    if not xs:
        return "-"
    sd = statistics.stdev(xs) if len(xs) > 1 else 0.0
    return f"{statistics.fmean(xs):.{digits}f} ± {sd:.{digits}f}"


def _steps(curves: list[list[tuple[int, float]]], threshold: float) -> str:
    hits = [t for t in (steps_to_threshold(c, threshold) for c in curves) if t is not None]
    return f"{_mean_sd([float(h) for h in hits], 0)} ({len(hits)}/{len(curves)})"


def table(name: str) -> str:
    path = ROOT / "studies" / "results" / name / "study.json"
    if not path.is_file():
        return f"### {name}\n\nNo results yet (studies/results/{name}/study.json is missing).\n"
    study = StudyManifest.read(path)
    lines = [
        f"### {name}",
        "",
        f"{study.metric}, 50 unseen evaluation seeds per checkpoint; mean ± sd over the seeds whose runs are "
        "evaluated at every checkpoint (how many; the checkpoints column also shows runs still in progress).",
        "",
        "| condition | seeds | checkpoints | saturation | steps to 50% | steps to 80% |",
        "|---|---|---|---|---|---|",
    ]
    for cond in study.curves:
        every = study.seed_curves(cond)
        full = max(len(c) for c in every)  # a run with fewer checkpoints is still being evaluated
        curves = [c for c in every if len(c) == full]
        sats = [x for x in (saturation(c) for c in curves) if x is not None]
        done = "/".join(str(len(c)) for c in every)
        lines.append(
            f"| {cond} | {len(curves)} | {done} | {_mean_sd(sats, 2)} | {_steps(curves, 0.5)} | "
            f"{_steps(curves, 0.8)} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--write", action="store_true")
    text = "\n".join(table(n) for n in STUDIES)
    if not ap.parse_args().write:
        print(text)
        return
    doc = ROOT / "STUDY.md"
    body = doc.read_text()
    head, rest = body.split(BEGIN, 1)
    doc.write_text(f"{head}{BEGIN}\n{text}{END}{rest.split(END, 1)[1]}")


if __name__ == "__main__":
    main()
