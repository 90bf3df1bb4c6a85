"""The evaluation's floor, measured on this machine in one run (issue 28): for one policy, N episodes and each
K of ``--envs``,

- the simulator alone: the same seeds and steps through the same warm env pool, with zero actions;
- the policy alone: the same batched predictions (the rollout's own calls: resets, group turns, observations)
  replayed on the loaded policy, no simulator running;
- the full evaluation: cold (``demokit eval`` as a new process, its wall time) and warm (a ``WarmEvaluator``
  that has scored it once: fresh envs, the checkpoint's weights loaded), with per-seed results compared;
- start-up: cold, in a new process (env pool start to ready, forked as ``demokit eval`` and the study's eval
  child fork it; torch and LeRobot imports; the policy built and loaded), and warm (the envs rebuilt while
  the weights load).

Ratio: the warm evaluation's episodes (its time less its start-up) over max(sim, policy).

    .venv/bin/python bench/bench_eval_floor.py --policy RUN [--env ENV] [--episodes 100] [--envs 2 4 8]
    .venv/bin/python bench/bench_eval_floor.py --train EXPORT ...   # trains a cpu-preset policy on EXPORT first

Writes bench/results/eval_floor.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from results_md import write_result

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("HF_HUB_OFFLINE", "1")


def _args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--policy", help="a trained run folder or checkpoint")
    src.add_argument(
        "--train", metavar="EXPORT", help="train a cpu-preset policy on this LeRobot export first"
    )
    ap.add_argument("--train-steps", type=int, help="with --train: steps (default: the preset's)")
    ap.add_argument("--env", help="env id (default: the policy's training task)")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--envs", type=int, nargs="+", default=[8], help="K values to compare")
    ap.add_argument("--max-episode-steps", type=int, help="default: the evaluation's own (longest demo)")
    ap.add_argument("--startup-probe", type=int, metavar="K", help=argparse.SUPPRESS)  # internal
    return ap.parse_args(argv)


def _train(export: str, steps: int | None) -> Path:
    from demokit.training import TrainConfig, train_policy

    out = Path(tempfile.mkdtemp(prefix="bench-eval-floor-")) / "run"
    print(f"training a cpu-preset policy on {export} in {out}", flush=True)
    return train_policy(TrainConfig(Path(export), out, preset="cpu", steps=steps)).run_dir


def _config(a: argparse.Namespace, k: int):
    from demokit.evaluation import EvalConfig

    return EvalConfig(
        Path(a.policy), a.env, episodes=a.episodes, envs=k, max_episode_steps=a.max_episode_steps
    )


def startup_probe(a: argparse.Namespace) -> None:
    """In a new process: the env pool started to ready, then the policy's imports and its load (apart)."""
    t0 = time.perf_counter()
    from demokit.evaluation.envpool import EnvSpec, LockstepEnvs
    from demokit.evaluation.evaluate import eval_plan
    from demokit.pool import allow_fork
    from demokit.training.checkpoint import resolve_checkpoint

    allow_fork()  # as `demokit eval` and the study's eval child do
    ckpt = resolve_checkpoint(Path(a.policy))
    plan = eval_plan(ckpt, _config(a, a.startup_probe))
    t1 = time.perf_counter()
    pool = LockstepEnvs(EnvSpec(a.env, plan["control_mode"], plan["max_steps"]), a.startup_probe)
    _ = pool.action_dim
    t2 = time.perf_counter()
    pool.close()
    t3 = time.perf_counter()
    import lerobot.policies.factory  # noqa: F401
    import torch  # noqa: F401

    from demokit.evaluation.policy import LoadedPolicy

    t4 = time.perf_counter()
    LoadedPolicy(ckpt.pretrained)
    t5 = time.perf_counter()
    out = {"plan": t1 - t0, "pool_start": t2 - t1, "imports": t4 - t3, "policy_load": t5 - t4}
    print(json.dumps(out))


def _cold_startup(a: argparse.Namespace, k: int) -> dict[str, float]:
    cmd = [sys.executable, __file__, "--policy", a.policy, "--env", a.env, "--episodes", str(a.episodes)]
    cmd += ["--startup-probe", str(k)]
    if a.max_episode_steps:
        cmd += ["--max-episode-steps", str(a.max_episode_steps)]
    p = subprocess.run(cmd, check=True, capture_output=True, text=True, env=_env(), cwd=ROOT)
    return json.loads(p.stdout.strip().splitlines()[-1])


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}


