"""What a ManiSkill file's observations hold, read from its first episode's ``.h5`` headers (no data).

Any observation mode is exported as it is: the state fields are the leaves outside ``sensor_data`` and
``sensor_param`` (``agent/*`` proprioception, ``extra/*`` task state: for ``rgb`` only what that mode
records, e.g. ``extra/tcp_pose`` and ``extra/goal_pos``), named in the env's own ``state_dict`` order;
cameras are ``sensor_data/<cam>/rgb`` (uint8) and ``sensor_data/<cam>/depth`` (int16 millimetres), or a
``sensor_data`` file's raw ``Color`` and ``Position`` textures (``formats.export_frames.camera_images``).
A flat ``state`` observation (``state``, ``rgb+state``) is split by the env's ``state_dict`` structure
(``demokit.layout.task_fields``).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from demokit.episode import iter_leaves
from demokit.errors import BadInput
from demokit.layout import Field, TaskFields

CAMERA_TREES = ("sensor_data", "sensor_param")  # camera images and camera parameters: not state


@dataclasses.dataclass(frozen=True)
class ObsContents:
    """One file's observations: its state fields (None: a flat vector, split by the env's structure)
    and its cameras' per-step shapes."""

    fields: tuple[Field, ...] | None
    rgb: dict[str, tuple[int, ...]]
    depth: dict[str, tuple[int, ...]]


def obs_contents(obs: Any) -> ObsContents:
    """What an episode's ``obs`` tree of ``schema.Leaf`` headers (or arrays) holds."""
    if obs is None or not isinstance(obs, dict):
        return ObsContents(None, {}, {})
    flat = "state" in obs and not isinstance(obs["state"], dict)
    fields = None
    if not flat:
        fields = tuple(
            Field(name, int(np.prod(leaf.shape[1:], dtype=np.int64)))
            for name, leaf in iter_leaves(obs)
            if name.split("/", 1)[0] not in CAMERA_TREES
        )
    rgb, depth = {}, {}
    for cam, data in (obs.get("sensor_data") or {}).items():
        if not isinstance(data, dict):
            continue
        img = data.get("rgb", data.get("Color"))  # Color: sensor_data's raw RGBA texture
        if img is not None:
            rgb[cam] = (*(int(s) for s in img.shape[1:3]), 3)
        dep = data.get("depth", data.get("Position"))  # Position: sensor_data's raw xyz texture
        if dep is not None:
            depth[cam] = (*(int(s) for s in dep.shape[1:3]), 1)
    return ObsContents(fields, rgb, depth)


def source_contents(src) -> ObsContents:
    """``obs_contents`` of a ManiSkill source's first episode (headers only)."""
    if not src.records:
        return ObsContents(None, {}, {})
    tree = src.read_group(src.records[0].episode_id, data=False)
    return obs_contents(tree.get("obs") if isinstance(tree, dict) else None)


def ordered_fields(present: tuple[Field, ...], reference: TaskFields) -> TaskFields:
    """``present`` in the env's ``state_dict`` order (``reference``), any others after them in file order."""
    by_name = {f.name: f for f in present}
    known = [by_name[f.name] for f in reference.fields if f.name in by_name]
    ref_names = {f.name for f in reference.fields}
    return TaskFields(reference.env_id, tuple(known + [f for f in present if f.name not in ref_names]))


def file_task_fields(sources: list, reference) -> dict[str, TaskFields]:
    """{env id: the state fields its files hold}, ``reference(env_id)`` giving the env's own structure.
    Files of one env must hold the same fields (BadInput otherwise)."""
    out: dict[str, TaskFields] = {}
    seen: dict[str, Any] = {}
    for src in sources:
        ref = reference(src.env_id)
        present = source_contents(src).fields
        tf = ref if present is None else ordered_fields(present, ref)
        if not tf.fields:
            raise BadInput(f"{src.h5_path}: observations ({src.obs_mode}) hold no state fields")
        if src.env_id in out and out[src.env_id] != tf:
            raise BadInput(
                f"{src.h5_path}: holds observation fields {_names(tf)} but {seen[src.env_id]} holds "
                f"{_names(out[src.env_id])}; replay {src.env_id}'s files to one obs mode"
            )
        out.setdefault(src.env_id, tf)
        seen.setdefault(src.env_id, src.h5_path)
    return out


def _names(tf: TaskFields) -> str:
    return ", ".join(f.name for f in tf.fields)
