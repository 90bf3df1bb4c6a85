"""Export ManiSkill trajectories to LeRobot v3.0 or Diffusion Policy zarr, padded to a shared Layout.

``export_dataset(paths, fmt, out, **options)`` is the one library call: an ``ExportRequest`` is resolved
(``plan.resolve``) into an ``ExportPlan`` (layout, fps, tasks, statistics, episodes with mixture repeats),
which ``writers.WRITERS[fmt](plan, tmp)`` writes into an atomic temporary sibling of ``out``; the plan and
the writer's result make the ``ExportManifest`` (``record``), and the folder is renamed into place.
``export_workspace`` does the same per split of a workspace, with one layout and union statistics.

Modules: ``inputs`` (sources, env facts, layout, cameras, union stats), ``plan``, ``writers`` (the
registry), ``lerobot_format``, ``zarr_format``, ``maniskill_format``, ``record`` (the manifest), ``run``.
"""

from __future__ import annotations

import importlib
from typing import Any

# name -> module (imported on first use, so `demokit export --help` and the registry stay cheap)
_WHERE = {
    "env_facts": "inputs",
    "export_action_names": "inputs",
    "resolve_layout": "inputs",
    "union_stats": "inputs",
    "DEFAULT_REPO_PREFIX": "plan",
    "ExportPlan": "plan",
    "ExportRequest": "plan",
    "PlannedEpisode": "plan",
    "mixture_repeats": "plan",
    "plan_episodes": "plan",
    "resolve": "plan",
    "ExportResult": "run",
    "export_dataset": "run",
    "export_workspace": "run",
    "quiet_env": "run",
    "run_export": "run",
    "FORMATS": "writers",
    "WRITERS": "writers",
    "Writer": "writers",
    "WriteResult": "writers",
    "STATS_FILE": "zarr_format",
}


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'demokit.export' has no attribute {name!r}")
    return getattr(importlib.import_module(f"demokit.export.{_WHERE[name]}"), name)


__all__ = [
    "DEFAULT_REPO_PREFIX",
    "FORMATS",
    "STATS_FILE",
    "WRITERS",
    "ExportPlan",
    "ExportRequest",
    "ExportResult",
    "PlannedEpisode",
    "WriteResult",
    "Writer",
    "env_facts",
    "export_action_names",
    "export_dataset",
    "export_workspace",
    "mixture_repeats",
    "plan_episodes",
    "quiet_env",
    "resolve",
    "resolve_layout",
    "run_export",
    "union_stats",
]
