"""Creating a workspace: ``demokit.toml`` and the folder tree (``demokit init``, the pipeline), each source
opened through ``demokit.formats.maniskill.validate`` and assigned to its task by its ``.json``'s env id."""

from __future__ import annotations

from pathlib import Path

from demokit.errors import BadInput, OutputExists
from demokit.formats.maniskill.validate import open_consistent
from demokit.names import SUBDIRS, WORKSPACE_FILE
from demokit.sim import check_env_id
from demokit.workspace import Workspace, WorkspaceDefaults


def init_workspace(
    root: Path | str, envs: list[str], sources: list[str] | None = None, force: bool = False
) -> Workspace:
    """Write ``demokit.toml`` and the folder tree. Sources are assigned to tasks by their ``.json``'s env id."""

    root = Path(root).resolve()
    if (root / WORKSPACE_FILE).exists() and not force:
        raise OutputExists(f"{root / WORKSPACE_FILE}: a workspace already exists; pass `force` to rewrite it")
    if root.exists() and not root.is_dir():
        raise BadInput(f"{root}: exists and is not a directory")
    by_env: dict[str, list[str]] = {e: [] for e in envs}
    for s in sources or []:
        with open_consistent(s) as src:  # the .h5 opens and agrees with its .json
            sp, env_id = Path(s).resolve(), src.env_id
        check_env_id(env_id, str(sp))
        by_env.setdefault(env_id, []).append(str(sp))
    tasks = list(by_env)
    if not tasks:
        raise BadInput("demokit init: name at least one `envs` or `sources`")
    for env_id in envs:
        check_env_id(env_id, "demokit init `envs`")
    root.mkdir(parents=True, exist_ok=True)
    for d in SUBDIRS:
        (root / d).mkdir(exist_ok=True)
    ws = Workspace(
        root=root,
        tasks=tasks,
        sources=by_env,
        layout={"pad_to": tasks, "align": WorkspaceDefaults().align},
        defaults=WorkspaceDefaults(),
    )
    ws.save()
    return ws
