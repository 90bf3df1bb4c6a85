"""Training speed of the cpu preset: ``demokit train`` vs. ``lerobot-train`` run directly with the same
options, side by side in one run; the in-memory training items (``--data-path memory``, the default) vs.
LeRobot's own (``--data-path lerobot``), with their per-step losses compared bit for bit; the items of one
batch timed alone; and, with ``--grid``, demokit's torch threads x dataloader ``num_workers`` on this machine.

Each run trains STEPS steps of the cpu preset on a 100-episode export (default: the PushCube export of
studies/prepare_data.sh) and times the whole process. Per step: LeRobot's own timing in its log (``updt_s`` +
``data_s``; ``data_s`` includes the policy's preprocessor) and the training loop's wall time from its progress
bar (which also counts demokit's EMA update and the final checkpoint); start-up is the rest of the wall time.
Target (issue 28): demokit train >= 2x direct lerobot-train, with identical per-step losses for 50 steps.
Writes bench/results/train_speed.md.

    bash studies/prepare_data.sh && .venv/bin/python bench/bench_train_speed.py [--steps 200] [--grid]
"""

from __future__ import annotations

import argparse
import os
import platform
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
EQUAL_STEPS = 50  # the ask: identical per-step losses for the first 50 steps


def _demokit(out: Path, dataset: Path, steps: int, threads: int | None, workers: int | None,
             data_path: str = "memory") -> tuple[float, Path]:  # fmt: skip
    """One ``demokit train`` (threads/workers None: demokit's defaults); its per-step losses go to
    ``out``.losses (DEMOKIT_STEP_LOSSES)."""
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "DEMOKIT_STEP_LOSSES": str(out.with_suffix(".losses"))}
    if threads is not None:
        env["DEMOKIT_TORCH_THREADS"] = str(threads)
    cmd = [DEMOKIT, "train", "--dataset", str(dataset), "--preset", "cpu", "--steps", str(steps)]
    cmd += ["--data-path", data_path, "--out", str(out), "--", f"--log_freq={max(1, steps // 4)}"]
    cmd += [] if workers is None else [f"--num_workers={workers}"]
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


def _timing(log: Path, steps: int) -> dict[str, float]:
    """s/step from LeRobot's log lines (updt_s + data_s of each logged window, and data_s alone) and from
    the loop's wall time (the progress bar's final elapsed time over its steps)."""
    text = log.read_text()
    upd = [float(x) for x in re.findall(r"updt_s:([0-9.]+)", text)]
    dat = [float(x) for x in re.findall(r"data_s:([0-9.]+)", text)]
    bars = re.findall(rf"{steps}/{steps} \[(?:(\d+):)?(\d+):(\d+)<", text)
    loop = float("nan")
    if bars:
        h, m, s = bars[-1]
        loop = (int(h or 0) * 3600 + int(m) * 60 + int(s)) / steps
    if not upd:
        return {"step": float("nan"), "data": float("nan"), "loop": loop}
    return {"step": (sum(upd) + sum(dat)) / len(upd), "data": sum(dat) / len(dat), "loop": loop}


def _losses(path: Path) -> list[float]:
    return [float(line.split()[1]) for line in path.read_text().splitlines()]


def _logged_losses(log: Path) -> list[float]:
    """The loss LeRobot logs every log_freq steps (the mean over the window, 3 decimals)."""
    return [float(x) for x in re.findall(r"\bloss:([0-9.eE+-]+)", log.read_text())]


def _window_means(losses: list[float], n: int) -> list[float]:
    return [sum(losses[i : i + n]) / n for i in range(0, len(losses) - n + 1, n)]


