"""Writing ManiSkill trajectory files by copying episode groups (no decode, no re-simulation)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import h5py

from demokit.converters.maniskill import ManiSkillWriter
from demokit.episode import EpisodeRecord
from demokit.manifest import file_entry
from demokit.workspace import trajectory_paths


def copy_episodes(
    folder: Path,
    env_info: dict[str, Any],
    items: Iterable[tuple[h5py.File, EpisodeRecord, int | None]],
    source_type: str | None,
    source_desc: str | None,
) -> Path:
    """Write ``folder/trajectory.{h5,json}`` from (source h5, record, new id or None) triples, in order."""
    h5, _ = trajectory_paths(folder)
    with ManiSkillWriter(h5, env_info, source_type, source_desc) as w:
        for src_h5, rec, new_id in items:
            w.copy_from(src_h5, rec, new_id)
    return h5


def output_entries(folder: Path, final: Path) -> list[dict[str, str]]:
    """SHA-256 entries of the trajectory pair written in ``folder``, named by their final paths."""
    roles = ("trajectory", "trajectory_json")
    entries = []
    for p, q, role in zip(trajectory_paths(folder), trajectory_paths(final), roles, strict=True):
        e = file_entry(p, role)
        e["path"] = str(q)
        entries.append(e)
    return entries
