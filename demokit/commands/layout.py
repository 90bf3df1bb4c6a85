from __future__ import annotations

from pathlib import Path

import click

from demokit.cli_util import force_option, json_option, out_file_option, print_json, print_table
from demokit.layout import ALIGNMENTS, layout_for


@click.command("layout")
@click.argument("envs", nargs=-1, required=True)
@click.option("--align", type=click.Choice(ALIGNMENTS), default="fields", show_default=True)
@out_file_option(help="Write the layout JSON here.")
@force_option
@json_option
def command(envs: tuple[str, ...], align: str, out: str | None, force: bool, as_json: bool) -> None:
    """Print the union layout of ENVS (e.g. PickCube-v1 PushCube-v1)."""
    from demokit.atomic import atomic_file, check_writable

    if out:
        check_writable(Path(out), force)
    layout = layout_for(list(envs), align)
    if out:
        with atomic_file(out, force=force) as tmp:
            layout.write(tmp)
    if as_json:
        print_json(layout.to_dict())
        return
    sizes = ", ".join(f"{g} {n}" for g, n in layout.sizes.items())
    print_table(layout.table(), ["group", "indices", "field", "tasks"], title=f"layout ({align}): {sizes}")
