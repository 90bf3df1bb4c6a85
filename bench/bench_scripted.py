"""Scripted demos that teach: generate 100 scripted demos per task, train the cpu preset on them, evaluate.

For each task and expert profile (``scripted``, the default smooth profile, and ``scripted:fast``, the old
saturated one, as the "before"): ``demokit generate -n 100`` (pd_ee_delta_pos, state, 2 workers, seeds from
10000), ``demokit export --format lerobot`` (own statistics), ``demokit train --preset cpu --steps S`` (seed 0)
and ``demokit eval --episodes 100 --max-episode-steps 100`` (the default sampler: DDPM 4, 8 envs, seeds from
1,000,000, unseen in training). The demos' own figures are read from the generated file: episode lengths, the
largest arm action, the share of arm action entries beyond 0.35 and the largest step-to-step change.

Resumable: each step's output is kept under --work (default studies/data/bench-scripted) and skipped when
present. Writes bench/results/scripted.md.

    .venv/bin/python bench/bench_scripted.py [--tasks PickCube-v1,...] [--profiles smooth,fast]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from results_md import write_result

ROOT = Path(__file__).resolve().parents[1]
DEMOKIT = str(Path(sys.executable).parent / "demokit")
DATE = "2026-12-22"
N_DEMOS, EPISODES, MAX_STEPS = 100, 100, 100
TRAIN_STEPS = {"PickCube-v1": 4000, "PushCube-v1": 2000, "PullCube-v1": 2000, "StackCube-v1": 4000}
PROFILES = {"smooth": "scripted", "fast": "scripted:fast"}
BOUND = 0.35  # the recorded motion-planning demos' arm actions stay within about +-0.35
NOTES = [
    "",
    'The fast profile\'s figures from before (BENCHMARKS.md, "Main job", 2026-12-15, commit 3476e31: 100 of 110 '
    "fast demos, the preset before commit 4b41c87's lr 3e-4 and 4 actions a chunk, 2,000 steps, 50 seeds, DDPM 8): "
    "PushCube-v1 96% [87, 99] success_once, 62% [48, 74] at end; PickCube-v1 8% [3, 19], 0% [0, 7]. No "
    'training on PullCube-v1 or StackCube-v1 scripted demos was measured before. A row "not trained in this '
    "run\" has its demos' figures only.",
]


def sh(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1"}
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


# fmt: off
def _steps(task: str, profile: str, folder: Path) -> list[tuple[str, Path, list[str]]]:
    """(name, the output that marks it done, command) of each step of one (task, profile)."""
    steps = TRAIN_STEPS[task]
    gen, lerobot, train = folder / "demos", folder / "lerobot", folder / f"train-{steps}"
    return [
        ("generate", gen / "manifest.json", [
            DEMOKIT, "generate", "--env", task, "--expert", PROFILES[profile], "--n", str(N_DEMOS),
            "--control-mode", "pd_ee_delta_pos", "--obs-mode", "state", "--workers", "2", "--out", str(gen)]),
        ("export", lerobot / "meta" / "info.json", [
            DEMOKIT, "export", str(gen / "trajectory.h5"), "--format", "lerobot", "--out", str(lerobot)]),
        ("train", train / "manifest.json", [
            DEMOKIT, "train", "--dataset", str(lerobot), "--preset", "cpu", "--steps", str(steps),
            "--seed", "0", "--out", str(train)]),
        ("eval", folder / "eval.json", [
            DEMOKIT, "eval", "--policy", str(train), "--env", task, "--episodes", str(EPISODES),
            "--max-episode-steps", str(MAX_STEPS), "--out", str(folder / "eval.json")]),
    ]
# fmt: on


def run(work: Path, task: str, profile: str, demos_only: bool = False) -> dict:
    """Generate, export, train and evaluate one (task, profile); each step skipped when its output exists.
    ``demos_only``: generate and export only (a training or evaluation already there is still reported)."""
    folder = work / f"{task}-{profile}"
    folder.mkdir(parents=True, exist_ok=True)
    tfile = folder / "times.json"
    times = json.loads(tfile.read_text()) if tfile.is_file() else {}
    steps = _steps(task, profile, folder)
    for name, done, cmd in steps[:2] if demos_only else steps:
        if not done.exists():
            times[name] = sh(cmd)
    tfile.write_text(json.dumps(times, indent=1))
    gen, train, ev = steps[0][1], steps[2][1], steps[3][1]
    row = {
        "task": task,
        "profile": profile,
        "steps": TRAIN_STEPS[task],
        "times": times,
        "gen_success": json.loads(gen.read_text())["results"]["success_rate"],
        "eval": json.loads(ev.read_text()) if ev.is_file() else None,
        **demo_stats(gen.parent / "trajectory.h5"),
    }
    if train.is_file():
        row["train_s"] = json.loads(train.read_text())["results"].get("seconds")
    return row


def demo_stats(h5_path: Path) -> dict:
    """Lengths, the largest arm action, the share beyond BOUND and the largest step-to-step change."""
    import h5py
    import numpy as np

    lengths, peak, beyond, jump = [], [], [], []
    with h5py.File(h5_path) as f:
        for key in f:
            arm = f[key]["actions"][()][:, :3]
            lengths.append(len(arm))
            peak.append(float(np.abs(arm).max()))
            beyond.append(float((np.abs(arm) > BOUND + 1e-6).mean()))
            jump.append(float(np.abs(np.diff(arm, axis=0)).max()) if len(arm) > 1 else 0.0)
    return {"len_mean": float(np.mean(lengths)), "len_min": min(lengths), "len_max": max(lengths),
            "peak": max(peak), "beyond": float(np.mean(beyond)), "jump": max(jump)}  # fmt: skip


def pct(r: dict) -> str:
    return f"{100 * r['rate']:.0f}% [{100 * r['ci95'][0]:.0f}, {100 * r['ci95'][1]:.0f}]"


def machine() -> str:
    model = next((ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text().splitlines()
                  if ln.startswith("model name")), "unknown CPU")  # fmt: skip
    return f"{model}, {os.cpu_count()} cores"


def commit() -> str:
    out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    return out.stdout.strip() or "unknown"


def report(rows: list[dict]) -> None:
    lines = [
        "# Scripted demos that teach: the smooth scripted experts against the fast ones", "",
        f"Measured {DATE} by `bench/bench_scripted.py` at commit {commit()} on {machine()} (other jobs "
        f"shared the cores: 1-min load average {os.getloadavg()[0]:.1f} when written). Per task and profile: "
        f"{N_DEMOS} `demokit generate` demos (pd_ee_delta_pos, state, seeds from 10000), a LeRobot export with "
        "its own statistics, `demokit train --preset cpu` (seed 0), `demokit eval --episodes 100 "
        f"--max-episode-steps {MAX_STEPS}` (DDPM 4, 8 envs, seeds from 1,000,000); 95% Wilson intervals. "
        "`scripted` is the smooth default, `scripted:fast` the old saturated profile.", "",
        "| task | expert | demos: generation success, length mean (min-max) | max abs arm action, share > 0.35,"
        " max step change | training | success_once | success_at_end | eval wall |",
        "|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for r in rows:
        ev = r["eval"]
        trained = (
            f"{r['steps']:,} steps, {(r.get('train_s') or r['times'].get('train', 0)) / 60:.1f} min | "
            f"{pct(ev['success_once'])} | {pct(ev['success_at_end'])} | {ev.get('seconds', 0):.0f} s"
            if ev
            else "not trained in this run | - | - | -"
        )
        lines.append(
            f"| {r['task']} | `{PROFILES[r['profile']]}` | {100 * r['gen_success']:.0f}%, {r['len_mean']:.1f} "
            f"({r['len_min']}-{r['len_max']}) | {r['peak']:.2f}, {100 * r['beyond']:.1f}%, {r['jump']:.2f} | "
            f"{trained} |"
        )
    lines += NOTES
    write_result("scripted", lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default=",".join(TRAIN_STEPS))
    ap.add_argument("--profiles", default="smooth,fast")
    ap.add_argument("--work", type=Path, default=ROOT / "studies" / "data" / "bench-scripted")
    ap.add_argument("--demos-only", action="store_true", help="generate and export only; report what exists")
    args = ap.parse_args()
    rows = []
    for task in args.tasks.split(","):
        for profile in args.profiles.split(","):
            rows.append(run(args.work, task, profile, args.demos_only))
            print(json.dumps({k: v for k, v in rows[-1].items() if k != "eval"}), flush=True)
    report(rows)


if __name__ == "__main__":
    main()
