from __future__ import annotations

from pathlib import Path

import click

from demokit.cli_util import force_option, print_table, summary
from demokit.pipeline import PROFILES, STEPS, PipelineConfig, run_pipeline
from demokit.splits.plan import parse_int_list


@click.command("pipeline")
@click.option("--workspace", type=click.Path(file_okay=False), default="workspace", show_default=True)
@click.option(
    "--fixtures",
    type=click.Path(file_okay=False),
    required=True,
    help="Folder with <env>/motionplanning/trajectory.h5 (the shared fixtures).",
)
@click.option(
    "--profile",
    type=click.Choice(list(PROFILES)),
    default="small",
    show_default=True,
    help="tiny: what the tests run; small: a few minutes on 2 cores; full: the reference grid.",
)
@click.option("--tiny", is_flag=True, help="Same as --profile tiny.")
@click.option(
    "--replay-count",
    type=click.IntRange(min=1),
    help="Fixture episodes replayed per task (default: profile).",
)
@click.option(
    "--generate", "generate_n", type=click.IntRange(min=0), help="Scripted demos generated per task."
)
@click.option("--sizes", help="Split sizes, e.g. 25,50,100.")
@click.option("--seeds", help="Split seeds, e.g. 0-4.")
@click.option("--train-steps", type=click.IntRange(min=1))
@click.option("--eval-episodes", type=click.IntRange(min=1))
@click.option("--workers", type=click.IntRange(min=1), default=2, show_default=True)
@click.option("--only", multiple=True, type=click.Choice([n for n, _ in STEPS]), help="Run only these steps.")
@force_option
def command(
    workspace: str,
    fixtures: str,
    profile: str,
    tiny: bool,
    replay_count: int | None,
    generate_n: int | None,
    sizes: str | None,
    seeds: str | None,
    train_steps: int | None,
    eval_episodes: int | None,
    workers: int,
    only: tuple[str, ...],
    force: bool,
) -> None:
    """Run the main job end to end in a workspace (re-runnable; each step also runs alone with --only)."""
    overrides = {
        "replay": replay_count,
        "generate": generate_n,
        "sizes": parse_int_list(sizes, "sizes") if sizes else None,
        "seeds": parse_int_list(seeds, "seeds") if seeds else None,
        "train_steps": train_steps,
        "eval_episodes": eval_episodes,
    }
    cfg = PipelineConfig(
        Path(workspace), Path(fixtures), "tiny" if tiny else profile, force, workers, overrides
    )

    def show(r) -> None:
        if r.table is not None:
            print_table(r.table.rows, list(r.table.headers), title=r.table.title)

    results = run_pipeline(
        cfg,
        list(only) or None,
        on_step=lambda name: click.secho(f"== {name}", bold=True, err=True),
        on_result=show,
    )
    root = Path(workspace).resolve()

    def short(text: str) -> str:
        """Paths inside the workspace, relative to it (the table's title names the workspace)."""
        return text.replace(f"{root}/", "")

    rows = [
        (
            r.name,
            f"{r.seconds:.1f}s",
            "\n".join(map(short, r.made[:4])) + (f"\n(+{len(r.made) - 4} more)" if len(r.made) > 4 else ""),
            short(r.note),
        )
        for r in results
    ]
    print_table(rows, ["step", "time", "made", "note"], title=f"demokit pipeline ({cfg.profile}): {root}")
    total = sum(r.seconds for r in results)
    rates = "".join(f"; {line}" for r in results if r.name == "eval" for line in r.note.splitlines())
    summary(
        f"main job finished: {len(results)} steps in {total:.1f}s; workspace {Path(workspace).resolve()}{rates}"
    )
