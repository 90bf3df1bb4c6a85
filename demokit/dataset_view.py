"""One view of any dataset demokit reads (ManiSkill ``.h5``, LeRobot export, zarr export) for audit/viz/cards.

``DatasetView`` opens the path with ``demokit.registry.open_source`` and names every stored dimension by the
Layout (``layout.json`` beside an export, else the task's own layout): actions by the controller
(``ee.dx`` ... ``gripper``), observation groups by field (``agent/qpos.3``), ManiSkill env states by
actor (``actors/cube/p.x``). Padded dimensions are dropped (they are exactly zero by construction).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from demokit.action_spec import action_spec
from demokit.episode import Episode, iter_leaves
from demokit.errors import BadInput
from demokit.layout import ENV_STATE, GROUPS, PAD, STATE, Layout, group_of, layout_for
from demokit.manifest import Manifest, manifest_beside
from demokit.names import LAYOUT_FILE
from demokit.registry import open_source
from demokit.sim import env_spec

ACTION = "action"
ENV_STATES = "env_states"
_POSE = ("p.x", "p.y", "p.z", "q.w", "q.x", "q.y", "q.z")
_VEL = ("v.x", "v.y", "v.z", "w.x", "w.y", "w.z")
_STATIC_ACTORS = ("table", "ground", "workspace")
_EE_FIELDS = ("extra/tcp_pose", "extra/ee_pose")
_OBJ_FIELDS = ("extra/obj_pose", "extra/cube_pose", "extra/goal_pos", "extra/goal_pose")


@dataclasses.dataclass
class Series:
    """Named columns of one group: ``values`` is (N, len(names))."""

    names: list[str]
    values: np.ndarray

    def column(self, name: str) -> np.ndarray:
        return self.values[:, self.names.index(name)]


@dataclasses.dataclass
class EpisodeView:
    """One episode's arrays, named: T actions, T+1 states, T rewards/success flags."""

    episode_id: int
    seed: Any
    env_id: str
    actions: Series  # (T, A)
    groups: dict[str, Series]  # observation.state / observation.environment_state / env_states, (T+1, k)
    rewards: np.ndarray | None  # (T,)
    success: np.ndarray | None  # (T,)
    ee: np.ndarray | None  # (T+1, 3) end-effector (TCP) positions
    objects: dict[str, np.ndarray]  # name -> (T+1, 3) positions of objects and goals
    images: dict[str, np.ndarray]  # camera -> (T+1, H, W, C) uint8
    robot_qpos: np.ndarray | None  # (T+1, n) joint positions, for motion when no TCP pose is stored
    robot_root: np.ndarray | None = None  # (T+1, 7) robot base pose (p, q wxyz) from env states
    episode: Episode | None = None
    source_id: int | None = None  # the source file's episode id (exports number episodes 0..N-1)
    copy: int = 0  # > 0: a deliberate repeat of an episode (export mixtures)

    @property
    def num_steps(self) -> int:
        return int(self.actions.values.shape[0])

    @property
    def num_states(self) -> int:
        """States held: T+1 from ManiSkill files, T from exports (their terminal observation is dropped)."""
        held = [len(s.values) for s in self.groups.values()]
        return min(max(held), self.num_steps + 1) if held else self.num_steps + 1

    def motion(self) -> np.ndarray | None:
        """What moves when the robot moves: TCP positions, else joint positions."""
        return self.ee if self.ee is not None else self.robot_qpos


def env_state_names(key: str, width: int) -> list[str]:
    """Per-dimension names of a ManiSkill env-state leaf (actors: pose + velocity; articulations: + q, qd)."""
    base = [*_POSE, *_VEL]
    if width == len(base):
        return [f"{key}/{n}" for n in base]
    if width > len(base) and (width - len(base)) % 2 == 0:
        n = (width - len(base)) // 2
        return (
            [f"{key}/{s}" for s in base]
            + [f"{key}/qpos.{i}" for i in range(n)]
            + [f"{key}/qvel.{i}" for i in range(n)]
        )
    return [f"{key}/{i}" for i in range(width)]


def _flat(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a)
    return a.reshape(a.shape[0], -1) if a.ndim != 1 else a[:, None]


