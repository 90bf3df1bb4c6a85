from __future__ import annotations

import click

from demokit.cli_util import (
    command_line,
    executor_option,
    executor_spec,
    force_option,
    json_option,
    out_dir_option,
    print_json,
    summary,
)


@click.command("replay")
@click.argument("path", type=click.Path(), required=False)
@click.option("--control-mode", "-c", help="Target control mode, e.g. pd_ee_delta_pos, pd_ee_delta_pose.")
@click.option("--obs-mode", "-o", help="Target observation mode: state, state_dict, rgb, ...")
@click.option("--workers", type=click.IntRange(min=1), help="Worker processes (output is the same for any).")
@executor_option
@click.option("--count", type=int, help="Replay only the first N episodes (as ManiSkill's --count).")
@click.option("--keep-failed", is_flag=True, help="Keep episodes whose replay does not end in success.")
@click.option("--use-env-states", is_flag=True, help="Replay by env states (same control mode only).")
@click.option(
    "--no-retry",
    "no_retry",
    is_flag=True,
    help="Do not retry a failed episode with ManiSkill's env-state replay (--use-env-states, or across "
    "control modes use_first_env_state).",
)
@click.option("--record-rewards", is_flag=True, help="Record rewards in the converted file.")
@out_dir_option(help="Output folder (trajectory.h5/.json + manifest.json).")
@force_option
@json_option
def command(
    path: str | None,
    control_mode: str | None,
    obs_mode: str | None,
    workers: int | None,
    executor: str | None,
    count: int | None,
    keep_failed: bool,
    use_env_states: bool,
    no_retry: bool,
    record_rewards: bool,
    out: str | None,
    force: bool,
    as_json: bool,
) -> None:
    """Convert the demos in PATH to another control/obs mode with ManiSkill's own replay tool.

    Output is SHA-256-identical whatever --workers is. An episode whose replay does not end in success is
    retried once with ManiSkill's env-state replay (use_first_env_state across control modes); the manifest
    records the episodes lost and why, the id mapping, and lengths before and after, and replay_ledger.json
    each source episode's success before and after, where its states left the recorded ones and whether it
    was retried (`demokit audit --replay` reads it). Inside a workspace, PATH defaults to its sources and --out
    to demos/<env>/<name>.<obs>.<control>.
    """
    from demokit.replay.core import ReplayOptions, replay_file
    from demokit.resolve.replay import replay_jobs

    opts = ReplayOptions(
        control_mode=control_mode,
        obs_mode=obs_mode,
        workers=workers or 0,  # 0: the workspace's default
        count=count,
        keep_failed=keep_failed,
        use_env_states=use_env_states,
        record_rewards=record_rewards,
        executor=executor_spec(executor),
        retry=not no_retry,
        command=command_line(),
    )
    plan = replay_jobs(path, out, opts)
    results = [replay_file(s, o, plan.options, force=force) for s, o in plan.jobs]
    if as_json:
        print_json(
            [
                {
                    k: str(v) if k in ("out", "h5", "json", "manifest", "ledger") else v
                    for k, v in vars(r).items()
                }
                for r in results
            ]
        )
    for r in results:
        summary(r.line())
