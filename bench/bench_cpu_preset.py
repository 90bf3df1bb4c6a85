"""The cpu preset's targets, measured: success vs. training step on 100 unseen seeds, for PushCube-v1 and
PickCube-v1 trained on 100 replayed fixture demos each (pd_ee_delta_pos, state, Pick+Push union layout and
stats), plus PushCube's success against the denoising steps of evaluation (DDPM 16/8/4/2, DDIM 4). Evaluations use
``demokit eval``'s defaults (8 envs, the policy's executed actions per chunk, DDPM strided to 4 steps).

Resumable: each training run and each evaluation is kept under --work (default studies/data/bench-cpu) and
skipped when present. Writes bench/results/cpu_preset.md, cpu_preset_curve.csv and cpu_preset_curve.png.

    bash studies/prepare_data.sh && .venv/bin/python bench/bench_cpu_preset.py [--tasks PushCube-v1,PickCube-v1]
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from results_md import write_result

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "studies" / "data" / "lerobot"
RESULTS = ROOT / "bench" / "results"
DEMOKIT = str(Path(sys.executable).parent / "demokit")
EPISODES, MAX_STEPS = 100, 100
# (task, steps, checkpoint every): the preset's default 2,000 steps, and longer runs
RUNS = [("PushCube-v1", 2000, 500), ("PickCube-v1", 4000, 1000), ("PushCube-v1", 4000, 1000)]
PRESET_NOTE = "learning rate 3e-4, 4 executed actions a chunk (commit 4b41c87, 2026-12-15)"
SAMPLERS = [("ddpm", 16), ("ddpm", 8), ("ddpm", 4), ("ddpm", 2), ("ddim", 4)]


def sh(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env={**os.environ, "HF_HUB_OFFLINE": "1"}, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def train(work: Path, task: str, steps: int = 2000, every: int = 500) -> Path:
    run = work / f"{task}-cpu-{steps}"
    if not (run / "manifest.json").is_file():
        sh([DEMOKIT, "train", "--dataset", str(DATA / task / "n100-seed0"), "--preset", "cpu",
            "--steps", str(steps), "--save-every", str(every), "--seed", "0", "--out", str(run)])  # fmt: skip
    return run


def evaluate(ckpt: Path, task: str, out: Path, sampler: str = "ddpm", steps: int = 4, envs: int = 8) -> dict:
    if not out.is_file():
        sh([DEMOKIT, "eval", "--policy", str(ckpt), "--env", task, "--episodes", str(EPISODES),
            "--max-episode-steps", str(MAX_STEPS), "--envs", str(envs), "--sampler", sampler,
            "--inference-steps", str(steps), "--out", str(out)])  # fmt: skip
    return json.loads(out.read_text())


def curve(work: Path, task: str, steps: int, every: int) -> list[dict]:
    run = train(work, task, steps, every)
    manifest = json.loads((run / "manifest.json").read_text())
    rows = []
    for ck in sorted((run / "lerobot" / "checkpoints").glob("[0-9]*")):
        first = next(st for t, st, _ in RUNS if t == task) == steps  # a task's first run: plain names
        name = f"{task}-{ck.name}" if first else f"{task}-{steps}-{ck.name}"
        rep = evaluate(ck, task, work / "evals" / f"{name}.json")
        so, se = rep["success_once"], rep["success_at_end"]
        rows.append({
            "task": task, "run_steps": steps, "step": int(ck.name), "train_seconds": manifest["results"]["seconds"],
            "success_once": so["rate"], "once_lo": so["ci95"][0], "once_hi": so["ci95"][1],
            "success_at_end": se["rate"], "end_lo": se["ci95"][0], "end_hi": se["ci95"][1],
            "eval_seconds": rep["seconds"],
        })  # fmt: skip
    return rows


def sampler_sweep(work: Path) -> list[dict]:
    run = train(work, "PushCube-v1")
    rows = []
    for sampler, steps in SAMPLERS:
        rep = evaluate(run, "PushCube-v1", work / "evals" / f"push-final-{sampler}{steps}.json", sampler, steps)
        rows.append({"sampler": sampler, "steps": steps, **{k: rep[k] for k in ("success_once", "success_at_end")},
                     "seconds": rep["seconds"]})  # fmt: skip
    return rows


def pct(r: dict) -> str:
    return f"{100 * r['rate']:.0f}% [{100 * r['ci95'][0]:.0f}, {100 * r['ci95'][1]:.0f}]"


def report(curves: list[dict], sweep: list[dict]) -> None:
    RESULTS.mkdir(exist_ok=True)
    with (RESULTS / "cpu_preset_curve.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(curves[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(curves)
    _plot(curves, RESULTS / "cpu_preset_curve.png")
    lines = ["# cpu preset: success vs. training step", "",
             f"100 replayed fixture demos per task, union layout and stats; {EPISODES} evaluation seeds "
             f"disjoint from training, {MAX_STEPS}-step limit, DDPM strided to 4 steps, the policy's 4 actions a chunk, "
             f"8 envs; 95% Wilson intervals. Preset: {PRESET_NOTE}.", "",
             "| task | run | step | training wall (whole run) | success_once | success_at_end |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for r in curves:
        lines.append(
            f"| {r['task']} | {r['run_steps']} steps | {r['step']} | {r['train_seconds'] / 60:.1f} min | "
            f"{100 * r['success_once']:.0f}% "
            f"[{100 * r['once_lo']:.0f}, {100 * r['once_hi']:.0f}] | {100 * r['success_at_end']:.0f}% "
            f"[{100 * r['end_lo']:.0f}, {100 * r['end_hi']:.0f}] |"
        )
    if sweep:
        lines += ["", "## Denoising steps at evaluation (PushCube-v1, final checkpoint, same 100 seeds)", "",
                  "| sampler | steps | success_once | success_at_end | eval wall |", "|---|---|---|---|---|"]  # fmt: skip
        for r in sweep:
            lines.append(f"| {r['sampler'].upper()} | {r['steps']} | {pct(r['success_once'])} | "
                         f"{pct(r['success_at_end'])} | {r['seconds']:.0f} s |")  # fmt: skip
    write_result("cpu_preset", lines)


def _plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for task, steps in dict.fromkeys((r["task"], r["run_steps"]) for r in rows):
        rs = [r for r in rows if (r["task"], r["run_steps"]) == (task, steps)]
        task = f"{task} ({steps} steps)"
        x = [r["step"] for r in rs]
        ax.plot(x, [r["success_once"] for r in rs], marker="o", label=f"{task} success_once")
        ax.fill_between(x, [r["once_lo"] for r in rs], [r["once_hi"] for r in rs], alpha=0.15)
        ax.plot(x, [r["success_at_end"] for r in rs], ls="--", marker=".", label=f"{task} success_at_end")
    # the peer, as issue 13 reports it: ManiSkill's diffusion-policy baseline on the same 100 PushCube demos,
    # same CPU, batch 64 (20 and 40 episodes, 100-step limit); 92-95% at 2,000 shown at its middle
    ax.plot([1000, 2000], [0.70, 0.935], "k*", markersize=11, label="ManiSkill DP baseline, PushCube (reported)")
    ax.set(xlabel="training step", ylabel="success (100 unseen seeds)", ylim=(0, 1.02),
           title="demokit cpu preset (LeRobot diffusion + EMA), 2-core CPU")  # fmt: skip
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", default="PushCube-v1,PickCube-v1", help="runs of these tasks (of RUNS)")
    ap.add_argument("--work", type=Path, default=ROOT / "studies" / "data" / "bench-cpu-s7")
    ap.add_argument("--no-sweep", action="store_true")
    ap.add_argument("--runs", default="", help="only these runs of RUNS, as TASK:STEPS[,TASK:STEPS]")
    a = ap.parse_args()
    (a.work / "evals").mkdir(parents=True, exist_ok=True)
    tasks = a.tasks.split(",")
    runs = [r for r in RUNS if r[0] in tasks and (not a.runs or f"{r[0]}:{r[1]}" in a.runs.split(","))]
    curves = [r for task, steps, every in runs for r in curve(a.work, task, steps, every)]
    sweep = [] if a.no_sweep or "PushCube-v1" not in a.tasks else sampler_sweep(a.work)
    report(curves, sweep)


if __name__ == "__main__":
    main()