def _loss_lines(tmp: Path, steps: int, direct_log: Path) -> list[str]:
    """Per-step losses, memory vs. LeRobot's items (bitwise), and direct lerobot-train's logged ones."""
    mem, ler = _losses(tmp / "default.losses"), _losses(tmp / "lerobot-items.losses")
    first = next((i + 1 for i, (a, b) in enumerate(zip(mem, ler, strict=True)) if a != b), None)
    n = min(EQUAL_STEPS, steps)
    lines = [f"- Per-step losses, `--data-path memory` vs. `--data-path lerobot`: first {n} steps "
             f"{'identical' if mem[:n] == ler[:n] else 'DIFFERENT'}; all {len(mem)} steps "
             f"{'identical' if first is None else f'identical up to step {first - 1}'}."]  # fmt: skip
    logged = _logged_losses(direct_log)
    means = _window_means(mem, max(1, steps // 4))
    if logged:
        same = [f"{a:.3f}" == f"{b:.3f}" for a, b in zip(logged, means, strict=False)]
        lines.append(f"- Direct `lerobot-train`'s logged losses (window means, 3 decimals) vs. demokit's "
                     f"per-step losses averaged the same way: {sum(same)} of {len(same)} equal "
                     f"({', '.join(f'{x:.3f}' for x in logged)} vs. {', '.join(f'{x:.3f}' for x in means)}).")  # fmt: skip
    return lines


def _items_lines(dataset: Path, batch: int = 64, repeats: int = 5) -> list[str]:
    """One batch's items alone, on the windows of the cpu preset: LeRobot's __getitem__ vs. in memory."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from demokit.training.frames import FrameTable

    dt = 1 / 20
    windows = {"observation.state": [-dt, 0.0], "observation.environment_state": [-dt, 0.0],
               "action": [k * dt for k in range(-1, 15)]}  # fmt: skip
    ds = LeRobotDataset("bench/items", root=dataset, delta_timestamps=windows)
    t0 = time.perf_counter()
    table = FrameTable(ds)
    build = time.perf_counter() - t0
    idx = [int(i) for i in range(0, len(ds), max(1, len(ds) // batch))][:batch]
    timed = {}
    for name, get in (("lerobot", ds.__getitem__), ("memory", table.item)):
        t0 = time.perf_counter()
        for _ in range(repeats):
            [get(i) for i in idx]
        timed[name] = (time.perf_counter() - t0) / repeats
    return [f"- Items of one batch of {batch} (no collation), {len(ds)} frames: LeRobot's `__getitem__` "
            f"{1000 * timed['lerobot']:.1f} ms, in memory {1000 * timed['memory']:.2f} ms "
            f"(the table built once in {build:.2f} s, {table.nbytes / 2**20:.1f} MiB)."]  # fmt: skip


def _runs(tmp: Path, dataset: Path, steps: int, grid: bool) -> list[tuple[str, float, dict]]:
    rows = []
    wall, log = _demokit(tmp / "default", dataset, steps, None, None)
    rows.append(("demokit train, defaults (in-memory items)", wall, _timing(log, steps)))
    print(rows[-1], flush=True)
    wall, log = _demokit(tmp / "lerobot-items", dataset, steps, None, None, "lerobot")
    rows.append(
        ("demokit train, defaults, `--data-path lerobot` (LeRobot's items)", wall, _timing(log, steps))
    )
    print(rows[-1], flush=True)
    for threads, workers in ((1, 0), (2, 0), (1, 1), (2, 1)) if grid else ():
        wall, log = _demokit(tmp / f"t{threads}w{workers}", dataset, steps, threads, workers)
        rows.append((f"demokit train, {threads} thread(s), num_workers {workers}", wall, _timing(log, steps)))
        print(rows[-1], flush=True)
    wall, log = _direct(tmp / "default", tmp / "direct")
    rows.append(("lerobot-train directly (the defaults row's options)", wall, _timing(log, steps)))
    print(rows[-1], flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--dataset", type=Path, default=DATASET)
    ap.add_argument("--grid", action="store_true", help="also 1/2 threads x num_workers 0/1")
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-train-speed-"))
    rows = _runs(tmp, a.dataset, a.steps, a.grid)
    direct = rows[-1][2]
    ratio = direct["loop"] / rows[0][2]["loop"]
    cpu = next((ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text().splitlines()
                if ln.startswith("model name")), platform.processor())  # fmt: skip
    shown = a.dataset.relative_to(ROOT) if a.dataset.is_relative_to(ROOT) else a.dataset
    lines = [
        "# Training speed (cpu preset)", "",
        f"{a.steps} steps of the cpu preset (batch 64) on `{shown}`, "
        f"one process after another on the same machine ({cpu}, {os.cpu_count()} cores; load average "
        f"{os.getloadavg()[0]:.1f} at the end). s/step: LeRobot's log (update + data, data alone) and the "
        "training loop's wall time; wall includes start-up.", "",
        "| run | wall (s) | log s/step | data s/step | loop s/step | vs. lerobot-train (loop) |",
        "|---|---|---|---|---|---|",
    ]  # fmt: skip
    for name, wall, t in rows:
        lines.append(f"| {name} | {wall:.1f} | {t['step']:.3f} | {t['data']:.3f} | {t['loop']:.3f} | "
                     f"{direct['loop'] / t['loop']:.2f}x |")  # fmt: skip
    lines += ["", f"- Target demokit train >= 2x direct lerobot-train: {ratio:.2f}x, "
              f"{'met' if ratio >= 2 else 'not met'}."]  # fmt: skip
    lines += _loss_lines(tmp, a.steps, tmp / "direct" / "train.log")
    lines += _items_lines(a.dataset)
    write_result("train_speed", lines)


if __name__ == "__main__":
    main()
