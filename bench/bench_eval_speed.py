"""Evaluation speed, in one run: ``demokit eval`` of the cpu-preset PushCube policy with K envs in lockstep
and DDPM strided to 8 steps (the defaults), against the evaluation before batching (one env, batch-1 inference, DDPM 100 steps: the code of
commit 108faf6, run from a git worktree of it) on the same policy, seeds and step limit.

The old path takes about 4.6 s an episode, so it runs OLD_EPISODES episodes and its time is scaled per
episode; every new row runs the full 100. Whole-process wall time (start-up included).

    .venv/bin/python bench/bench_eval_speed.py --policy RUN [--old-tree DIR]   # DIR: git worktree add DIR 108faf6
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from results_md import write_result

ROOT = Path(__file__).resolve().parents[1]
EPISODES, OLD_EPISODES, MAX_STEPS = 100, 20, 100
ROWS = [(1, "ddpm", 8), (4, "ddpm", 8), (8, "ddpm", 8), (16, "ddpm", 8), (8, "ddpm", 16)]


def _eval(args: list[str], out: Path, tree: str | None = None) -> tuple[float, dict]:
    """``demokit eval`` of this checkout, or of ``tree`` (run from it: ``-m`` puts the cwd first on sys.path)."""
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    if tree:
        env["PYTHONPATH"] = tree
    cmd = [sys.executable, "-m", "demokit", "eval", *args, "--out", str(out)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, cwd=tree or ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0, json.loads(out.read_text())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--policy", required=True)
    ap.add_argument("--old-tree", help="a git worktree of 108faf6 (the evaluation before batching)")
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-eval-"))
    base = ["--policy", str(Path(a.policy).resolve()), "--env", "PushCube-v1", "--max-episode-steps", str(MAX_STEPS)]
    rows = []
    if a.old_tree:
        wall, rep = _eval([*base, "--episodes", str(OLD_EPISODES)], tmp / "old.json", a.old_tree)
        assert "sampler" not in rep, "the old tree's code did not run"
        rows.append(("before: 1 env, batch 1, DDPM 100 (108faf6)", wall / OLD_EPISODES * EPISODES, rep, True))
        print(rows[-1][:2], flush=True)
    for k, sampler, steps in ROWS:
        args = [*base, "--episodes", str(EPISODES), "--envs", str(k), "--sampler", sampler]
        wall, rep = _eval([*args, "--inference-steps", str(steps)], tmp / f"k{k}{sampler}{steps}.json")
        rows.append((f"--envs {k}, {sampler.upper()} {steps}", wall, rep, False))
        print(rows[-1][:2], flush=True)
    ref = rows[0][1]
    lines = [
        "# Evaluation speed",
        "",
        f"{EPISODES} episodes of the cpu-preset PushCube policy, {MAX_STEPS}-step limit, same seeds; whole "
        "process, one after another on this machine. The old path ran "
        f"{OLD_EPISODES} episodes, scaled to {EPISODES}.",
        "",
        "| evaluation | wall for 100 episodes | vs. before | success_once |",
        "|---|---|---|---|",
    ]
    for name, wall, rep, scaled in rows:
        so = rep["success_once"]
        ep = f" (of {rep['episodes']})" if scaled else ""
        lines.append(f"| {name} | {wall:.0f} s | {ref / wall:.1f}x | {100 * so['rate']:.0f}%{ep} |")
    write_result("eval_speed", lines)


if __name__ == "__main__":
    main()
