from __future__ import annotations

import click

from demokit.cli_util import force_option, summary
from demokit.names import SUBDIRS, WORKSPACE_FILE
from demokit.workspace_init import init_workspace


@click.command("init")
@click.argument("root", type=click.Path(file_okay=False), default=".")
@click.option("--env", "envs", multiple=True, help="A task of this workspace (repeatable).")
@click.option(
    "--source",
    "sources",
    multiple=True,
    type=click.Path(),
    help="A ManiSkill trajectory file, a folder in ManiSkill's demo layout (<env>/<kind>/trajectory.h5), or "
    "'maniskill' for ManiSkill's demo folder ($MS_ASSET_DIR/demos or ~/.maniskill/demos; of the --env tasks "
    "when given); repeatable. Each file's env joins the tasks.",
)
@force_option
def command(root: str, envs: tuple[str, ...], sources: tuple[str, ...], force: bool) -> None:
    """Create a workspace at ROOT: demokit.toml and the folders demos/, splits/, exports/, ..."""
    from demokit.formats.maniskill.demo_folder import expand_source

    files = [f for spec in sources for f in expand_source(spec, envs)]
    ws = init_workspace(root, list(envs), files, force=force)
    summary(f"wrote {ws.root / WORKSPACE_FILE} for {', '.join(ws.tasks)}; folders: {', '.join(SUBDIRS)}")
