"""Policies that stay at the goal: PickCube-v1 trained on the 100 recorded demos (replayed to pd_ee_delta_pos,
state, Pick+Push union layout and stats) without and with ``export --hold N``, in one run; each policy scored
on the same 100 unseen seeds (100-step limit, eval's defaults), success_once and success_at_end.

Resumable: exports, training runs and evaluations are kept under --work and skipped when present. Writes
bench/results/hold.md.

    bash studies/prepare_data.sh && .venv/bin/python bench/bench_hold.py [--holds 0,20] [--data studies/data]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from datetime import date
from pathlib import Path

from results_md import write_result

ROOT = Path(__file__).resolve().parents[1]
DEMOKIT = str(Path(sys.executable).parent / "demokit")
TASK, OTHER, SPLIT = "PickCube-v1", "PushCube-v1", "n100-seed0"
STEPS, EPISODES, MAX_STEPS = 4000, 100, 100


def sh(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1"}
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def export(data: Path, work: Path, hold: int) -> Path:
    if hold == 0:
        return data / "lerobot" / TASK / SPLIT  # studies/prepare_data.sh's export, the same statistics
    out = work / f"lerobot-hold{hold}" / TASK / SPLIT
    if not (out / "manifest.json").is_file():
        stats_from = [
            a for e in (TASK, OTHER) for a in ("--stats-from", str(data / "replay" / e / "trajectory.h5"))
        ]
        sh([DEMOKIT, "export", str(data / "splits" / TASK / SPLIT / "trajectory.h5"), "--format", "lerobot",
            "--pad-to", f"{TASK},{OTHER}", "--stats", "union", *stats_from, "--hold", str(hold),
            "--out", str(out)])  # fmt: skip
    return out


def train_and_eval(dataset: Path, work: Path, name: str) -> dict:
    run, report = work / f"train-{name}", work / f"eval-{name}.json"
    if not (run / "manifest.json").is_file():
        sh([DEMOKIT, "train", "--dataset", str(dataset), "--preset", "cpu", "--steps", str(STEPS),
            "--seed", "0", "--out", str(run)])  # fmt: skip
    if not report.is_file():
        sh([DEMOKIT, "eval", "--policy", str(run), "--env", TASK, "--episodes", str(EPISODES),
            "--max-episode-steps", str(MAX_STEPS), "--out", str(report)])  # fmt: skip
    rep = json.loads(report.read_text())
    rep["train_seconds"] = json.loads((run / "manifest.json").read_text())["results"]["seconds"]
    return rep


def pct(r: dict) -> str:
    return f"{100 * r['rate']:.0f}% [{100 * r['ci95'][0]:.0f}, {100 * r['ci95'][1]:.0f}]"


def cpu_model() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return "unknown CPU"


def commit() -> str:
    p = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    return p.stdout.strip() or "unknown"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--holds", default="0,20", help="held frames appended to each episode, one run per value")
    ap.add_argument(
        "--data", type=Path, default=ROOT / "studies" / "data", help="studies/prepare_data.sh's folder"
    )
    ap.add_argument("--work", type=Path, default=ROOT / "studies" / "data" / "bench-hold")
    a = ap.parse_args()
    a.work.mkdir(parents=True, exist_ok=True)
    datasets = {h: export(a.data, a.work, h) for h in map(int, a.holds.split(","))}
    rows = [(h, train_and_eval(d, a.work, f"hold{h}")) for h, d in datasets.items()]
    lines = [
        "# export --hold: PickCube-v1 policies that stay at the goal",
        "",
        f"{date.today().isoformat()}, commit {commit()}, {os.cpu_count()} cores ({cpu_model()}). 100 recorded "
        f"PickCube-v1 demos (split {SPLIT}, replayed to pd_ee_delta_pos, state, Pick+Push union layout and "
        f"stats), cpu preset, {STEPS} steps, training seed 0; {EPISODES} evaluation seeds disjoint from "
        f"training, {MAX_STEPS}-step limit, eval's defaults (DDPM 4, the policy's 4 actions a chunk); 95% "
        "Wilson intervals. The policies listed were trained and scored in this run.",
        "",
        "| held frames | frames trained on | success_once | success_at_end | training | evaluation |",
        "|---|---|---|---|---|---|",
    ]
    for hold, rep in rows:
        frames = json.loads((datasets[hold] / "manifest.json").read_text())["results"]["frames"]
        lines.append(
            f"| {hold} | {frames} | {pct(rep['success_once'])} | {pct(rep['success_at_end'])} | "
            f"{rep['train_seconds'] / 60:.1f} min | {rep['seconds']:.0f} s |"
        )
    write_result("hold", lines)


if __name__ == "__main__":
    main()
