"""The Episode: the one unit every source yields and every writer takes."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

# Nested dict of arrays, as ManiSkill stores env_states and dict observations.
ArrayTree = dict[str, Any]


@dataclasses.dataclass
class EpisodeRecord:
    """What the trajectory ``.json`` says about one episode, plus where it came from."""

    episode_id: int
    episode_seed: int | None
    reset_kwargs: dict[str, Any]
    control_mode: str
    elapsed_steps: int
    success: bool | None
    origin: dict[str, Any] | None = None  # {"file", "sha256", "episode_id", "episode_seed"} after merges
    extra: dict[str, Any] = dataclasses.field(
        default_factory=dict
    )  # other keys ManiSkill wrote ("info", ...)

    _KNOWN = frozenset(
        ("episode_id", "episode_seed", "reset_kwargs", "control_mode", "elapsed_steps", "success", "origin")
    )

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> EpisodeRecord:
        reset_kwargs = dict(d.get("reset_kwargs") or {})
        seed = d.get("episode_seed", reset_kwargs.get("seed"))
        if isinstance(seed, list):  # ManiSkill GPU sim writes a list of one seed per sub-env
            seed = seed[0] if len(seed) == 1 else seed
        return cls(
            episode_id=int(d["episode_id"]),
            episode_seed=None if seed is None else seed,
            reset_kwargs=reset_kwargs,
            control_mode=str(d.get("control_mode", "")),
            elapsed_steps=int(d.get("elapsed_steps", 0)),
            success=d.get("success"),
            origin=d.get("origin"),
            extra={k: v for k, v in d.items() if k not in cls._KNOWN},
        )

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "episode_id": self.episode_id,
            "episode_seed": self.episode_seed,
            "control_mode": self.control_mode,
            "elapsed_steps": self.elapsed_steps,
            "reset_kwargs": self.reset_kwargs,
        }
        if self.success is not None:
            d["success"] = self.success
        d.update(self.extra)
        if self.origin is not None:
            d["origin"] = self.origin
        return d


@dataclasses.dataclass
class Episode:
    """Arrays of one episode: T actions, T+1 env states / observations, T per-step flags."""

    record: EpisodeRecord
    actions: np.ndarray  # (T, A)
    env_states: ArrayTree | None = None  # leaves (T+1, ...)
    obs: np.ndarray | ArrayTree | None = None  # (T+1, D) flat, or a tree of (T+1, ...) leaves
    rewards: np.ndarray | None = None  # (T,)
    success: np.ndarray | None = None  # (T,) bool
    terminated: np.ndarray | None = None
    truncated: np.ndarray | None = None
    fail: np.ndarray | None = None
    extra: ArrayTree = dataclasses.field(default_factory=dict)  # other per-episode datasets, copied through

    @property
    def num_steps(self) -> int:
        return int(self.actions.shape[0])

    @property
    def episode_id(self) -> int:
        return self.record.episode_id

    def flat_obs(self) -> np.ndarray | None:
        """Observations as one (T+1, D) array (dict observations are flattened in stored order)."""
        if self.obs is None or isinstance(self.obs, np.ndarray):
            return self.obs
        return flatten_tree(self.obs) if any(True for _ in iter_leaves(self.obs)) else None

    def final_success(self) -> bool | None:
        if self.success is not None and len(self.success):
            return bool(self.success[-1])
        return self.record.success


def iter_leaves(tree: ArrayTree, prefix: str = ""):
    """(path, array) for each leaf of a nested dict, in insertion order; paths joined with '/'."""
    for k, v in tree.items():
        path = f"{prefix}/{k}" if prefix else k
        if isinstance(v, dict):
            yield from iter_leaves(v, path)
        else:
            yield path, v


def flatten_tree(tree: ArrayTree) -> np.ndarray:
    parts = []
    for _, v in iter_leaves(tree):
        a = np.asarray(v)
        parts.append(
            a.reshape(a.shape[0], -1).astype(np.float32) if a.ndim != 1 else a[:, None].astype(np.float32)
        )
    return np.concatenate(parts, axis=1)


def slice_tree(tree: ArrayTree, index) -> ArrayTree:
    """The same tree with every leaf indexed by ``index`` (e.g. ``t`` or a slice)."""
    return {k: slice_tree(v, index) if isinstance(v, dict) else v[index] for k, v in tree.items()}
