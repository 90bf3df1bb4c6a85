from __future__ import annotations

import click

from demokit.cli_util import json_option, print_json, summary
from demokit.errors import EXIT_BAD_INPUT
from demokit.validation import validate


@click.command("validate")
@click.argument("path", type=click.Path())
@click.option("--no-data", is_flag=True, help="Check structure only (skip the NaN/Inf scan).")
@json_option
def command(path: str, no_data: bool, as_json: bool) -> int:
    """Check that PATH's .json and .h5 agree (episodes, T actions vs T+1 states), dtypes, NaN/Inf, keys."""
    problems = validate(path, check_data=not no_data)
    if as_json:
        print_json([p.__dict__ for p in problems])
    else:
        for p in problems:
            click.echo(p.line(), err=True)
    if problems:
        return EXIT_BAD_INPUT
    summary(f"{path}: valid")
    return 0
