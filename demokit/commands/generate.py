from __future__ import annotations

import click

from demokit.cli_util import (
    command_line,
    executor_option,
    executor_spec,
    flagged,
    force_option,
    json_option,
    on_executor,
    out_dir_option,
    print_json,
    summary,
    workers_option,
)


@click.command("generate")
@click.option("--env", "env_id", help="ManiSkill env id, e.g. PushCube-v1.")
@click.option(
    "--expert",
    help="scripted, or ppo:CHECKPOINT (an SB3 zip or folder from `demokit expert train`, or the env id of a "
    "shipped expert: ppo:PushCube-v1).",
)
@click.option("--n", type=int, help="Successful episodes to write.")
@click.option("--seed", type=int, help="First seed (default 10000); reserved workspace seeds are skipped.")
@workers_option
@executor_option
@click.option("--control-mode", help="Control mode to act and record in (default: the expert's).")
@click.option("--obs-mode", help="Observation mode to record (default: state).")
@click.option("--max-episode-steps", type=int, help="Step limit per episode (default: the env's own).")
@click.option("--max-attempts", type=int, help="Give up after this many attempts (default: max(3n, n+10)).")
@click.option("--keep-failed", is_flag=True, help="Also write failed attempts to DIR/failed/.")
@click.option("--resume", is_flag=True, help="Complete an interrupted or short run in --out.")
@force_option
@out_dir_option(help="Output folder (default inside a workspace: demos/<env>/<expert>).")
@json_option
def command(
    env_id: str | None,
    expert: str | None,
    n: int | None,
    seed: int | None,
    workers: int,
    executor: str | None,
    control_mode: str | None,
    obs_mode: str | None,
    max_episode_steps: int | None,
    max_attempts: int | None,
    keep_failed: bool,
    resume: bool,
    force: bool,
    out: str | None,
    as_json: bool,
) -> int:
    """Generate N successful demos of ENV with EXPERT, recorded by ManiSkill's RecordEpisode.

    Exit 0 when N episodes were written, 1 when --max-attempts ran out first (the output holds what
    succeeded), 2 on bad input, 143/130 when interrupted (finish with --resume).
    """
    from demokit.experts.generate import GenerationRequest, RunOptions, generate_demos
    from demokit.resolve.generate import generation_out, seed_workspace

    req = GenerationRequest(
        env_id=env_id,
        expert=expert,
        n=n,
        seed=seed,
        control_mode=control_mode,
        obs_mode=obs_mode,
        max_episode_steps=max_episode_steps,
        max_attempts=max_attempts,
        keep_failed=keep_failed or None,
    )
    spec = executor_spec(executor)
    target = generation_out(req, out)
    opts = RunOptions(workers=workers, resume=resume, force=force, executor=spec, command=command_line())
    res = generate_demos(req, target, opts, seed_workspace(target))
    if as_json:
        print_json(res.to_dict())
    # its stop reason names fields (`max_attempts`): shown as this command's flags
    line = on_executor(flagged(res.line()), spec)
    if res.exit_code == 0:
        summary(line)
    else:
        click.secho(line, fg="yellow", err=True)
    return res.exit_code
