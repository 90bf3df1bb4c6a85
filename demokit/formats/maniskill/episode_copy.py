"""Writing ManiSkill trajectory files by copying episode groups (no decode, no re-simulation)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import h5py

from demokit.episode import EpisodeRecord
from demokit.formats.maniskill.read import ManiSkillSource
from demokit.formats.maniskill.validate import open_listed, sound_episodes_check
from demokit.formats.maniskill.write import ManiSkillWriter
from demokit.manifest import file_entry
from demokit.names import trajectory_paths
from demokit.problem import raise_first


def copy_episodes(
    folder: Path,
    env_info: dict[str, Any],
    items: Iterable[tuple[h5py.File, EpisodeRecord, int | None]],
    source_type: str | None,
    source_desc: str | None,
    native: bool = True,
) -> Path:
    """Write ``folder/trajectory.{h5,json}`` from (source h5, record, new id or None) triples, in order.

    ``native`` uses HDF5's object copy (right for sources that are fixed files; see ``ManiSkillWriter``).
    """
    h5, _ = trajectory_paths(folder)
    with ManiSkillWriter(h5, env_info, source_type, source_desc) as w:
        for src_h5, rec, new_id in items:
            w.copy_from(src_h5, rec, new_id, native=native)
    return h5


def open_for_copy(path: Path | str) -> ManiSkillSource:
    """Open a trajectory to copy episodes from, checking what a copy needs without reading any array.

    The header must fit ManiSkill and the data (``demokit.consistency``: what ``demokit validate`` checks of
    it, remembered per unchanged file) and the ``.json`` and ``.h5`` must list the same episodes with unique
    ids (``maniskill.validate.listing_problems``: group names only);
    ``check_selected`` then runs the schema check on each episode that is copied, and ``demokit validate``
    on them all. Episodes that are not copied cost nothing, so cutting 25 episodes from a 1,000-episode
    file reads 25 episodes, not 1,000.
    """

    return open_listed(path)


def check_selected(src: ManiSkillSource, ids: Iterable[int]) -> None:
    """Each episode to copy passes the schema check with its arrays read (``maniskill.validate.episode_check``:
    dtypes, shapes, lengths against its record, widths against the first episode, NaN/Inf); the first
    problem is raised as BadInput."""

    by_id = {r.episode_id: r for r in src.records}
    raise_first(sound_episodes_check(src, [by_id[i] for i in ids]))


def copy_size(src: ManiSkillSource, ids: Iterable[int]) -> int:
    """About the bytes a copy of episodes ``ids`` of ``src`` writes (groups are copied as stored): the
    source's ``.h5`` and ``.json`` sizes in proportion to the steps copied."""
    steps = {r.episode_id: r.elapsed_steps + 1 for r in src.records}
    size = src.h5_path.stat().st_size + src.json_path.stat().st_size
    return size * sum(steps[i] for i in ids) // max(1, sum(steps.values()))


def output_entries(folder: Path, final: Path) -> list[dict[str, str]]:
    """SHA-256 entries of the trajectory pair written in ``folder``, named by their final paths."""
    roles = ("trajectory", "trajectory_json")
    entries = []
    for p, q, role in zip(trajectory_paths(folder), trajectory_paths(final), roles, strict=True):
        e = file_entry(p, role)
        e["path"] = str(q)
        entries.append(e)
    return entries
