"""PPO expert benchmark: train a PushCube-v1 expert on this CPU machine and evaluate it over 100 seeds.

    .venv/bin/python bench/bench_ppo.py --out /work/team/ppo/pushcube [--timesteps 1000000]
    .venv/bin/python bench/bench_ppo.py --evaluate /work/team/ppo/pushcube      # re-score a finished expert

Side by side in one run it also measures the raw simulator rate (one CPU env, random actions, in this process),
the ceiling a user gets from ManiSkill alone, so the training rate is reported as a ratio to it. Versions are
printed. Keep --n-envs at 2 on this 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def sim_rate(env_id: str, control_mode: str, steps: int = 1000) -> float:
    """Env steps/s of one bare CPU env (state obs, normalized dense reward) with random actions."""
    from demokit.experts.ppo_env import make_cpu_env
    from demokit.layout import layout_for

    env = make_cpu_env(env_id, layout_for([env_id], "tail"), control_mode)
    env.reset(seed=0)
    env.action_space.seed(0)
    t = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    rate = steps / (time.perf_counter() - t)
    env.close()
    return rate


def evaluate(folder: Path, n: int) -> dict:
    from demokit.experts.ppo import _summarize, evaluate_policy, load_model, read_expert_folder
    from demokit.seeds import eval_seeds

    model_path, layout, manifest = read_expert_folder(folder)
    p = manifest["parameters"]
    seeds = eval_seeds(n, manifest["seeds"]["train_reset_seeds"])
    rows = evaluate_policy(load_model(model_path), p["env_id"], layout, p["control_mode"], seeds)
    return {**_summarize(rows), "episodes": len(rows), "first_seed": seeds[0]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="PushCube-v1")
    ap.add_argument("--control-mode", default="pd_ee_delta_pos")
    ap.add_argument("--timesteps", type=int, default=1_000_000)
    ap.add_argument("--n-envs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, help="expert folder to train into")
    ap.add_argument("--evaluate", type=Path, help="only evaluate this expert folder")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--force", action="store_true")
    args = ap.parse_args()

    from demokit.manifest import stack_versions

    print("versions:", json.dumps(stack_versions()))
    rate = sim_rate(args.env, args.control_mode)
    print(f"bare ManiSkill CPU env ({args.env}, {args.control_mode}, 1 process): {rate:.0f} steps/s")
    if args.evaluate:
        print(json.dumps(evaluate(args.evaluate, args.episodes), indent=2))
        return
    if args.out is None:
        ap.error("--out or --evaluate is required")
    from demokit.experts.ppo import train_ppo

    res = train_ppo(
        args.env,
        args.out,
        timesteps=args.timesteps,
        control_mode=args.control_mode,
        seed=args.seed,
        n_envs=args.n_envs,
        final_eval_episodes=args.episodes,
        force=args.force,
        log=print,
    )
    res["bare_env_steps_per_s"] = round(rate, 1)
    res["training_rate_vs_bare_env"] = round(res["env_steps_per_s"] / rate, 2)
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