def _cold_eval(a: argparse.Namespace, k: int, out: Path) -> tuple[float, dict]:
    """``demokit eval`` as a new process: its wall time and its report."""
    cmd = [sys.executable, "-m", "demokit", "eval", "--policy", a.policy, "--env", a.env]
    cmd += ["--episodes", str(a.episodes), "--envs", str(k), "--out", str(out), "--force"]
    if a.max_episode_steps:
        cmd += ["--max-episode-steps", str(a.max_episode_steps)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env=_env(), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    return time.perf_counter() - t0, json.loads(out.read_text())


class _Calls:
    """A policy's rollout calls, logged (``record``) or answered with zero actions (``zeros``); the rest
    (configuration, sizes) is the policy's own."""

    def __init__(self, policy, zeros: bool):
        self._policy, self._zeros, self.log = policy, zeros, []

    def __getattr__(self, name):
        return getattr(self._policy, name)

    def reset(self, seeds=None):
        self.log.append(("reset", list(seeds or [])))
        self._policy.reset(seeds)

    def state(self):
        self.log.append(("state", None))
        return self._policy.state()

    def set_state(self, state):
        self.log.append(("set_state", state))
        self._policy.set_state(state)

    def act(self, groups):
        import numpy as np

        if self._zeros:
            return np.zeros((len(next(iter(groups.values()))), self._policy.action_dim), dtype=np.float32)
        action = self._policy.act(groups)
        self.log.append(("act", (groups, action)))
        return action


def _evaluator():
    from demokit.evaluation.warm import WarmEvaluator

    class BenchEvaluator(WarmEvaluator):
        zeros: bool | None = None  # None: the policy itself; False: its calls logged; True: zero actions
        calls: _Calls | None = None

        def policy(self, spec):
            policy = super().policy(spec)
            if self.zeros is None:
                return policy
            self.calls = _Calls(policy, self.zeros)
            return self.calls

    return BenchEvaluator()


def replay(policy, log: list) -> tuple[float, bool]:
    """The logged calls again on ``policy``, one torch thread as in a rollout: seconds, and whether every
    action came out as in the rollout."""
    import numpy as np
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    states, idx, same = [], {}, True
    t0 = time.perf_counter()
    try:
        for kind, arg in log:
            if kind == "reset":
                policy.reset(arg)
            elif kind == "state":
                states.append(policy.state())
            elif kind == "set_state":
                policy.set_state(states[idx.setdefault(id(arg), len(idx))])
            else:
                same &= bool(np.array_equal(policy.act(arg[0]), arg[1]))
    finally:
        torch.set_num_threads(threads)
    return time.perf_counter() - t0, same


def measure(a: argparse.Namespace, k: int, tmp: Path) -> dict:
    """Every figure for one K."""
    row: dict = {"k": k, "cold_startup": _cold_startup(a, k)}
    row["cold_wall"], cold = _cold_eval(a, k, tmp / f"cold-{k}.json")
    ev = _evaluator()
    try:
        ev.evaluate(_config(a, k))  # the first (cold) evaluation in this process
        row["first_startup"] = dict(ev.startup)
        ev.zeros = False
        warm = ev.evaluate(_config(a, k))
        row["warm"], row["warm_startup"] = warm["seconds"], dict(ev.startup)
        row["same_per_seed"] = warm["per_seed"] == cold["per_seed"]
        row["success_once"] = warm["success_once"]["rate"]
        log, policy = ev.calls.log, ev.calls._policy
        row["predictions"] = sum(kind == "act" for kind, _ in log)
        ev.zeros = True
        sim = ev.evaluate(_config(a, k))
        row["sim"] = sim["seconds"] - ev.startup["envs_ready"]
        row["policy"], row["replay_same"] = replay(policy, log)
        row["pool_starts"] = ev.counts["pool_starts"]
    finally:
        ev.close()
    row["warm_episodes"] = row["warm"] - row["warm_startup"]["envs_ready"]
    row["ratio"] = row["warm_episodes"] / max(row["sim"], row["policy"])
    print(json.dumps(row), flush=True)
    return row


def _machine() -> str:
    model = next(
        (
            ln.split(":", 1)[1].strip()
            for ln in Path("/proc/cpuinfo").read_text().splitlines()
            if "model name" in ln
        ),
        platform.processor() or "unknown CPU",
    )
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    return f"{model}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the end, commit {commit.stdout.strip()}"


def page(a: argparse.Namespace, rows: list[dict]) -> list[str]:
    lines = [
        "# Evaluation floor",
        "",
        f"`bench/bench_eval_floor.py`: {a.episodes} episodes of {a.policy} on {a.env}, one run on {_machine()}.",
        "Seconds. Start-up cold: a new process (env pool forked to ready; torch and LeRobot imports; the "
        "policy built and loaded). Warm: a WarmEvaluator's next checkpoint (envs rebuilt while the weights "
        "load). Sim: zero actions through the same pool; policy: the rollout's predictions replayed.",
        "",
        "| K | cold start-up: pool / imports / policy | cold `demokit eval` wall | warm start-up (weights) "
        "| warm episodes | sim | policy (predictions) | warm / max(sim, policy) | same per-seed as cold |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        c, w = r["cold_startup"], r["warm_startup"]
        lines.append(
            f"| {r['k']} | {c['pool_start']:.1f} / {c['imports']:.1f} / {c['policy_load']:.1f} | "
            f"{r['cold_wall']:.1f} | {w['envs_ready']:.2f} ({w['policy_load']:.2f}) | {r['warm_episodes']:.1f} | "
            f"{r['sim']:.1f} | {r['policy']:.1f} ({r['predictions']}) | {r['ratio']:.2f}x | "
            f"{'yes' if r['same_per_seed'] else 'NO'} |"
        )
    best = min(rows, key=lambda r: r["warm"])
    lines += ["", f"Fastest warm evaluation: K = {best['k']} ({best['warm']:.1f} s with start-up)."]
    if not all(r["replay_same"] for r in rows):
        lines.append("The replayed predictions did NOT reproduce the rollout's actions.")
    return lines


def main(argv: list[str] | None = None) -> None:
    a = _args(argv)
    if a.train:
        a.policy = str(_train(a.train, a.train_steps))
    a.policy = str(Path(a.policy).resolve())
    if a.env is None:
        from demokit.training.checkpoint import resolve_checkpoint

        ck = resolve_checkpoint(Path(a.policy))  # the task it trained on (a padded layout names several)
        trained = (ck.manifest.parameters.get("env_ids") if ck.manifest else None) or ck.layout.env_ids
        a.env = trained[0]
    if a.startup_probe:
        startup_probe(a)
        return
    from demokit.pool import allow_fork

    allow_fork()  # this process builds no simulator: its pools fork, as the study's eval child's do
    tmp = Path(tempfile.mkdtemp(prefix="bench-eval-floor-"))
    rows = [measure(a, k, tmp) for k in a.envs]
    write_result("eval_floor", page(a, rows))


if __name__ == "__main__":
    main()
