from __future__ import annotations

from pathlib import Path

import click

from demokit.cli_util import command_line, force_option, json_option, print_json, summary


@click.command("train", context_settings={"ignore_unknown_options": False})
@click.option("--dataset", type=click.Path(), required=True, help="A LeRobot export (demokit export).")
@click.option("--policy", default="diffusion", show_default=True, help="LeRobot policy type.")
@click.option("--init-from", type=click.Path(), help="Fine-tune this LeRobot checkpoint (same layout).")
@click.option("--steps", type=int, help="Gradient steps (default: the preset's).")
@click.option("--device", type=click.Choice(["cpu", "cuda"]), default="cpu", show_default=True)
@click.option(
    "--preset",
    type=click.Choice(["cpu", "small", "paper"]),
    help="Training settings [default: cpu without a CUDA GPU, paper with one]; small is a plumbing check.",
)
@click.option("--batch-size", type=click.IntRange(min=1), help="Default: the preset's.")
@click.option("--save-every", type=click.IntRange(min=1), help="Checkpoint every N steps (default: last).")
@click.option("--seed", type=int, default=0, show_default=True, help="Training seed (init, shuffling).")
@click.option(
    "--data-path",
    type=click.Choice(["memory", "lerobot"]),
    default="memory",
    show_default=True,
    help="Training items: cut from in-memory arrays (LeRobot's items exactly; datasets with cameras keep "
    "LeRobot's path), or read by LeRobot's dataset as lerobot-train does.",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    help="Run folder (default in a workspace: runs/train-<dataset>-...).",
)
@force_option
@json_option
@click.argument("lerobot_options", nargs=-1, type=click.UNPROCESSED)
def command(
    lerobot_options: tuple[str, ...],
    dataset: str,
    policy: str,
    init_from: str | None,
    steps: int | None,
    device: str,
    preset: str | None,
    batch_size: int | None,
    save_every: int | None,
    seed: int,
    data_path: str,
    out: str | None,
    force: bool,
    as_json: bool,
) -> None:
    """Train LeRobot's diffusion policy on a demokit LeRobot export with LeRobot's own trainer.

    Options after `--` go to lerobot-train as they are and win over demokit's, e.g.
    `demokit train --dataset D -- --policy.down_dims=[32,64,128]`.
    """
    from demokit.errors import BadInput
    from demokit.training import TrainConfig, train_policy
    from demokit.training.presets import default_preset
    from demokit.workspace import find_workspace

    if out is None:
        ws = find_workspace()
        if ws is None:
            raise BadInput("demokit train: give --out (the run folder), or run inside a workspace")
        d = Path(dataset).resolve()
        out = str(ws.dir("runs") / f"train-{d.parent.name}-{d.name}-{preset or default_preset()}-seed{seed}")

    cfg = TrainConfig(
        dataset=Path(dataset),
        out=Path(out),
        policy=policy,
        preset=preset,
        steps=steps,
        batch_size=batch_size,
        device=device,
        init_from=Path(init_from) if init_from else None,
        seed=seed,
        save_every=save_every,
        extra_args=tuple(lerobot_options),
        data_path=data_path,
        force=force,
        command=command_line(),
    )
    r = train_policy(cfg)
    if as_json:
        print_json(
            {"run": str(r.run_dir), "steps": r.steps, "checkpoints": r.checkpoints, "loss": r.final_loss}
        )
    loss = f", final loss {r.final_loss:.3f}" if r.final_loss is not None else ""
    summary(f"trained {r.steps} steps in {r.seconds:.0f} s{loss}: {r.run_dir}")
