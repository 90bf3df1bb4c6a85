from __future__ import annotations

import click

from demokit.cli_util import (
    allow_mixed_option,
    command_line,
    executor_option,
    executor_spec,
    flagged,
    force_option,
    json_option,
    on_executor,
    out_dir_option,
    print_json,
    progress,
    summary,
    workers_option,
)
from demokit.export.writers import FORMATS
from demokit.layout import ALIGNMENTS


@click.command("export")
@click.argument("paths", nargs=-1, type=click.Path())
@click.option(
    "--format",
    "fmt",
    type=click.Choice(list(FORMATS)),
    multiple=True,
    help="Export format (repeatable in a workspace; default: the workspace's formats).",
)
@click.option("--pad-to", help="Union layout of these envs, e.g. PickCube-v1,PushCube-v1.")
@click.option("--layout", "layout_file", type=click.Path(dir_okay=False), help="A layout.json to pad to.")
@click.option(
    "--align",
    type=click.Choice(ALIGNMENTS),
    default=None,
    help="Alignment of the --pad-to union [default: fields]; a --layout file keeps its own.",
)
@click.option(
    "--stats",
    type=click.Choice(["own", "union"]),
    default=None,
    help="Normalization stats [default: union when the layout has several tasks].",
)
@click.option(
    "--stats-from",
    multiple=True,
    type=click.Path(),
    help="Other tasks' trajectory files (with observations) that union stats also cover.",
)
@click.option("--repo-id", help="LeRobot repo id recorded in the dataset [default: demokit/<out name>].")
@click.option("--task", multiple=True, help="Task text: TEXT for every task, or ENV=TEXT (repeatable).")
@click.option("--mix", type=float, help="BASE... TARGET: repeat TARGET episodes to this share of frames.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the mixture's repeat choice.")
@click.option(
    "--hold",
    type=click.IntRange(min=0),
    default=0,
    show_default=True,
    help="Append N frames of each episode's final state with the action that holds still (marked in the manifest).",
)
@allow_mixed_option
@out_dir_option(help="Export folder (default in a workspace: exports/<format>/<env>/<split>).")
@force_option
@workers_option
@executor_option
@json_option
def command(
    paths,
    fmt,
    pad_to,
    layout_file,
    align,
    stats,
    stats_from,
    repo_id,
    task,
    mix,
    seed,
    hold,
    allow_mixed_demonstrators,
    out,
    force,
    workers,
    executor,
    as_json,
) -> None:
    """Export trajectories (replayed with observations) to LeRobot v3.0 or Diffusion Policy zarr.

    With PATHS and --out: one export holding all PATHS. Without PATHS inside a workspace: one export per
    split and format, padded to the workspace layout.
    """
    from demokit.export.run import quiet_env

    quiet_env()
    spec = executor_spec(executor)
    opts = dict(pad_to=pad_to, layout=layout_file, stats=stats, task=list(task), hold=hold, executor=spec)
    opts.update(command=command_line())
    if paths:
        opts.update(align=align or "fields", repo_id=repo_id, mix=mix, seed=seed, stats_from=list(stats_from))
        opts.update(allow_mixed_demonstrators=allow_mixed_demonstrators)
        results = [_export_paths(list(paths), fmt, out, force=force, workers=workers, **opts)]
    else:
        results = _export_workspace(list(fmt), out, force=force, workers=workers, align=align, **opts)
    rows = [_row(r) for r in progress(results, total=len(results), desc="exports")]
    for r in results:
        for w in r.warnings:
            click.echo(f"demokit: warning: {flagged(w)}", err=True)
    if as_json:
        print_json(rows)
    for r in rows:
        share = f", target share {r['target_share']:.3f}" if r["target_share"] is not None else ""
        line = (
            f"exported {r['episodes']} episodes ({r['frames']} frames, {r['fps']} fps, {r['stats']} stats"
            f"{share}) as {r['format']} to {r['out']}; card {r['card']}"
        )
        summary(on_executor(line, spec) if workers > 1 else line)


def _export_paths(paths: list[str], fmt: tuple[str, ...], out: str | None, **options):
    """One export of PATHS at --out."""
    from demokit.errors import BadInput
    from demokit.export.run import export_dataset
    from demokit.resolve.audit import report_path

    if not out:
        raise BadInput("export: give --out DIR (or run without PATHS inside a workspace)")
    if len(fmt) != 1:
        raise BadInput("export: give exactly one --format (lerobot or zarr) for PATHS")
    return export_dataset(paths, fmt[0], out, card_audit=report_path(out), **options)


def _export_workspace(formats: list[str], out: str | None, **options):
    """One export per split and format of the workspace around the working folder."""
    from demokit.errors import BadInput
    from demokit.export.run import export_workspace
    from demokit.workspace import require_workspace

    if out:
        raise BadInput("export: --out needs PATHS (a workspace export writes every split)")
    return export_workspace(require_workspace(), formats or None, **options)


def _row(r) -> dict:
    return {
        "out": str(r.out),
        "format": r.format,
        "episodes": r.episodes,
        "frames": r.frames,
        "envs": r.env_ids,
        "fps": r.fps,
        "stats": r.stats,
        "target_share": r.target_share,
        "card": str(r.card) if r.card else None,
        "warnings": r.warnings,
    }
