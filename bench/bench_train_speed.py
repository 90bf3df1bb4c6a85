"""Training speed of the cpu preset: ``demokit train`` vs. ``lerobot-train`` run directly with the same
options, side by side in one run, and demokit's torch threads x dataloader ``num_workers`` on this machine.

Each row trains STEPS steps of the cpu preset on the 100-episode PushCube export of studies/prepare_data.sh
and times the whole process; steps/s comes from LeRobot's own per-step timing in its log (``updt_s`` +
``data_s``), so start-up is reported apart. Writes bench/results/train_speed.md.

    bash studies/prepare_data.sh && .venv/bin/python bench/bench_train_speed.py [--steps 200]
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from results_md import write_result

ROOT = Path(__file__).resolve().parents[1]
DATASET = ROOT / "studies" / "data" / "lerobot" / "PushCube-v1" / "n100-seed0"
DEMOKIT = str(Path(sys.executable).parent / "demokit")


def _demokit(out: Path, steps: int, threads: int, workers: int) -> tuple[float, Path]:
    env = {**os.environ, "DEMOKIT_TORCH_THREADS": str(threads), "HF_HUB_OFFLINE": "1"}
    cmd = [DEMOKIT, "train", "--dataset", str(DATASET), "--preset", "cpu", "--steps", str(steps)]
    cmd += ["--out", str(out), "--", f"--num_workers={workers}", f"--log_freq={steps // 4}"]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, capture_output=True)
    return time.perf_counter() - t0, out / "train.log"


def _direct(run: Path, out: Path) -> tuple[float, Path]:
    """The exact lerobot-train command of a demokit run, run by hand (torch's default threads)."""
    args = shlex.split((run / "command.txt").read_text().splitlines()[-1])[1:]
    args = [a if not a.startswith("--output_dir=") else f"--output_dir={out / 'lerobot'}" for a in args]
    out.mkdir(parents=True)
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "lerobot.scripts.lerobot_train", *args], env=env, text=True,
                       capture_output=True, check=True)  # fmt: skip
    (out / "train.log").write_text(p.stdout + p.stderr)
    return time.perf_counter() - t0, out / "train.log"


def _step_seconds(log: Path) -> float:
    """Mean seconds per step from LeRobot's log lines (updt_s + data_s of each logged window)."""
    text = log.read_text()
    upd = [float(x) for x in re.findall(r"updt_s:([0-9.]+)", text)]
    dat = [float(x) for x in re.findall(r"data_s:([0-9.]+)", text)]
    if not upd:
        return float("nan")
    return (sum(upd) + sum(dat)) / len(upd)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=200)
    steps = ap.parse_args().steps
    tmp = Path(tempfile.mkdtemp(prefix="bench-train-speed-"))
    rows = []
    for threads, workers in ((1, 0), (2, 0), (1, 1), (2, 1)):
        wall, log = _demokit(tmp / f"t{threads}w{workers}", steps, threads, workers)
        rows.append((f"demokit train, {threads} thread(s), num_workers {workers}", wall, _step_seconds(log)))
        print(rows[-1], flush=True)
    wall, log = _direct(tmp / "t2w0", tmp / "direct")
    rows.append(("lerobot-train directly (same options as the 2-thread, num_workers 0 row)", wall,
                 _step_seconds(log)))  # fmt: skip
    print(rows[-1], flush=True)
    direct = rows[-1][2]
    lines = [
        "# Training speed (cpu preset)",
        "",
        f"{steps} steps of the cpu preset (batch 64) on 100 PushCube demos, one process after another on the "
        "same machine. s/step from LeRobot's log (update + data time); wall includes start-up.",
        "",
        "| run | wall (s) | s/step | steps/s | vs. lerobot-train |",
        "|---|---|---|---|---|",
    ]
    for name, wall, sps in rows:
        lines.append(f"| {name} | {wall:.1f} | {sps:.3f} | {1 / sps:.2f} | {direct / sps:.2f}x |")
    write_result("train_speed", lines)


if __name__ == "__main__":
    main()
