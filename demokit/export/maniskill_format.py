"""The ManiSkill writer: the planned episodes (mixture repeats included) as one ManiSkill trajectory file,
copied group by group (no decode) and renumbered 0..N-1 in plan order."""

from __future__ import annotations

from pathlib import Path

from demokit.errors import BadInput
from demokit.export.plan import ExportPlan
from demokit.export.write_result import WriteResult
from demokit.formats.maniskill.episode_copy import copy_episodes

STORE = "the export folder holds a ManiSkill trajectory (trajectory.h5 + trajectory.json)"


def write_maniskill(plan: ExportPlan, tmp: Path) -> WriteResult:
    """Copy the plan's episodes into ``tmp/trajectory.{h5,json}`` (one env: a ManiSkill file has one)."""

    envs = sorted({s.env_id for s in plan.sources})
    if len(envs) > 1:
        raise BadInput(f"a ManiSkill trajectory file holds one env, not {', '.join(envs)}: export them apart")
    by_id = [{r.episode_id: r for r in s.records} for s in plan.sources]
    items = (
        (plan.sources[p.source].h5, by_id[p.source][p.episode_id], i) for i, p in enumerate(plan.episodes)
    )
    first = plan.sources[0]
    copy_episodes(
        tmp, first.env_info, items, first.header.source_type, f"demokit export of {first.h5_path.name}"
    )
    return WriteResult(plan.frames, STORE)
