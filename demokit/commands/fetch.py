from __future__ import annotations

import click

from demokit.cli_util import force_option, summary


@click.command("fetch")
@click.argument("env_id", metavar="ENV")
@click.option(
    "--root",
    type=click.Path(file_okay=False),
    help="Demo folder to unpack into, as <root>/ENV/<kind>/trajectory.h5 "
    "(default: ManiSkill's, $MS_ASSET_DIR/demos or ~/.maniskill/demos).",
)
@force_option
def command(env_id: str, root: str | None, force: bool) -> None:
    """Download ManiSkill's official demos of ENV with ManiSkill's own download_demo.

    `demokit init --source maniskill` and `demokit pipeline` then find them. Without a network it stops
    with one line (exit 2).
    """
    from demokit.fetch import fetch

    summary(fetch(env_id, root, force=force).line())
