from __future__ import annotations

import click

from demokit.cli_util import force_option, summary
from demokit.workspace import SUBDIRS, WORKSPACE_FILE, init_workspace


@click.command("init")
@click.argument("root", type=click.Path(file_okay=False), default=".")
@click.option("--env", "envs", multiple=True, help="A task of this workspace (repeatable).")
@click.option(
    "--source",
    "sources",
    multiple=True,
    type=click.Path(),
    help="A ManiSkill trajectory file (repeatable); its env joins the tasks.",
)
@force_option
def command(root: str, envs: tuple[str, ...], sources: tuple[str, ...], force: bool) -> None:
    """Create a workspace at ROOT: demokit.toml and the folders demos/, splits/, exports/, ..."""
    ws = init_workspace(root, list(envs), list(sources), force=force)
    summary(f"wrote {ws.root / WORKSPACE_FILE} for {', '.join(ws.tasks)}; folders: {', '.join(SUBDIRS)}")
