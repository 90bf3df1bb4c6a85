"""Validate a ManiSkill trajectory file: the ``.json`` and ``.h5`` agree, shapes, dtypes, NaN/Inf, keys."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from demokit.episode import EpisodeRecord, iter_leaves
from demokit.errors import BadInput
from demokit.sources.maniskill import ManiSkillSource

_REQUIRED_RECORD_KEYS = ("episode_id", "reset_kwargs", "control_mode", "elapsed_steps")


@dataclasses.dataclass(frozen=True)
class Problem:
    file: str
    message: str
    episode_id: int | None = None

    def line(self) -> str:
        where = f" episode {self.episode_id}:" if self.episode_id is not None else ""
        return f"{self.file}:{where} {self.message}"


def structural_problems(src: ManiSkillSource, check_env: bool = True) -> list[Problem]:
    """Problems found from the ``.json`` and the ``.h5`` metadata alone (no arrays read).

    A pair of files found sound is remembered until either changes (``demokit.filecache``); the env id is
    checked every time (it depends on the installed ManiSkill, not on the files).
    """
    probs: list[Problem] = []
    if check_env:
        try:
            from demokit.sim import check_env_id

            check_env_id(src.env_id)
        except BadInput as e:
            probs.append(Problem(str(src.h5_path), str(e)))
    return probs + _remembered_if_sound("structure-problems", src, _file_structure_problems)


def _file_structure_problems(src: ManiSkillSource) -> list[Problem]:
    import h5py

    f = str(src.h5_path)
    probs: list[Problem] = []
    ids = src.ids
    if len(set(ids)) != len(ids):
        probs.append(Problem(f, "the .json lists an episode id more than once"))
    groups = {k for k in src.h5.keys() if k.startswith("traj_")}
    names = {src.group_name(i) for i in ids}
    for g in sorted(groups - names, key=_group_order):
        probs.append(Problem(f, f"group {g} is in the .h5 but not in the .json"))
    fid = src.h5.id
    for rec, raw in zip(src.records, src.meta["episodes"], strict=True):
        eid = rec.episode_id
        missing = [k for k in _REQUIRED_RECORD_KEYS if k not in raw]
        if missing:
            probs.append(Problem(f, f"record lacks {', '.join(missing)}", eid))
        try:
            g = _tree(h5py.h5g.open(fid, src.group_name(eid).encode()))
        except (KeyError, ValueError):  # h5py's low level reports a missing object as ValueError
            probs.append(Problem(f, f"in the .json but the .h5 has no group traj_{eid}", eid))
            continue
        a = g.get("actions")
        if not isinstance(a, tuple):
            probs.append(Problem(f, "no 'actions' dataset", eid))
            continue
        shape, dtype = a
        t = shape[0] if shape else 0
        if len(shape) != 2:
            probs.append(Problem(f, f"actions have shape {shape}, expected (T, A)", eid))
        if not np.issubdtype(dtype, np.floating):
            probs.append(Problem(f, f"actions have dtype {dtype}, expected float", eid))
        if "elapsed_steps" in raw and int(raw["elapsed_steps"]) != t:
            probs.append(
                Problem(f, f"the .json says {raw['elapsed_steps']} steps, the .h5 has {t} actions", eid)
            )
        if rec.control_mode and src.control_mode and rec.control_mode != src.control_mode:
            probs.append(
                Problem(f, f"control mode {rec.control_mode} differs from the file's {src.control_mode}", eid)
            )
        for key in ("success", "terminated", "truncated", "fail", "rewards"):
            v = g.get(key)
            if isinstance(v, tuple) and v[0][:1] != (t,):
                probs.append(Problem(f, f"{key} has {v[0][0] if v[0] else 0} steps for {t} actions", eid))
        for key in ("env_states", "obs"):
            if key not in g:
                if key == "env_states":
                    probs.append(Problem(f, "no 'env_states' (needed for replay)", eid))
                continue
            for name, (lshape, _) in _leaves(g[key]):
                n = lshape[0] if lshape else 0
                if n != t + 1:
                    label = f"{key}/{name}".rstrip("/")
                    probs.append(Problem(f, f"{label} has {n} steps, expected T+1 = {t + 1}", eid))
    return probs


def _tree(gid) -> dict[str, Any]:
    """{member: (shape, dtype) for a dataset, the same dict for a group} of a low-level h5py group id.

    Low-level ids skip h5py's high-level object wrappers, which cost more than HDF5 itself here (the check
    runs on every episode of every file a command opens).
    """
    import h5py

    out: dict[str, Any] = {}
    for raw in gid:
        obj = h5py.h5o.open(gid, raw)
        name = raw.decode()
        if isinstance(obj, h5py.h5d.DatasetID):
            out[name] = (obj.shape, obj.dtype)
        elif isinstance(obj, h5py.h5g.GroupID):
            out[name] = _tree(obj)
    return out


def _leaves(node: Any, prefix: str = "") -> list[tuple[str, tuple[tuple[int, ...], Any]]]:
    """(path below the node, (shape, dtype)) for every dataset of a ``_tree`` node, in name order."""
    if isinstance(node, tuple):
        return [(prefix, node)]
    found = []
    for k in sorted(node):
        found += _leaves(node[k], f"{prefix}/{k}" if prefix else k)
    return found


def agreement_problems(src: ManiSkillSource) -> list[Problem]:
    """Whether the ``.json`` and the ``.h5`` list the same episodes with the same number of actions.

    Reads only the ``.h5``'s group names and ``actions`` shapes (fast: readers that copy or stream episodes
    call it on open); ``structural_problems`` is the full check. A pair of files that agreed is remembered
    until either changes (``demokit.filecache``).
    """
    return _remembered_if_sound("agreement-problems", src, _agreement_problems)


def _remembered_if_sound(kind: str, src: ManiSkillSource, check) -> list[Problem]:
    """``check(src)``, skipped for a ``.h5``/``.json`` pair that passed it unchanged before (an empty list
    is remembered; problems never are)."""
    from demokit import filecache

    return filecache.cached(kind, [src.h5_path, src.json_path], lambda: check(src), keep=lambda p: not p)


def listing_problems(src: ManiSkillSource) -> list[Problem]:
    """Whether the ``.json`` and the ``.h5`` list the same episodes (unique ids, one group each).

    Reads only the ``.h5``'s root group names (about 1 ms for 1,000 episodes); readers that copy episodes
    check the length of each one they copy (``splits.files.check_selected``).
    """
    return _agreement_problems(src, lengths=False)


def _agreement_problems(src: ManiSkillSource, lengths: bool = True) -> list[Problem]:
    f = str(src.h5_path)
    probs: list[Problem] = []
    ids = src.ids
    if len(set(ids)) != len(ids):
        probs.append(Problem(f, "the .json lists an episode id more than once"))
    try:
        groups = {k for k in src.h5.keys() if k.startswith("traj_")}
        names = {src.group_name(i) for i in ids}
        for g in sorted(groups - names, key=_group_order):
            probs.append(Problem(f, f"group {g} is in the .h5 but not in the .json"))
        counts = src.action_counts() if lengths else {}
        for rec in src.records:
            name = src.group_name(rec.episode_id)
            if name not in groups:
                probs.append(Problem(f, f"in the .json but the .h5 has no group {name}", rec.episode_id))
                continue
            if lengths:
                probs += length_problems(src, [rec], counts)
    except (OSError, KeyError, RuntimeError) as e:
        probs.append(Problem(f, f"the .h5 cannot be read, truncated or corrupt ({e})"))
    return probs


def length_problems(
    src: ManiSkillSource, records: Iterable[EpisodeRecord], counts: dict[int, int | None] | None = None
) -> list[Problem]:
    """Each record's episode has an ``actions`` dataset with as many actions as the record says.

    ``counts`` are ``src.action_counts`` already read for these records (read here when not given).
    """
    records = list(records)
    if counts is None:
        counts = src.action_counts(r.episode_id for r in records)
    f = str(src.h5_path)
    probs: list[Problem] = []
    for rec in records:
        t = counts[rec.episode_id]
        if t is None:
            probs.append(Problem(f, "no 'actions' dataset", rec.episode_id))
        elif rec.elapsed_steps and int(rec.elapsed_steps) != t:
            msg = f"the .json says {rec.elapsed_steps} steps, the .h5 has {t} actions"
            probs.append(Problem(f, msg, rec.episode_id))
    return probs


def _group_order(name: str) -> int:
    tail = name.split("_")[1]
    return int(tail) if tail.isdigit() else -1


def data_problems(src: ManiSkillSource) -> list[Problem]:
    """NaN/Inf in any stored array (reads every episode)."""
    f = str(src.h5_path)
    probs: list[Problem] = []
    for rec in src.records:
        if src.group_name(rec.episode_id) not in src.h5:
            continue
        ep = src.read(rec)
        arrays = [("actions", ep.actions), ("rewards", ep.rewards)]
        for tree_name, tree in (("env_states", ep.env_states), ("obs", ep.obs)):
            if isinstance(tree, dict):
                arrays += [(f"{tree_name}/{n}", v) for n, v in iter_leaves(tree)]
            elif tree is not None:
                arrays.append((tree_name, tree))
        for name, arr in arrays:
            if arr is None or not np.issubdtype(np.asarray(arr).dtype, np.floating):
                continue
            bad = ~np.isfinite(arr)
            if bad.any():
                steps = np.unique(np.nonzero(bad)[0])
                probs.append(Problem(f, f"{name} has NaN/Inf at steps {_ranges(steps)}", rec.episode_id))
    return probs


def _ranges(steps: np.ndarray, most: int = 5) -> str:
    s = [int(x) for x in steps[:most]]
    return ", ".join(map(str, s)) + (f" (+{len(steps) - most} more)" if len(steps) > most else "")


def validate(path: Path | str, check_data: bool = True) -> list[Problem]:
    with ManiSkillSource(path) as src:
        probs = structural_problems(src)
        if check_data:
            probs += data_problems(src)
        return probs


def open_checked(path: Path | str, check_env: bool = True) -> ManiSkillSource:
    """Open a trajectory file, raising BadInput with the first structural problem."""
    src = ManiSkillSource(path)
    _raise_first(src, structural_problems(src, check_env=check_env))
    return src


def open_consistent(path: Path | str) -> ManiSkillSource:
    """Open a trajectory file whose ``.json`` and ``.h5`` agree (``agreement_problems``), else BadInput."""
    src = ManiSkillSource(path)
    _raise_first(src, agreement_problems(src))
    return src


def open_listed(path: Path | str) -> ManiSkillSource:
    """Open a trajectory file whose ``.json`` and ``.h5`` list the same episodes (``listing_problems``)."""
    src = ManiSkillSource(path)
    _raise_first(src, listing_problems(src))
    return src


def _raise_first(src: ManiSkillSource, probs: list[Problem]) -> None:
    if probs:
        src.close()
        more = f" (and {len(probs) - 1} more problems; run `demokit validate`)" if len(probs) > 1 else ""
        raise BadInput(probs[0].line() + more)
