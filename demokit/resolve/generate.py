"""Where ``demokit generate`` writes and whose seeds it skips: ``out`` as given, else ``demos/<env>/<expert>``
of the working folder's workspace; the seeds recorded in the workspace holding ``out``, else in the working
folder's, are reserved (README, seed policy)."""

from __future__ import annotations

from pathlib import Path

from demokit.errors import BadInput
from demokit.experts.base import parse_spec
from demokit.experts.generation_params import GenerationRequest
from demokit.workspace import Workspace, find_workspace


def generation_out(req: GenerationRequest, out: Path | str | None) -> Path:
    """``out``, or ``demos/<env_id>/<expert name>`` of the working folder's workspace."""

    if out is not None:
        return Path(out)
    if not (req.env_id and req.expert):
        raise BadInput("`out` is required (or give `env_id` and `expert` inside a workspace)")
    ws = find_workspace()
    if ws is None:
        raise BadInput("`out` is required outside a demokit workspace")
    return ws.demo_dir(req.env_id, parse_spec(req.expert)[0])


def seed_workspace(out: Path | str) -> Workspace | None:
    """The workspace whose recorded seeds a generation into ``out`` skips: the one holding ``out``, else the
    one the command runs in (None outside both)."""
    return find_workspace(Path(out).parent) or find_workspace()
