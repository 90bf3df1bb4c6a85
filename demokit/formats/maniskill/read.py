"""Read ManiSkill3 trajectory files (``.h5`` + the ``.json`` beside it) as a lazy stream of Episodes."""

from __future__ import annotations

import dataclasses
import json
from collections import Counter
from collections.abc import Iterable, Iterator
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from demokit.envfacts import env_facts
from demokit.envmodes import check_control_mode
from demokit.episode import ArrayTree, Episode, EpisodeRecord
from demokit.errors import BadInput
from demokit.formats.maniskill.header import TrajectoryHeader, parse_header
from demokit.hashing import sha256_file
from demokit.outpaths import shown
from demokit.schema import FileSchema, Leaf, episode_problems, file_schema
from demokit.sim import check_env_id

_STEP_FLAGS = ("success", "terminated", "truncated", "fail")


def trajectory_pair(path: Path | str) -> tuple[Path, Path]:
    """(h5, json) for a path naming either file, or a folder holding exactly one trajectory."""
    p = Path(path)
    if p.is_dir():
        h5s = sorted(p.glob("*.h5"))
        if len(h5s) != 1:
            raise BadInput(f"{shown(p)}: is a directory with {len(h5s)} .h5 files; name the trajectory file")
        p = h5s[0]
    if p.suffix not in (".h5", ".json"):
        raise BadInput(f"{shown(p)}: not a ManiSkill trajectory (expected a .h5 file with a .json beside it)")
    h5, js = p.with_suffix(".h5"), p.with_suffix(".json")
    if not h5.exists():
        raise BadInput(f"{shown(h5)}: no such file")
    if not h5.is_file():
        raise BadInput(f"{shown(h5)}: is not a file")
    if not js.is_file():
        raise BadInput(f"{shown(h5)}: the .json beside it ({js.name}) is missing")
    return h5, js


def read_env_info(path: Path | str) -> dict[str, Any]:
    """The ``env_info`` of a trajectory's ``.json`` (cheap: does not open the ``.h5``)."""
    _, js = trajectory_pair(path)
    return _load_json(js)["env_info"]


def _load_json(js: Path) -> dict[str, Any]:
    """The ``.json`` as loaded, once its shape and JSON types are checked (``header.parse_header``)."""
    return _load(js)[0]


def _load(js: Path) -> tuple[dict[str, Any], TrajectoryHeader]:
    try:
        data = json.loads(js.read_bytes())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise BadInput(f"{shown(js)}: not valid JSON ({e.__class__.__name__}: {e})") from e
    return data, parse_header(js, data)


def _open_h5(h5: Path):
    import h5py

    try:
        return h5py.File(h5, "r")
    except OSError as e:
        msg = str(e).split("(")[0].strip() or "unreadable"
        raise BadInput(f"{shown(h5)}: not a readable HDF5 file, truncated or corrupt ({msg})") from e


def _h5py():
    import h5py

    return h5py


def _node(obj: Any, data: bool) -> Any:
    """A low-level HDF5 object as a tree: groups as dicts, datasets as arrays (``data``) or ``Leaf``.

    One ``H5Ovisit`` lists a group's members (cheaper than opening each member to ask what it is).
    """
    import h5py

    if isinstance(obj, h5py.h5d.DatasetID):
        return _dataset(obj, data)
    if not isinstance(obj, h5py.h5g.GroupID):
        return Leaf((), np.dtype("V1"))
    found: list[tuple[bytes, int]] = []
    h5py.h5o.visit(obj, lambda name, info: found.append((name, info.type)), info=True)
    root: dict[str, Any] = {}
    for name, kind in found:
        if name == b".":
            continue
        *parents, last = name.decode().split("/")
        node = root
        for p in parents:
            node = node.setdefault(p, {})
        if kind == h5py.h5o.TYPE_GROUP:
            node.setdefault(last, {})
        elif kind == h5py.h5o.TYPE_DATASET:
            node[last] = _dataset(h5py.h5d.open(obj, name), data)
        else:
            node[last] = Leaf((), np.dtype("V1"))
    return root


def _dataset(d: Any, data: bool) -> Any:
    import h5py

    leaf = Leaf(tuple(d.shape), d.dtype)
    if not data or leaf.dtype.kind != "f":  # only float data can hold NaN/Inf
        return leaf
    arr = np.empty(leaf.shape, dtype=leaf.dtype)
    d.read(h5py.h5s.ALL, h5py.h5s.ALL, arr)
    return arr


