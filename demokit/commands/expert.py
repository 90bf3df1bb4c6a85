from __future__ import annotations

import click

from demokit.cli_util import command_line, force_option, json_option, out_dir_option, print_json, summary


@click.group("expert")
def command() -> None:
    """Train RL (PPO) experts that `demokit generate --expert ppo:DIR` rolls out."""


@command.command("train")
@click.option("--env", "env_id", required=True, help="ManiSkill env id, e.g. PushCube-v1.")
@click.option("--timesteps", type=int, default=500_000, show_default=True, help="Env steps to train for.")
@click.option(
    "--control-mode", default="pd_joint_delta_pos", show_default=True, help="Control mode the expert acts in."
)
@click.option("--init-from", type=click.Path(), help="Start from another expert (its folder or model.zip).")
@click.option(
    "--freeze-layers",
    "freeze",
    type=int,
    default=0,
    show_default=True,
    help="Freeze the first K layers (actor and critic) after --init-from (partial transfer).",
)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--n-envs", type=int, default=2, show_default=True, help="Parallel envs (CPU: one process each)."
)
@click.option(
    "--sim-backend",
    type=click.Choice(["physx_cpu", "physx_cuda"]),
    default="physx_cpu",
    show_default=True,
    help="physx_cuda: ManiSkill's batched GPU simulation (needs CUDA).",
)
@click.option(
    "--eval-every", type=int, default=25_000, show_default=True, help="Timesteps between curve points."
)
@click.option(
    "--eval-episodes", type=int, default=20, show_default=True, help="Fixed eval seeds per curve point."
)
@click.option("--final-eval-episodes", type=int, default=100, show_default=True)
@click.option(
    "--n-steps", type=int, default=1024, show_default=True, help="Rollout steps per env per update."
)
@click.option("--batch-size", type=int, default=512, show_default=True)
@click.option("--max-episode-steps", type=int, default=None, help="Default: the env's own limit.")
@click.option(
    "--snapshot", type=click.Path(dir_okay=False), help="Also save the model here at every curve point."
)
@click.option(
    "--keep",
    type=click.Choice(["best", "final"]),
    default="best",
    show_default=True,
    help="Write the weights of the best curve point, or those at the end of training.",
)
@out_dir_option(required=True, help="Expert folder to write (model.zip, curve, manifest).")
@force_option
@json_option
def train(
    env_id: str,
    timesteps: int,
    control_mode: str,
    init_from: str | None,
    freeze: int,
    seed: int,
    n_envs: int,
    sim_backend: str,
    eval_every: int,
    eval_episodes: int,
    final_eval_episodes: int,
    n_steps: int,
    batch_size: int,
    max_episode_steps: int | None,
    snapshot: str | None,
    keep: str,
    out: str,
    force: bool,
    as_json: bool,
) -> None:
    """Train a PPO expert on ENV (normalized dense reward, padded state obs) and evaluate it."""
    from demokit.experts.ppo import PPOConfig
    from demokit.experts.ppo_train import ExpertTrainConfig, train_ppo

    cfg = ExpertTrainConfig(
        env_id,
        out,
        timesteps=timesteps,
        control_mode=control_mode,
        init_from=init_from,
        freeze=freeze,
        seed=seed,
        n_envs=n_envs,
        sim_backend=sim_backend,
        eval_every=eval_every,
        eval_episodes=eval_episodes,
        final_eval_episodes=final_eval_episodes,
        max_episode_steps=max_episode_steps,
        ppo=PPOConfig(n_steps=n_steps, batch_size=batch_size),
        snapshot=snapshot,
        keep=keep,
        force=force,
        command=command_line(),
    )
    res = train_ppo(
        cfg,
        log=lambda s: click.echo(s, err=True),
    )
    if as_json:
        print_json(res)
    summary(
        f"expert {env_id}: {res['timesteps']} timesteps in {res['train_wall_s']:.0f}s "
        f"(kept {res['kept']}: {res['kept_timesteps']} timesteps) "
        f"({res['env_steps_per_s']:.0f} steps/s); success {res['final_success']:.0%} over "
        f"{res['final_eval_episodes']} eval seeds -> {out}"
    )
