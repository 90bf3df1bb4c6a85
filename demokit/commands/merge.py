from __future__ import annotations

import click

from demokit.cli_util import (
    allow_mixed_option,
    command_line,
    flagged,
    force_option,
    json_option,
    out_dir_option,
    print_json,
    summary,
)


@click.command("merge")
@click.argument("paths", type=click.Path(), nargs=-1, required=True)
@out_dir_option(help="Output folder (trajectory.h5/.json + manifest.json).")
@allow_mixed_option
@force_option
@json_option
def command(
    paths: tuple[str, ...], out: str | None, allow_mixed_demonstrators: bool, force: bool, as_json: bool
) -> None:
    """Merge trajectory files of the same env, control mode and obs mode into one.

    Episode ids are renumbered 0..N-1 in input order; each record's "origin" names its file, SHA-256, original
    id and seed. Reset seeds shared across inputs are reported, and so are inputs from different
    demonstrators (one warning line). In a workspace --out defaults to demos/<env>/merged.
    """
    from demokit.resolve.splits import merge_out
    from demokit.splits.merge import merge

    r = merge(list(paths), merge_out(list(paths), out), force, allow_mixed_demonstrators, command_line())
    for w in r.warnings:
        click.echo(f"demokit: warning: {flagged(w)}", err=True)
    if as_json:
        print_json({k: str(v) if k in ("out", "h5", "json", "manifest") else v for k, v in vars(r).items()})
    summary(r.line())
