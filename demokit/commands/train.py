from __future__ import annotations

from pathlib import Path

import click

from demokit.cli_util import force_option, json_option, print_json, summary


@click.command("train")
@click.option("--dataset", type=click.Path(), required=True, help="A LeRobot export (demokit export).")
@click.option("--policy", default="diffusion", show_default=True, help="LeRobot policy type.")
@click.option("--init-from", type=click.Path(), help="Fine-tune this LeRobot checkpoint (same layout).")
@click.option("--steps", type=int, help="Gradient steps (default: the preset's).")
@click.option("--device", type=click.Choice(["cpu", "cuda"]), default="cpu", show_default=True)
@click.option("--preset", type=click.Choice(["small", "paper"]), default="small", show_default=True)
@click.option("--batch-size", type=click.IntRange(min=1), help="Default: the preset's.")
@click.option("--save-every", type=click.IntRange(min=1), help="Checkpoint every N steps (default: last).")
@click.option("--seed", type=int, default=0, show_default=True, help="Training seed (init, shuffling).")
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    help="Run folder (default in a workspace: runs/train-<dataset>-...).",
)
@force_option
@json_option
def command(
    dataset: str,
    policy: str,
    init_from: str | None,
    steps: int | None,
    device: str,
    preset: str,
    batch_size: int | None,
    save_every: int | None,
    seed: int,
    out: str | None,
    force: bool,
    as_json: bool,
) -> None:
    """Train LeRobot's diffusion policy on a demokit LeRobot export with LeRobot's own trainer."""
    from demokit.errors import BadInput
    from demokit.training import TrainConfig, train_policy
    from demokit.workspace import find_workspace

    if out is None:
        ws = find_workspace()
        if ws is None:
            raise BadInput("demokit train: give --out (the run folder), or run inside a workspace")
        d = Path(dataset).resolve()
        out = str(ws.dir("runs") / f"train-{d.parent.name}-{d.name}-{preset}-seed{seed}")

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
        force=force,
    )
    r = train_policy(cfg)
    if as_json:
        print_json(
            {"run": str(r.run_dir), "steps": r.steps, "checkpoints": r.checkpoints, "loss": r.final_loss}
        )
    loss = f", final loss {r.final_loss:.3f}" if r.final_loss is not None else ""
    summary(f"trained {r.steps} steps in {r.seconds:.0f} s{loss}: {r.run_dir}")
