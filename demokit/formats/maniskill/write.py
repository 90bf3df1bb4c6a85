"""Write Episodes as a ManiSkill3 trajectory file (``.h5`` + ``.json``) that ManiSkill's own tools replay.

Files are byte-for-byte deterministic: no object timestamps, fixed group order, no compression defaults that
vary. Episode groups can also be copied from another file without decoding (``copy_from``), which is how
subsets are cut without re-simulation.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from demokit.episode import ArrayTree, Episode, EpisodeRecord

_GROUP_ORDER = ("actions", "terminated", "truncated", "success", "fail", "rewards", "env_states", "obs")


def _gcpl():
    p = h5py.h5p.create(h5py.h5p.GROUP_CREATE)
    p.set_obj_track_times(False)
    return p


def create_group(parent: h5py.Group, name: str) -> h5py.Group:
    """A group without modification times, so identical content gives identical bytes."""
    gid = h5py.h5g.create(parent.id, name.encode(), gcpl=_gcpl())
    return h5py.Group(gid)


def write_array(parent: h5py.Group, name: str, data: np.ndarray) -> None:
    data = np.asarray(data)
    parent.create_dataset(name, data=data, track_times=False)


def write_tree(parent: h5py.Group, name: str, tree: ArrayTree | np.ndarray) -> None:
    if isinstance(tree, dict):
        g = create_group(parent, name)
        for k, v in tree.items():
            write_tree(g, k, v)
    else:
        write_array(parent, name, tree)


def copy_group(src: h5py.Group, dst_parent: h5py.Group, name: str) -> None:
    """Copy a group's datasets as stored (same dtype, chunks, filters), without timestamps."""
    g = create_group(dst_parent, name)
    for k, v in src.items():
        if isinstance(v, h5py.Group):
            copy_group(v, g, k)
        else:
            kw: dict[str, Any] = {"track_times": False, "dtype": v.dtype}
            if v.chunks is not None:
                kw.update(chunks=v.chunks, compression=v.compression, compression_opts=v.compression_opts)
            g.create_dataset(k, data=v[()], **kw)


class ManiSkillWriter:
    """Writes episodes one at a time; ``close()`` writes the ``.json``. Use as a context manager."""

    format = "maniskill"

    def __init__(
        self,
        h5_path: Path | str,
        env_info: dict[str, Any],
        source_type: str | None = None,
        source_desc: str | None = None,
        extra_meta: dict[str, Any] | None = None,
    ):
        self.h5_path = Path(h5_path)
        self.json_path = self.h5_path.with_suffix(".json")
        self.env_info = env_info
        self.meta_tail = {"commit_info": None, "source_type": source_type, "source_desc": source_desc}
        self.meta_tail.update(extra_meta or {})
        self.records: list[EpisodeRecord] = []
        self.h5 = h5py.File(self.h5_path, "w", libver="earliest", track_order=False)

    def write(self, ep: Episode) -> None:
        name = f"traj_{ep.record.episode_id}"
        g = create_group(self.h5, name)
        fields = {
            "actions": ep.actions,
            "terminated": ep.terminated,
            "truncated": ep.truncated,
            "success": ep.success,
            "fail": ep.fail,
            "rewards": ep.rewards,
            "env_states": ep.env_states,
            "obs": ep.obs,
        }
        for key in _GROUP_ORDER:
            if fields[key] is not None:
                write_tree(g, key, fields[key])
        for k, v in ep.extra.items():
            write_tree(g, k, v)
        self.records.append(ep.record)

    def copy_from(
        self,
        src_h5: h5py.File,
        record: EpisodeRecord,
        new_id: int | None = None,
        native: bool = False,
    ) -> None:
        """Copy an episode group from another ManiSkill file as stored (optionally under a new id).

        ``native=True`` copies with HDF5's own object copy (``H5Ocopy``, several times faster): the group's
        bytes come from the source, so the output is deterministic for a given source. Files written by
        h5py >= 3 (demokit's, RecordEpisode's) store no object timestamps; a source written with tracked
        times would carry them into the output, so copy such files with ``native=False``.
        """
        import dataclasses

        rec = record if new_id is None else dataclasses.replace(record, episode_id=new_id)
        src = src_h5[f"traj_{record.episode_id}"]
        if native:
            src_h5.copy(src, self.h5, f"traj_{rec.episode_id}")
        else:
            copy_group(src, self.h5, f"traj_{rec.episode_id}")
        self.records.append(rec)

    def close(self) -> None:
        if self.h5 is None:
            return
        self.h5.close()
        self.h5 = None
        meta = {"env_info": self.env_info, **self.meta_tail, "episodes": [r.to_json() for r in self.records]}
        self.json_path.write_text(json.dumps(meta, indent=2) + "\n")

    def __enter__(self) -> ManiSkillWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
