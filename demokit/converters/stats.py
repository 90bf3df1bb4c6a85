"""Normalization statistics of export frames, computed with LeRobot's own statistics code.

``own``: each export's statistics over its own frames (what LeRobot computes). ``union``: one set computed
over every task's data of a layout and written into every export of that layout, so a shared field (e.g.
``agent/qpos``) is normalized one way in all of them.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable

import numpy as np

from demokit.converters.frames import ACTION, DONE, REWARD, SUCCESS, Frames
from demokit.layout import ENV_STATE, STATE

STATS_CHOICES = ("own", "union")
NUMERIC = (STATE, ENV_STATE, ACTION, REWARD, DONE, SUCCESS)


def frames_key(frames: Frames) -> str:
    """Content key of one episode's frames (the same episode seen through two splits counts once)."""
    h = hashlib.sha1(frames.env_id.encode())
    for k in (STATE, ENV_STATE, ACTION):
        h.update(np.ascontiguousarray(frames.arrays[k]).tobytes())
    return h.hexdigest()


class StatsAccumulator:
    """Collects distinct episodes' numeric frames; ``stats()`` runs LeRobot's get_feature_stats once."""

    def __init__(self) -> None:
        self._parts: dict[str, list[tuple[str, np.ndarray]]] = {k: [] for k in NUMERIC}
        self._seen: set[str] = set()
        self.episodes = 0
        self.frames = 0
        self.env_ids: dict[str, int] = {}

    def add(self, frames: Frames) -> None:
        key = frames_key(frames)
        if key in self._seen:
            return
        self._seen.add(key)
        for k in NUMERIC:
            a = frames.arrays[k]
            self._parts[k].append((key, a.reshape(a.shape[0], -1)))
        self.episodes += 1
        self.frames += frames.length
        self.env_ids[frames.env_id] = self.env_ids.get(frames.env_id, 0) + 1

    def extend(self, many: Iterable[Frames]) -> None:
        for f in many:
            self.add(f)

    def stats(self) -> dict[str, dict[str, np.ndarray]]:
        from lerobot.datasets.compute_stats import get_feature_stats

        out = {}
        for k, parts in self._parts.items():
            if not parts:
                continue
            # content order, so the same episodes give the same stats whatever order they came in
            arr = np.concatenate([a for _, a in sorted(parts, key=lambda p: p[0])], axis=0)
            if arr.dtype == bool:
                arr = arr.astype(np.float32)
            out[k] = get_feature_stats(arr, axis=0, keepdims=arr.ndim == 1)
        return out


def stats_to_json(stats: dict[str, dict[str, np.ndarray]]) -> dict[str, dict[str, list]]:
    return {k: {s: np.asarray(v).tolist() for s, v in d.items()} for k, d in stats.items()}
