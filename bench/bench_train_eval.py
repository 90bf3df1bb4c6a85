"""Train/eval overheads, side by side in one run (small: fits 2 loaded cores).

1. ``demokit train`` vs. ``lerobot-train`` run directly with the same options on the same export: demokit's
   wrapper (dataset facts, compat checks, run folder, manifest) should cost next to nothing.
2. ``demokit eval`` rollout throughput (env steps/s with the small diffusion policy in the loop, 1 and 2
   workers) vs. stepping the same env with random actions (the simulator's ceiling on this machine).

Writes bench/results/train_eval.md.
"""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
os.environ.setdefault("HF_HUB_OFFLINE", "1")

STEPS, EPISODES, MAX_STEPS = 20, 4, 50


def main() -> None:
    from conftest import PICK, write_subset

    from demokit.evaluation import EvalConfig, evaluate_policy
    from demokit.export.run import export_dataset
    from demokit.replay import ReplayOptions, replay_file
    from demokit.sim import make_env
    from demokit.training import TrainConfig, train_policy

    tmp = Path(tempfile.mkdtemp(prefix="bench-train-eval-"))
    src = write_subset(PICK, tmp / "src" / "trajectory.h5", list(range(8)))
    rep = replay_file(src, tmp / "replayed", ReplayOptions("pd_ee_delta_pos", "state"))
    export = export_dataset([rep.h5], "lerobot", tmp / "export").out

    t0 = time.perf_counter()
    r = train_policy(TrainConfig(export, tmp / "run", steps=STEPS))
    t_demokit = time.perf_counter() - t0
    lerobot_cmd = shlex.split((r.run_dir / "command.txt").read_text().splitlines()[-1])[1:]
    lerobot_cmd = [
        a if not a.startswith("--output_dir=") else f"--output_dir={tmp / 'direct'}" for a in lerobot_cmd
    ]
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "lerobot.scripts.lerobot_train", *lerobot_cmd], check=True, capture_output=True
    )
    t_direct = time.perf_counter() - t0

    env = make_env(
        "PickCube-v1", obs_mode="state", control_mode="pd_ee_delta_pos", max_episode_steps=MAX_STEPS
    )
    t0 = time.perf_counter()
    for ep in range(EPISODES):
        env.reset(seed=ep)
        for _ in range(MAX_STEPS):
            env.step(env.action_space.sample())
    t_random = time.perf_counter() - t0
    env.close()
    rates = {}
    for workers in (1, 2):
        rep_ = evaluate_policy(
            EvalConfig(
                r.run_dir, "PickCube-v1", episodes=EPISODES, max_episode_steps=MAX_STEPS, workers=workers
            )
        )
        rates[workers] = EPISODES * MAX_STEPS / rep_["seconds"]
    random_rate = EPISODES * MAX_STEPS / t_random
    versions = ", ".join(f"{n} {metadata.version(n)}" for n in ("lerobot", "torch", "mani-skill"))
    import resource

    rss_self = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    rss_child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    load = os.getloadavg()[0]
    text = f"""## Train and eval

`bench/bench_train_eval.py` ({versions}; load average {load:.1f} during the run).

| what | demokit | reference | ratio |
|---|---|---|---|
| train, {STEPS} steps, preset small, 8 PickCube episodes | `demokit train` {t_demokit:.1f} s | `lerobot-train` direct, same options {t_direct:.1f} s | {t_direct / t_demokit:.2f}x |
| eval rollouts, {EPISODES} episodes x {MAX_STEPS} steps, 1 worker | {rates[1]:.0f} steps/s (policy in the loop, incl. load) | random actions {random_rate:.0f} steps/s | {rates[1] / random_rate:.2f}x |
| eval rollouts, 2 workers | {rates[2]:.0f} steps/s | 1 worker {rates[1]:.0f} steps/s | {rates[2] / rates[1]:.2f}x |

Training time is LeRobot's own trainer both times; the difference is threads: demokit runs it with one torch CPU
thread (DEMOKIT_TORCH_THREADS), `lerobot-train` as a user would run it uses torch's default, and on 2 shared cores
the threads contend. Eval rates include loading the policy and making the env in each worker (spawned workers
import torch, LeRobot and ManiSkill each, so 2 workers pay off only for evaluations much longer than this one).

Peak RSS: {rss_self:.0f} MiB for this process (export, in-process training and evaluation), {rss_child:.0f} MiB
for the largest child (the direct `lerobot-train`, or an eval worker).
"""
    out = ROOT / "bench" / "results" / "train_eval.md"
    out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
