"""The one schema check of a ManiSkill episode's arrays, against the file's own header.

Every command that copies or reads an episode runs ``episode_problems`` on it (``validate`` on every episode):
subsample and merge on the episodes they copy, export, audit, viz, card, info and replay on the episodes they
read. What it checks, per episode:

- ``actions``: float, (T, A), A the file's action size (``FileSchema.action_dim``: from its metadata, the
  env's controller under the file's control mode, else the width most episodes have); T equals the record's
  ``elapsed_steps``;
- ``obs``: present unless the file's obs mode is ``none``; a flat (T+1, D) float array or a tree whose
  leaves hold T+1 steps, float or bool (integers only as camera data under ``sensor_data``);
- ``env_states``: present, float leaves of T+1 steps, (T+1, k);
- ``success``/``terminated``/``truncated``/``fail``: bool, (T,); ``rewards``: float, (T,);
- every leaf has the dtype and per-step shape the file's reference episode has (the first whose actions
  have the file's action size), where both have it (widths agree across episodes), and the observation tree
  has the reference episode's leaves (env-state actors may differ:
  tasks that build another object per episode; rewards and flags may be absent: merges of several sources);
- the record's control mode is the file's;
- no NaN or Inf in any float array (only where the arrays were read: ``Leaf`` metadata skips it).

Leaves are numpy arrays (data read) or ``Leaf`` (shape and dtype from the ``.h5`` header only).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from typing import Any

import numpy as np

from demokit.episode import EpisodeRecord

_FLAGS = ("success", "terminated", "truncated", "fail")
_CHECKED = ("actions", "obs", "env_states", "rewards", *_FLAGS)


@dataclasses.dataclass(frozen=True)
class Leaf:
    """A dataset's shape and dtype, read from the ``.h5`` header (no data)."""

    shape: tuple[int, ...]
    dtype: np.dtype


@dataclasses.dataclass(frozen=True)
class FileSchema:
    """What every episode of one file must look like: from its header and its first episode."""

    obs_mode: str
    control_mode: str
    action_dim: int | None  # None: no usable actions in the reference episode (it reports that itself)
    reference: dict[str, tuple[str, tuple[int, ...]]]  # leaf path -> (dtype, per-step shape), reference ep.
    first_id: int | None  # the reference episode
    action_from: str = ""  # where ``action_dim`` comes from ("PushCube-v1 under pd_joint_pos", a majority)


