from __future__ import annotations

from pathlib import Path

import click

from demokit.cli_util import force_option, print_table, summary
from demokit.pipeline import STEPS, PipelineConfig, run_pipeline


@click.command("pipeline")
@click.option("--workspace", type=click.Path(file_okay=False), default="workspace", show_default=True)
@click.option(
    "--fixtures",
    type=click.Path(file_okay=False),
    required=True,
    help="Folder with <env>/motionplanning/trajectory.h5.",
)
@click.option("--tiny", is_flag=True, help="Smallest sizes (what the tests run).")
@click.option("--only", multiple=True, type=click.Choice([n for n, _ in STEPS]), help="Run only these steps.")
@force_option
def command(workspace: str, fixtures: str, tiny: bool, only: tuple[str, ...], force: bool) -> None:
    """Run the main job end to end in a workspace (re-runnable; each step also runs alone)."""
    cfg = PipelineConfig(Path(workspace), Path(fixtures), tiny=tiny, force=force)
    results = run_pipeline(cfg, list(only) or None)
    print_table(
        [(r.name, f"{r.seconds:.1f}s", "\n".join(r.made), r.note) for r in results],
        ["step", "time", "made", "note"],
        title=f"demokit pipeline: {workspace}",
    )
    summary(
        f"main job finished: {len(results)} steps in {sum(r.seconds for r in results):.1f}s; workspace {workspace}"
    )
