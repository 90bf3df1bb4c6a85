from __future__ import annotations

from pathlib import Path

import click

from demokit.cli_util import (
    command_line,
    executor_option,
    executor_spec,
    force_option,
    json_option,
    on_executor,
    print_json,
    print_table,
    summary,
)
from demokit.evaluation.evaluate import DEFAULT_ENVS, DEFAULT_INFERENCE_STEPS, DEFAULT_SAMPLER


@click.command("eval")
@click.option(
    "--policy", "policy", type=click.Path(), required=True, help="Run folder or LeRobot checkpoint."
)
@click.option("--env", "env_id", required=True, help="ManiSkill env id to evaluate in.")
@click.option("--episodes", type=int, default=10, show_default=True)
@click.option("--seed", type=int, help="First eval seed (default 1000000); training seeds are skipped.")
@click.option(
    "--envs",
    type=click.IntRange(min=1),
    default=DEFAULT_ENVS,
    show_default=True,
    help="Envs stepping in lockstep (one process each); one batched policy call per step.",
)
@click.option("--workers", type=click.IntRange(min=1), hidden=True, help="Old name of --envs.")
@click.option(
    "--inference-steps",
    type=click.IntRange(min=1),
    default=DEFAULT_INFERENCE_STEPS,
    show_default=True,
    help="Denoising steps per action chunk (diffusion policies).",
)
@click.option(
    "--action-steps",
    type=click.IntRange(min=1),
    help="Actions executed from each predicted chunk before the policy predicts again (default: the "
    "policy's n_action_steps).",
)
@click.option(
    "--sampler",
    type=click.Choice(["ddpm", "ddim"]),
    default=DEFAULT_SAMPLER,
    show_default=True,
    help="The DDPM the model was trained with (strided to --inference-steps), or DDIM on its schedule.",
)
@click.option(
    "--precision",
    type=click.Choice(["float32", "float64"]),
    default="float32",
    show_default=True,
    help="Policy arithmetic; float64 makes per-seed results independent of --envs (slower policy).",
)
@click.option("--max-episode-steps", type=int, help="Default: the longest training demo.")
@click.option(
    "--record", type=click.Path(file_okay=False), help="Write the rollouts as ManiSkill demos here."
)
@click.option("--video", is_flag=True, help="Also save videos (with --record).")
@click.option("--rrd", type=click.Path(dir_okay=False), help="Write a Rerun recording of the rollouts.")
@click.option("--device", type=click.Choice(["cpu", "cuda"]), default="cpu", show_default=True)
@executor_option
@click.option("--out", type=click.Path(dir_okay=False), help="Write the report JSON here.")
@force_option
@json_option
def command(
    policy: str,
    env_id: str,
    episodes: int,
    seed: int | None,
    envs: int,
    workers: int | None,
    inference_steps: int,
    action_steps: int | None,
    sampler: str,
    precision: str,
    max_episode_steps: int | None,
    record: str | None,
    video: bool,
    rrd: str | None,
    device: str,
    executor: str | None,
    out: str | None,
    force: bool,
    as_json: bool,
) -> None:
    """Evaluate a trained policy in the ManiSkill simulator: success_once and success_at_end with 95% CIs."""
    import json

    from demokit.atomic import atomic_file
    from demokit.evaluation import EvalConfig, evaluate_policy
    from demokit.outguard import guard_outputs

    guard_outputs([out, record, rrd], [policy], force)  # apart, not over the policy, locked
    spec = executor_spec(executor)
    cfg = EvalConfig(
        policy=Path(policy),
        env_id=env_id,
        episodes=episodes,
        seed=seed,
        envs=workers or envs,
        inference_steps=inference_steps,
        action_steps=action_steps,
        sampler=sampler,
        precision=precision,
        max_episode_steps=max_episode_steps,
        record=Path(record) if record else None,
        video=video,
        rrd=Path(rrd) if rrd else None,
        device=device,
        force=force,
        executor=spec,
        command=command_line(),
    )
    report = evaluate_policy(cfg)
    if out:
        with atomic_file(out, force=force) as tmp:
            tmp.write_text(json.dumps(report, indent=2) + "\n")
    _print(report, env_id, record, as_json, spec)


def _print(report: dict, env_id: str, record: str | None, as_json: bool, spec=None) -> None:
    """The per-seed table (or the JSON report) and the one-line summary."""
    from demokit.evaluation import report_rows

    if as_json:
        print_json(report)
    else:
        print_table(
            report_rows(report),
            ["seed", "success_once", "success_at_end", "first success step", "return"],
            title=f"{env_id}: {report['episodes']} episodes, {report['max_episode_steps']} steps "
            f"({report['max_episode_steps_source']})",
        )
    so, se = report["success_once"], report["success_at_end"]
    line = (
        f"{env_id}: success_once {so['rate']:.2f} [{so['ci95'][0]:.2f}, {so['ci95'][1]:.2f}], "
        f"success_at_end {se['rate']:.2f} [{se['ci95'][0]:.2f}, {se['ci95'][1]:.2f}] over {report['episodes']} "
        f"episodes in {report['seconds']:.0f} s" + (f"; rollouts in {record}" if record else "")
    )
    summary(on_executor(line, spec) if spec is not None else line)
