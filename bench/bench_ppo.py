"""PPO expert benchmark: train a PushCube-v1 expert on this CPU machine and evaluate it over 100 seeds.

    .venv/bin/python bench/bench_ppo.py --out /work/team/ppo/pushcube [--timesteps 1000000]
    .venv/bin/python bench/bench_ppo.py --evaluate /work/team/ppo/pushcube      # re-score a finished expert
    .venv/bin/python bench/bench_ppo.py --evaluate SNAPSHOT.zip --control-mode pd_joint_delta_pos  # a snapshot
    .venv/bin/python bench/bench_ppo.py --report /work/team/ppo/pushcube [--log run.log]
        # write bench/results/ppo.md, ppo_pushcube_curve.{png,csv} from a finished expert folder
        # (or, while it still runs, from the "[ppo] ..." lines of its log)

Side by side in one run it also measures the raw simulator rate (one CPU env, random actions, in this process),
the ceiling a user gets from ManiSkill alone, so the training rate is reported as a ratio to it. Versions are
printed. Keep --n-envs at 2 on this 2-core machine.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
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


def evaluate(path: Path, n: int, env_id: str, control_mode: str, train_seeds: list[int]) -> dict:
    """Success over ``n`` evaluation seeds of an expert folder, or of a bare snapshot zip (``--snapshot``)."""
    from demokit.experts.ppo import evaluate_policy, load_model, read_expert_folder, summarize_rows
    from demokit.experts.ppo_env import make_cpu_env
    from demokit.layout import layout_for
    from demokit.seeds import eval_seeds

    if path.suffix == ".zip" and not (path.parent / "manifest.json").is_file():
        model_path, layout, max_steps = path, layout_for([env_id], "tail"), None
    else:
        model_path, layout, manifest = read_expert_folder(path)
        env_id, control_mode = manifest["parameters"]["env_id"], manifest["parameters"]["control_mode"]
        train_seeds = manifest["seeds"]["train_reset_seeds"]
        max_steps = manifest["parameters"].get("max_episode_steps")
    seeds = eval_seeds(n, train_seeds)
    import torch

    torch.set_num_threads(1)  # a 256x256 MLP per step: extra threads only spin on a shared machine
    t = time.time()
    env = make_cpu_env(env_id, layout, control_mode, max_steps)
    try:
        rows = evaluate_policy(load_model(model_path), env, seeds)
    finally:
        env.close()
    return {
        **summarize_rows(rows),
        "episodes": len(rows),
        "seeds": f"{seeds[0]}..{seeds[-1]}",
        "env_id": env_id,
        "control_mode": control_mode,
        "checkpoint": str(model_path),
        "eval_wall_s": round(time.time() - t, 1),
    }


RESULTS = Path(__file__).resolve().parent / "results"
_LOG_LINE = re.compile(
    r"\[ppo\] (\d+) steps\s+(\d+)s\s+train return (\S+)\s+eval return (\S+)\s+success (\d+)% \(at end (\d+)%\)"
)


NOTES = [
    "- Start: the probe's PPO settings (n_steps 1024/env, batch 512, 8 epochs, gamma 0.8, GAE 0.9, lr 3e-4, "
    "target_kl 0.1), MLP 256x256 tanh for actor and critic.",
    "- Changed: log_std_init -0.5 (ManiSkill's PPO baseline; SB3's 0.0 saturates the [-1, 1] delta actions) and "
    "terminations ignored during training (episodes run to the 50-step limit; the normalized dense reward is "
    "maximal (1) while the task is solved, so staying solved is what pays; success = solved at any step, "
    "success_at_end also reported).",
    "- Control mode: pd_joint_delta_pos for the long run. Measured here (one process, loaded machine): "
    "5.8 ms CPU per env step in pd_ee_delta_pos (its IK/pose maths dominate) vs 2.3 ms in pd_joint_delta_pos, "
    "so 2.5x more samples per CPU second; ManiSkill's own PPO baseline uses pd_joint_delta_pos for PushCube. "
    "A first pd_ee_delta_pos run was stopped after ~25 min (~60k steps) for this reason.",
    "- `--keep best` (the default): the expert folder holds the weights of the best curve point (highest "
    "success on the 20 curve seeds, then return), and the final evaluation over 100 other seeds is of those.",
]
BENCH_FILE = "bench.json"  # written beside the expert by this script: bare-env rate, peak memory, load


def curve_from_log(log: Path) -> list[dict]:
    """Curve rows from the progress lines `demokit expert train` logs at every curve point."""
    rows = []
    for m in _LOG_LINE.finditer(log.read_text(errors="replace")):
        t, wall, tr, er, s, se = m.groups()
        rows.append(
            {
                "timesteps": int(t),
                "wall_s": float(wall),
                "train_return": float(tr),
                "eval_return": float(er),
                "eval_success": int(s) / 100,
                "eval_success_at_end": int(se) / 100,
            }
        )
    return rows


def report(folder: Path, log: Path | None) -> Path:
    """bench/results/ppo.md and the curve (PNG, CSV) for one expert run, finished or in progress."""
    from demokit.experts.ppo import CURVE_CSV, write_curve
    from demokit.names import MANIFEST_FILE

    RESULTS.mkdir(parents=True, exist_ok=True)
    manifest = (
        json.loads((folder / MANIFEST_FILE).read_text()) if (folder / MANIFEST_FILE).is_file() else None
    )
    if manifest is not None:
        with open(folder / CURVE_CSV) as f:
            rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]
    elif log is not None:
        rows = curve_from_log(log)
    else:
        raise SystemExit(f"{folder} is not finished (no manifest): pass --log with its training log")
    for r in rows:
        r["timesteps"] = int(r["timesteps"])
    env = manifest["parameters"]["env_id"] if manifest else "PushCube-v1"
    stem = "ppo_" + env.split("-")[0].lower() + "_curve"
    write_curve(rows, RESULTS / f"{stem}.csv", RESULTS / f"{stem}.png", f"PPO {env} (2 CPU envs)")
    lines = [f"# PPO expert: {env} on this CPU machine", ""]
    if manifest:
        p, r = manifest["parameters"], manifest["results"]
        lines += [
            f"- command: `{manifest['command']}`",
            f"- control mode {p['control_mode']}, obs {p['obs_dim']}-d padded state ({p['layout']['align']} layout), "
            f"reward {p['reward_mode']}, {p['n_envs']} envs ({p['sim_backend']}), episodes of {p['max_episode_steps']} steps",
            f"- PPO: {json.dumps(p['ppo'])}",
            f"- **{r['timesteps']} timesteps in {r['train_wall_s'] / 60:.1f} min training "
            f"({r['env_steps_per_s']:.0f} env steps/s)**; wall {r['wall_s'] / 60:.1f} min with evaluation",
            f"- **final success {r['final_success']:.0%} over {r['final_eval_episodes']} evaluation seeds** "
            f"({manifest['seeds']['final_eval'][0]}..., disjoint from training), success at episode end "
            f"{r['final_success_at_end']:.0%}, mean return {r['final_return']:.2f}",
            f"- kept: the {r.get('kept', 'final')} curve point, {r.get('kept_timesteps', r['timesteps'])} timesteps",
            f"- versions: {json.dumps(manifest['versions'])}",
        ]
        bench = folder / BENCH_FILE
        if bench.is_file():
            b = json.loads(bench.read_text())
            lines += [
                f"- bare ManiSkill env, one process, random actions: {b['bare_env_steps_per_s']:.0f} steps/s; training"
                f" ran at {b['training_rate_vs_bare_env']:.2f}x that with {p['n_envs']} env processes",
                f"- peak RSS: {b['peak_rss_mib_main']} MiB (trainer process), {b['peak_rss_mib_env_worker']} MiB (an env"
                f" worker); load average at the end {b['load_average_at_end']}",
            ]
    else:
        last = rows[-1] if rows else None
        lines += [
            f"- run in progress (log {log}); last curve point: "
            + (
                f"{last['timesteps']} timesteps, {last['wall_s'] / 60:.0f} min, success {last['eval_success']:.0%} "
                "on the 20 curve seeds"
                if last
                else "none yet"
            ),
        ]
    lines += [
        "",
        f"Curve ({stem}.csv, {stem}.png): success on fixed evaluation seeds against timesteps.",
        "",
        "| timesteps | wall min | eval success | eval return |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {r['timesteps']} | {r['wall_s'] / 60:.1f} | {r['eval_success']:.0%} | {r['eval_return']:.2f} |"
        for r in rows
    ]
    lines += ["", "## Choices", "", *NOTES]
    out = RESULTS / "ppo.md"
    out.write_text("\n".join(lines) + "\n")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="PushCube-v1")
    ap.add_argument("--control-mode", default="pd_joint_delta_pos")
    ap.add_argument("--timesteps", type=int, default=1_000_000)
    ap.add_argument("--n-envs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, help="expert folder to train into")
    ap.add_argument("--evaluate", type=Path, help="only evaluate this expert folder or snapshot .zip")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--force", action="store_true")
    ap.add_argument("--report", type=Path, help="write bench/results/ppo.md for this expert folder")
    ap.add_argument("--log", type=Path, help="with --report: the training log of a run still in progress")
    args = ap.parse_args()
    if args.report:
        print(report(args.report, args.log))
        return

    from demokit.manifest import stack_versions

    print("versions:", json.dumps(stack_versions()))
    if args.evaluate:
        train_seeds = [args.seed + i for i in range(args.n_envs)]
        res = evaluate(args.evaluate, args.episodes, args.env, args.control_mode, train_seeds)
        print(json.dumps(res, indent=2))
        return
    if args.out is None:
        ap.error("--out or --evaluate is required")
    rate = sim_rate(args.env, args.control_mode)
    print(f"bare ManiSkill CPU env ({args.env}, {args.control_mode}, 1 process): {rate:.0f} steps/s")
    from demokit.experts.ppo_train import ExpertTrainConfig, train_ppo

    cfg = ExpertTrainConfig(
        args.env,
        args.out,
        timesteps=args.timesteps,
        control_mode=args.control_mode,
        seed=args.seed,
        n_envs=args.n_envs,
        final_eval_episodes=args.episodes,
        force=args.force,
    )
    res = train_ppo(cfg, log=print)
    import os
    import resource

    res["bare_env_steps_per_s"] = round(rate, 1)
    res["training_rate_vs_bare_env"] = round(res["env_steps_per_s"] / rate, 2)
    res["peak_rss_mib_main"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    res["peak_rss_mib_env_worker"] = round(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)
    res["load_average_at_end"] = round(os.getloadavg()[0], 2)
    (args.out / BENCH_FILE).write_text(json.dumps(res, indent=2) + "\n")
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
