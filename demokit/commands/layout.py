from __future__ import annotations

import click

from demokit.cli_util import json_option, out_file_option, print_json, print_table
from demokit.layout import ALIGNMENTS, layout_for


@click.command("layout")
@click.argument("envs", nargs=-1, required=True)
@click.option("--align", type=click.Choice(ALIGNMENTS), default="fields", show_default=True)
@out_file_option(help="Write the layout JSON here.")
@json_option
def command(envs: tuple[str, ...], align: str, out: str | None, as_json: bool) -> None:
    """Print the union layout of ENVS (e.g. PickCube-v1 PushCube-v1)."""
    layout = layout_for(list(envs), align)
    if out:
        layout.write(out)
    if as_json:
        print_json(layout.to_dict())
        return
    sizes = ", ".join(f"{g} {n}" for g, n in layout.sizes.items())
    print_table(layout.table(), ["group", "indices", "field", "tasks"], title=f"layout ({align}): {sizes}")