def read_tree(group) -> ArrayTree:
    """A nested h5py group as a dict of numpy arrays, in stored order."""
    import h5py

    out: ArrayTree = {}
    for k, v in group.items():
        out[k] = read_tree(v) if isinstance(v, h5py.Group) else v[()]
    return out


class ManiSkillSource:
    """One ManiSkill trajectory file. Iterating yields Episodes in the ``.json``'s order, read lazily."""

    format = "maniskill"

    def __init__(self, path: Path | str):
        self.h5_path, self.json_path = trajectory_pair(path)
        self.meta, self.header = _load(self.json_path)
        self._h5 = None

    # --- metadata -------------------------------------------------------------------------
    @property
    def env_info(self) -> dict[str, Any]:
        return self.meta["env_info"]

    @property
    def env_id(self) -> str:
        return self.header.env_id

    @property
    def env_kwargs(self) -> dict[str, Any]:
        return self.header.env_kwargs

    @property
    def control_mode(self) -> str:
        return self.header.control_mode

    @property
    def obs_mode(self) -> str:
        return self.header.obs_mode

    @property
    def sim_backend(self) -> str:
        return self.header.sim_backend

    @property
    def max_episode_steps(self) -> int | None:
        return self.header.max_episode_steps

    @cached_property
    def records(self) -> list[EpisodeRecord]:
        return list(self.header.records)

    @cached_property
    def sha256(self) -> str:
        return sha256_file(self.h5_path)

    @property
    def ids(self) -> list[int]:
        return [r.episode_id for r in self.records]

    def __len__(self) -> int:
        return len(self.records)

    # --- data -----------------------------------------------------------------------------
    @property
    def h5(self):
        if self._h5 is None:
            self._h5 = _open_h5(self.h5_path)
        return self._h5

    def close(self) -> None:
        if self._h5 is not None:
            self._h5.close()
            self._h5 = None

    def __enter__(self) -> ManiSkillSource:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def group_name(self, episode_id: int) -> str:
        return f"traj_{episode_id}"

    @cached_property
    def schema(self) -> FileSchema:
        """What every episode must look like (``demokit.schema``): the header's obs mode, the file's action
        size (``action_size``), and the dtypes and per-step shapes of the first episode of that size."""
        dim, whence = self.action_size()
        widths = self.action_widths() if dim is not None else {}
        ref = next((i for i in self.ids if widths.get(i) == dim), self.ids[0] if self.ids else None)
        tree = self.read_group(ref, data=False) if ref is not None else None
        tree = tree if isinstance(tree, dict) else None
        return file_schema(self.obs_mode, self.control_mode, tree, ref, dim, whence)

    def action_size(self) -> tuple[int | None, str]:
        """(the file's action size, where it comes from): the env's controller under the file's control
        mode (its metadata, ``demokit.envfacts``), else the width most episodes' actions have (naming the
        disagreement); (None, "") where neither says."""

        try:
            check_env_id(self.env_id)
            check_control_mode(self.env_id, self.control_mode)
            return env_facts(
                self.env_id, self.control_mode
            ).action_dim, f"{self.env_id} under {self.control_mode}"
        except BadInput:
            pass
        counts = Counter(w for w in self.action_widths().values() if w is not None)
        if not counts:
            return None, ""
        (dim, n), total = counts.most_common(1)[0], sum(counts.values())
        return dim, (f"the width of {n} of {total} episodes" if n < total else "")

    def action_widths(self) -> dict[int, int | None]:
        """{episode id: columns of its 2-D ``actions``, or None}, from the ``.h5`` headers alone."""
        import h5py

        out: dict[int, int | None] = {}
        for i in self.ids:
            try:
                shape = h5py.h5d.open(self.h5.id, f"{self.group_name(i)}/actions".encode()).shape
            except (KeyError, ValueError, TypeError):
                shape = None
            out[i] = int(shape[1]) if shape is not None and len(shape) == 2 else None
        return out

    def expect_action_dim(self, dim: int, what: str) -> None:
        """Pin the schema's action size to the env's own (``what`` names it), BadInput if the file differs."""
        have = self.schema.action_dim
        if have is not None and have != dim:
            first = self.schema.first_id
            raise BadInput(
                f"{shown(self.h5_path)}: episode {first}: actions have {have} columns, {what} takes {dim}"
            )
        self.schema = dataclasses.replace(self.schema, action_dim=dim)

    def read_group(self, episode_id: int, data: bool) -> Any:
        """An episode group as a tree of arrays (``data``) or of ``schema.Leaf`` headers; None when absent.

        HDF5's low-level calls: h5py's high-level wrappers cost more than HDF5 itself here (the schema check
        runs on every episode a command copies or reads).
        """
        import h5py

        try:
            obj = h5py.h5o.open(self.h5.id, self.group_name(episode_id).encode())
        except (KeyError, ValueError):  # h5py's low level reports a missing object as ValueError
            return None
        return _node(obj, data)

    def check(self, record: EpisodeRecord, tree: Any) -> None:
        """BadInput with the first schema problem of one episode's tree (``demokit.schema``)."""
        probs = episode_problems(self.schema, record, tree)
        if probs:
            more = f" (and {len(probs) - 1} more; run `demokit validate`)" if len(probs) > 1 else ""
            raise BadInput(f"{shown(self.h5_path)}: episode {record.episode_id}: {probs[0]}{more}")

    def read(self, record: EpisodeRecord, with_obs: bool = True, with_states: bool = True) -> Episode:
        name = self.group_name(record.episode_id)
        if name not in self.h5:
            raise BadInput(
                f"{shown(self.h5_path)}: episode {record.episode_id} is in the .json but has no group {name}"
            )
        g = self.h5[name]
        try:
            data = read_tree(g) if isinstance(g, _h5py().Group) else g
        except (OSError, KeyError, RuntimeError) as e:
            raise BadInput(f"{shown(self.h5_path)}: episode {record.episode_id} cannot be read ({e})") from e
        self.check(record, data)
        ep = Episode(
            record=record,
            actions=data.pop("actions"),
            env_states=data.pop("env_states", None) if with_states else None,
            obs=data.pop("obs", None) if with_obs else None,
            rewards=data.pop("rewards", None),
        )
        for flag in _STEP_FLAGS:
            setattr(ep, flag, data.pop(flag, None))
        data.pop("env_states", None)
        data.pop("obs", None)
        ep.extra = data
        return ep

    def episodes(self, ids: Iterable[int] | None = None, **kw) -> Iterator[Episode]:
        """Episodes in ``.json`` order, or in the order of ``ids``."""
        by_id = {r.episode_id: r for r in self.records}
        for i in self.ids if ids is None else ids:
            if i not in by_id:
                raise BadInput(f"{shown(self.json_path)}: no episode {i}")
            yield self.read(by_id[i], **kw)

    def __iter__(self) -> Iterator[Episode]:
        return self.episodes()

    def obs_shapes(self) -> dict[str, tuple[int, ...]]:
        """Stored observation keys and their per-step shapes (from the first episode)."""
        if not self.records:
            return {}
        g = self.h5.get(self.group_name(self.records[0].episode_id))
        if g is None or "obs" not in g:
            return {}
        import h5py

        obs = g["obs"]
        if isinstance(obs, h5py.Dataset):
            return {"obs": tuple(obs.shape[1:])}
        out: dict[str, tuple[int, ...]] = {}
        obs.visititems(
            lambda n, o: out.__setitem__(n, tuple(o.shape[1:])) if isinstance(o, h5py.Dataset) else None
        )
        return out

    def action_counts(self, ids: Iterable[int] | None = None) -> dict[int, int | None]:
        """{episode id: number of stored actions, or None where the group or its actions are missing}, for
        ``ids`` (default: every episode).

        Uses HDF5's low-level dataset open (about 100x cheaper per episode than h5py's group lookups; still
        ~30 us per episode, HDF5's own object-header reads).
        """
        import h5py

        fid = self.h5.id
        out: dict[int, int | None] = {}
        for i in self.ids if ids is None else ids:
            try:
                shape = h5py.h5d.open(fid, f"{self.group_name(i)}/actions".encode()).shape
            except (KeyError, ValueError, TypeError):  # no such dataset, or the group is not a group
                out[i] = None
                continue
            out[i] = int(shape[0]) if shape else None
        return out

    def lengths(self) -> np.ndarray:
        """Number of actions per episode, read from the ``.h5`` shapes (no data loaded)."""
        counts = self.action_counts()
        return np.asarray(
            [
                counts[r.episode_id] if counts[r.episode_id] is not None else r.elapsed_steps
                for r in self.records
            ],
            dtype=np.int64,
        )
