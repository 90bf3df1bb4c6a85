"""Read ManiSkill3 trajectory files (``.h5`` + the ``.json`` beside it) as a lazy stream of Episodes."""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from demokit.episode import ArrayTree, Episode, EpisodeRecord
from demokit.errors import BadInput
from demokit.hashing import sha256_file

_STEP_FLAGS = ("success", "terminated", "truncated", "fail")


def trajectory_pair(path: Path | str) -> tuple[Path, Path]:
    """(h5, json) for a path naming either file, or a folder holding exactly one trajectory."""
    p = Path(path)
    if p.is_dir():
        h5s = sorted(p.glob("*.h5"))
        if len(h5s) != 1:
            raise BadInput(f"{p}: is a directory with {len(h5s)} .h5 files; name the trajectory file")
        p = h5s[0]
    if p.suffix not in (".h5", ".json"):
        raise BadInput(f"{p}: not a ManiSkill trajectory (expected a .h5 file with a .json beside it)")
    h5, js = p.with_suffix(".h5"), p.with_suffix(".json")
    if not h5.exists():
        raise BadInput(f"{h5}: no such file")
    if not h5.is_file():
        raise BadInput(f"{h5}: is not a file")
    if not js.is_file():
        raise BadInput(f"{h5}: the .json beside it ({js.name}) is missing")
    return h5, js


def read_env_info(path: Path | str) -> dict[str, Any]:
    """The ``env_info`` of a trajectory's ``.json`` (cheap: does not open the ``.h5``)."""
    _, js = trajectory_pair(path)
    return _load_json(js)["env_info"]


def _load_json(js: Path) -> dict[str, Any]:
    try:
        data = json.loads(js.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise BadInput(f"{js}: not valid JSON ({e.__class__.__name__}: {e})") from e
    if not isinstance(data, dict) or "env_info" not in data or "episodes" not in data:
        raise BadInput(f"{js}: not a ManiSkill trajectory .json (needs 'env_info' and 'episodes')")
    env_info = data["env_info"]
    if not isinstance(env_info, dict) or "env_id" not in env_info:
        raise BadInput(f"{js}: 'env_info' has no 'env_id'")
    if not isinstance(data["episodes"], list):
        raise BadInput(f"{js}: 'episodes' is not a list")
    for i, ep in enumerate(data["episodes"]):
        if not isinstance(ep, dict) or "episode_id" not in ep:
            raise BadInput(f"{js}: episode record {i} has no 'episode_id'")
    return data


def _open_h5(h5: Path):
    import h5py

    try:
        return h5py.File(h5, "r")
    except OSError as e:
        msg = str(e).split("(")[0].strip() or "unreadable"
        raise BadInput(f"{h5}: not a readable HDF5 file, truncated or corrupt ({msg})") from e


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
        self.meta = _load_json(self.json_path)
        self._h5 = None

    # --- metadata -------------------------------------------------------------------------
    @property
    def env_info(self) -> dict[str, Any]:
        return self.meta["env_info"]

    @property
    def env_id(self) -> str:
        return self.env_info["env_id"]

    @property
    def env_kwargs(self) -> dict[str, Any]:
        return self.env_info.get("env_kwargs", {})

    @property
    def control_mode(self) -> str:
        eps = self.meta["episodes"]
        return self.env_kwargs.get("control_mode") or (eps[0].get("control_mode", "") if eps else "")

    @property
    def obs_mode(self) -> str:
        return self.env_kwargs.get("obs_mode", "none")

    @property
    def sim_backend(self) -> str:
        return self.env_kwargs.get("sim_backend", "auto")

    @property
    def max_episode_steps(self) -> int | None:
        return self.env_info.get("max_episode_steps")

    @cached_property
    def records(self) -> list[EpisodeRecord]:
        return [EpisodeRecord.from_json(ep) for ep in self.meta["episodes"]]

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

    def read(self, record: EpisodeRecord, with_obs: bool = True, with_states: bool = True) -> Episode:
        name = self.group_name(record.episode_id)
        if name not in self.h5:
            raise BadInput(
                f"{self.h5_path}: episode {record.episode_id} is in the .json but has no group {name}"
            )
        g = self.h5[name]
        try:
            data = read_tree(g)
        except (OSError, KeyError, RuntimeError) as e:
            raise BadInput(f"{self.h5_path}: episode {record.episode_id} cannot be read ({e})") from e
        if "actions" not in data:
            raise BadInput(f"{self.h5_path}: {name} has no 'actions'")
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
                raise BadInput(f"{self.json_path}: no episode {i}")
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
                out[i] = int(h5py.h5d.open(fid, f"{self.group_name(i)}/actions".encode()).shape[0])
            except KeyError:
                out[i] = None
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