def leaves(tree: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """(path, leaf) of a nested dict, in name order."""
    if not isinstance(tree, dict):
        yield prefix, tree
        return
    for k in sorted(tree):
        yield from leaves(tree[k], f"{prefix}/{k}" if prefix else k)


def _shape(x: Any) -> tuple[int, ...]:
    return tuple(int(n) for n in x.shape)


def signature(tree: dict[str, Any]) -> dict[str, tuple[str, tuple[int, ...]]]:
    """{leaf path: (dtype name, per-step shape)} of the checked members of an episode group."""
    out = {}
    for key in _CHECKED:
        if key in tree:
            for path, leaf in leaves(tree[key], key):
                out[path] = (str(leaf.dtype), _shape(leaf)[1:])
    return out


def file_schema(
    obs_mode: str,
    control_mode: str,
    first: dict[str, Any] | None,
    first_id: int | None,
    action_dim: int | None = None,
    action_from: str = "",
) -> FileSchema:
    """The schema of a file: ``action_dim`` where known (``action_from`` says whence), else the reference
    episode's width."""
    ref = signature(first) if first is not None else {}
    if action_dim is None and "actions" in ref and len(ref["actions"][1]) == 1:
        action_dim = ref["actions"][1][0]
    return FileSchema(obs_mode, control_mode, action_dim, ref, first_id, action_from)


def _kind(leaf: Any) -> str:
    return np.dtype(leaf.dtype).kind


def _leaf_problems(path: str, leaf: Any, kinds: str, steps: int | None, ndim: tuple[int, ...]) -> list[str]:
    """dtype kind, number of dimensions and steps of one leaf (``ndim`` the allowed counts, () any >= 1)."""
    shape = _shape(leaf)
    if _kind(leaf) not in kinds:
        want = {"f": "float", "b": "bool", "fb": "float or bool"}.get(kinds, "float, bool or image")
        return [f"{path} has dtype {leaf.dtype}, expected {want}"]
    if (ndim and len(shape) not in ndim) or not shape:
        want = " or ".join(f"{n}-D" for n in ndim) if ndim else "at least 1-D"
        return [f"{path} has shape {shape}, expected {want} with steps first"]
    if steps is not None and shape[0] != steps:
        return [f"{path} has {shape[0]} steps, expected {steps}"]
    return []


def _tree_problems(key: str, node: Any, steps: int | None) -> list[str]:
    probs: list[str] = []
    for path, leaf in leaves(node, key):
        if key == "env_states":
            probs += _leaf_problems(path, leaf, "f", steps, (2,))
        elif not isinstance(node, dict):  # a flat obs: (T+1, D)
            probs += _leaf_problems(path, leaf, "f", steps, (2,))
        else:
            camera = path.startswith("obs/sensor_data/")
            probs += _leaf_problems(path, leaf, "fbui" if camera else "fb", steps, ())
    return probs


def _finite_problems(tree: dict[str, Any]) -> list[str]:
    probs = []
    for key in ("actions", "obs", "env_states", "rewards"):
        for path, leaf in leaves(tree.get(key, {}), key):
            if isinstance(leaf, np.ndarray) and leaf.dtype.kind == "f":
                bad = ~np.isfinite(leaf)
                if bad.any():
                    rows = np.unique(np.nonzero(bad)[0]) if leaf.ndim else np.zeros(1, dtype=int)
                    probs.append(f"{path} has NaN/Inf at steps {_ranges(rows)}")
    return probs


def _ranges(steps: np.ndarray, most: int = 5) -> str:
    s = [int(x) for x in steps[:most]]
    return ", ".join(map(str, s)) + (f" (+{len(steps) - most} more)" if len(steps) > most else "")


def _action_problems(schema: FileSchema, rec: EpisodeRecord, a: Any) -> tuple[list[str], int | None]:
    """Problems of ``actions`` and the episode's T (None where the actions give none)."""
    if isinstance(a, dict) or a is None:
        return ["no 'actions' dataset"], None
    probs = _leaf_problems("actions", a, "f", None, (2,))
    if probs:
        return probs, (_shape(a)[0] if _shape(a) else None)
    t = _shape(a)[0]
    if schema.action_dim is not None and _shape(a)[1] != schema.action_dim:
        whence = f" ({schema.action_from})" if schema.action_from else ""
        probs.append(
            f"actions have {_shape(a)[1]} columns, the file's action size is {schema.action_dim}{whence}"
        )
    if rec.control_mode and schema.control_mode and rec.control_mode != schema.control_mode:
        probs.append(f"control mode {rec.control_mode} differs from the file's {schema.control_mode}")
    if rec.elapsed_steps != t:
        probs.append(f"the .json says {rec.elapsed_steps} steps, the .h5 has {t} actions")
    return probs, t


def _structural(path: str) -> bool:
    return path == "obs" or path.startswith("obs/")


def _reference_problems(schema: FileSchema, tree: dict[str, Any], eid: int) -> list[str]:
    """Leaves whose dtype or per-step shape differ from the first episode's, or that it lacks or has."""
    if schema.first_id is None or schema.first_id == eid:
        return []
    ref, mine = schema.reference, signature(tree)
    first = f"episode {schema.first_id}"
    # the observation structure must agree; env_states may name other actors (tasks that build another
    # object per episode), and a merge may join episodes with and without rewards or flags
    probs = [f"has no {p} ({first} has)" for p in ref if p not in mine and _structural(p)]
    probs += [f"has {p}, which {first} lacks" for p in mine if p not in ref and _structural(p)]
    for p in ref.keys() & mine.keys():
        (d0, s0), (d1, s1) = ref[p], mine[p]
        if d0 != d1 or s0 != s1:
            probs.append(
                f"{p} is {d1} (T, {', '.join(map(str, s1))}), {first}'s is {d0} (T, {', '.join(map(str, s0))})"
            )
    return sorted(probs)


def episode_problems(schema: FileSchema, rec: EpisodeRecord, tree: Any) -> list[str]:
    """Everything wrong with one episode group (see the module docstring); messages without the file."""
    if not isinstance(tree, dict):
        return ["is a dataset in the .h5, expected an episode group"]
    probs, t = _action_problems(schema, rec, tree.get("actions"))
    for key in ("obs", "env_states"):
        if key not in tree or (isinstance(tree[key], dict) and not tree[key]):
            if key == "env_states":
                probs.append("no 'env_states' (needed for replay)")
            elif schema.obs_mode not in ("none", ""):
                probs.append(f"no 'obs' (the file's obs mode is {schema.obs_mode})")
            continue
        probs += _tree_problems(key, tree[key], None if t is None else t + 1)
    for key in (*_FLAGS, "rewards"):
        if key not in tree:
            continue
        if isinstance(tree[key], dict):
            probs.append(f"{key} is a group, expected a dataset")
        else:
            probs += _leaf_problems(key, tree[key], "f" if key == "rewards" else "b", t, (1,))
    if probs:
        return probs
    return _reference_problems(schema, tree, rec.episode_id) + _finite_problems(tree)