@dataclasses.dataclass
class _EnvStates:
    """What stored env states tell: every leaf as named columns, moving actors' positions, the robot's joint
    positions and base pose (the first articulation with joints)."""

    series: Series | None = None
    objects: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    qpos: np.ndarray | None = None
    root: np.ndarray | None = None

    @classmethod
    def parse(cls, env_states: Any) -> _EnvStates:
        out = cls()
        if not (isinstance(env_states, dict) and env_states):
            return out
        names, cols = [], []
        for key, leaf in iter_leaves(env_states):
            flat = _flat(leaf).astype(np.float64)
            names += env_state_names(key, flat.shape[1])
            cols.append(flat)
            kind, _, name = key.partition("/")
            if kind == "actors" and flat.shape[1] >= 3 and not any(s in name for s in _STATIC_ACTORS):
                out.objects[name] = flat[:, :3]
            if kind == "articulations" and flat.shape[1] > 13 and out.qpos is None:
                out.qpos = flat[:, 13 : 13 + (flat.shape[1] - 13) // 2]
                out.root = flat[:, :7]
        out.series = Series(names, np.concatenate(cols, axis=1))
        return out


def _ee_and_objects(groups: dict[str, Series]) -> tuple[np.ndarray | None, dict[str, np.ndarray]]:
    """The end-effector path and object positions named in the observation groups (not the env states)."""
    ee = None
    objects: dict[str, np.ndarray] = {}
    for g, s in groups.items():
        if g == ENV_STATES:
            continue
        for f in _EE_FIELDS:
            if ee is None and f"{f}.0" in s.names:
                i = s.names.index(f"{f}.0")
                ee = s.values[:, i : i + 3]
        for f in _OBJ_FIELDS:
            if f"{f}.0" in s.names:
                i = s.names.index(f"{f}.0")
                name = f.split("/")[-1].replace("_pose", "").replace("_pos", "")
                objects["object" if name in ("obj", "cube") else name] = s.values[:, i : i + 3]
    return ee, objects


class DatasetView:
    """A dataset path opened for reading, with its env, control mode, step limit, layout and manifest."""

    def __init__(self, path: Path | str):

        self.path = Path(path)
        self.src = open_source(self.path)
        self.format = getattr(self.src, "format", "maniskill")
        self.manifest: Manifest | None = self._manifest()
        self.env_ids = self._env_ids()
        self.layout = self._layout()

    # --- metadata -------------------------------------------------------------------------
    def _manifest(self) -> Manifest | None:
        m = getattr(self.src, "manifest", None)
        if isinstance(m, Manifest):
            return m
        if isinstance(m, dict):
            return Manifest.from_dict(m)
        try:
            return manifest_beside(self.path)
        except BadInput:
            return None

    def _env_ids(self) -> list[str]:
        ids = getattr(self.src, "env_ids", None)
        if ids:
            return list(ids)
        env_id = getattr(self.src, "env_id", None)
        if not env_id:
            raise BadInput(f"{self.path}: the dataset does not say which env it was recorded in")
        return [env_id]

    def _layout(self) -> Layout:
        lay = getattr(self.src, "layout", None)
        if isinstance(lay, Layout):
            return lay

        folder = self.path if self.path.is_dir() else self.path.parent
        if (folder / LAYOUT_FILE).is_file():
            return Layout.read(folder / LAYOUT_FILE)
        return layout_for(self.env_ids)

    @property
    def env_id(self) -> str:
        return self.env_ids[0]

    @property
    def control_mode(self) -> str:
        mode = getattr(self.src, "control_mode", None)
        if not mode and self.manifest is not None:
            export = self.manifest.find("export")
            mode = (export.results.get("control_mode") if export else None) or self.manifest.parameters.get(
                "control_mode"
            )
        return str(mode or "")

    @property
    def max_episode_steps(self) -> int | None:
        limit = getattr(self.src, "max_episode_steps", None)
        if limit is None:
            limit = env_spec(self.env_id)["max_episode_steps"]
        return None if limit is None else int(limit)

    @property
    def records(self):
        return self.src.records

    @property
    def ids(self) -> list[int]:
        return list(self.src.ids)

    def sha256(self) -> str | None:
        return getattr(self.src, "sha256", None)

    def action_spec(self):

        return action_spec(self.env_id, self.control_mode)

    def close(self) -> None:
        close = getattr(self.src, "close", None)
        if close is not None:
            close()

    def __enter__(self) -> DatasetView:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- episodes -------------------------------------------------------------------------
    def episodes(self, ids: Iterable[int] | None = None) -> Iterator[EpisodeView]:
        for ep in self.src.episodes(ids):
            yield self.view(ep)

    def view(self, ep: Episode) -> EpisodeView:
        env_id = str(ep.record.extra.get("env_id") or self.env_id)
        try:
            names = self.action_spec().names if self.control_mode else None
        except BadInput:
            names = None
        a = np.asarray(ep.actions)
        if names is None or len(names) != a.shape[1]:
            names = [str(i) for i in range(a.shape[1])]
        groups, images = self._obs_groups(env_id, ep.obs)
        robot = _EnvStates.parse(ep.env_states)
        if robot.series is not None:
            groups[ENV_STATES] = robot.series
        ee, objects = _ee_and_objects(groups)
        objects = objects or robot.objects
        qpos = robot.qpos
        if qpos is None and STATE in groups:
            s = groups[STATE]
            cols = [i for i, n in enumerate(s.names) if n.startswith("agent/qpos.")]
            qpos = s.values[:, cols] if cols else None
        origin = ep.record.origin or {}
        index = origin.get("export_index")
        return EpisodeView(
            episode_id=int(index) if index is not None else ep.episode_id,
            source_id=ep.episode_id,
            copy=int(origin.get("copy", 0) or 0),
            seed=ep.record.episode_seed,
            env_id=env_id,
            actions=Series(names, a),
            groups=groups,
            rewards=None if ep.rewards is None else np.asarray(ep.rewards).reshape(-1),
            success=None if ep.success is None else np.asarray(ep.success).reshape(-1).astype(bool),
            ee=ee,
            objects=objects,
            images=images,
            robot_qpos=qpos,
            robot_root=robot.root,
            episode=ep,
        )

    def _obs_groups(self, env_id: str, obs: Any) -> tuple[dict[str, Series], dict[str, np.ndarray]]:
        groups: dict[str, Series] = {}
        images: dict[str, np.ndarray] = {}
        if obs is None:
            return groups, images
        if isinstance(obs, np.ndarray):
            task = self.layout.tasks.get(env_id)
            if task is None or obs.shape[-1] != task.size:
                groups["obs"] = Series([f"obs.{i}" for i in range(obs.shape[-1])], _flat(obs))
                return groups, images
            packed = self.layout.pack(env_id, obs)
            for g in GROUPS:
                groups[g] = self._named(env_id, g, packed[g])
            return groups, images
        padded = {g: obs[g] for g in GROUPS if isinstance(obs.get(g), np.ndarray)}
        for g, arr in padded.items():
            groups[g] = self._named(env_id, g, _flat(arr))
        cols: dict[str, tuple[list[str], list[np.ndarray]]] = {}
        for key, leaf in iter_leaves(obs):
            arr = np.asarray(leaf)
            if key in padded:
                continue
            if arr.ndim == 4 and arr.shape[-1] in (1, 3, 4):
                images[key] = arr
                continue
            if key.startswith(("sensor_param", "sensor_data")) or arr.ndim > 2:
                continue
            g = group_of(key)
            names, parts = cols.setdefault(g, ([], []))
            flat = _flat(arr).astype(np.float64)
            names += [f"{key}.{i}" for i in range(flat.shape[1])]
            parts.append(flat)
        for g, (names, parts) in cols.items():
            groups.setdefault(g, Series(names, np.concatenate(parts, axis=1)))
        return groups, images

    def _names(self, env_id: str, group: str) -> list[str]:
        """Per-dimension names of a padded group: the episode's task, or the union of the dataset's tasks
        (so that every episode of a multi-task export has the same series)."""
        present = [e for e in self.env_ids if e in self.layout.tasks]
        if len(present) <= 1 or env_id not in present:
            return self.layout.task_dim_names(env_id, group)
        per_task = [self.layout.task_dim_names(e, group) for e in present]
        out = []
        for i in range(len(per_task[0])):
            filled = list(dict.fromkeys(n[i] for n in per_task if n[i] != PAD))
            out.append("|".join(filled) if filled else PAD)
        return out

    def _named(self, env_id: str, group: str, arr: np.ndarray) -> Series:
        try:
            names = self._names(env_id, group)
        except BadInput:
            names = []
        if len(names) != arr.shape[1]:
            return Series([f"{group}.{i}" for i in range(arr.shape[1])], arr.astype(np.float64))
        keep = [i for i, n in enumerate(names) if n != PAD]
        return Series([names[i] for i in keep], np.asarray(arr, dtype=np.float64)[:, keep])


__all__ = ["ACTION", "ENV_STATES", "ENV_STATE", "STATE", "DatasetView", "EpisodeView", "Series"]
