from __future__ import annotations

import click

from demokit.cli_util import command_argv, json_option, print_json, summary
from demokit.errors import EXIT_BAD_INPUT
from demokit.outpaths import one_line, shown
from demokit.registry import validate_dataset


@click.command("validate")
@click.argument("path", type=click.Path())
@click.option("--no-data", is_flag=True, help="Check structure only (skip the NaN/Inf scan).")
@json_option
def command(path: str, no_data: bool, as_json: bool) -> int:
    """Check every episode of PATH (a ManiSkill .h5 + .json, a zarr or a LeRobot export): the header fits
    ManiSkill and the data, the .json and .h5 agree, dtypes, shapes, lengths, widths, NaN/Inf; exports: every
    chunk present, counts agree. Where demokit wrote PATH, its files match the SHA-256 of its manifest."""
    from demokit.integrity import manifest_problems

    problems = validate_dataset(path, check_data=not no_data)
    outputs, manifest = manifest_problems(path) if not problems else ([], None)
    problems += outputs
    if as_json:
        print_json([p.__dict__ for p in problems])
    else:
        for p in problems:  # the report: every problem, on stdout, one line each
            click.echo(one_line(p.line(), command_argv()))
    if problems:  # and the one line of the bad-input standard on stderr
        more = f" (and {len(problems) - 1} more problems, listed on stdout)" if len(problems) > 1 else ""
        click.echo(one_line(problems[0].line() + more, command_argv()), err=True)
        return EXIT_BAD_INPUT
    summary(f"{shown(path)}: valid" + (" and matches its manifest" if manifest is not None else ""))
    return 0
