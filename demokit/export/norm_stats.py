"""Normalization statistics of export frames, in the keys and shapes of LeRobot's ``stats.json``.

``own``: each export's statistics over its own frames (what LeRobot computes). ``union``: one set computed
over every task's data of a layout and written into every export of that layout, so a shared field (e.g.
``agent/qpos``) is normalized one way in all of them.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable

import numpy as np

from demokit.formats.export_frames import ACTION, DONE, REWARD, SUCCESS, Frames
from demokit.layout import ENV_STATE, STATE

STATS_CHOICES = ("own", "union")
NUMERIC = (STATE, ENV_STATE, ACTION, REWARD, DONE, SUCCESS)
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS = ("q01", "q10", "q50", "q90", "q99")


def frames_key(frames: Frames) -> str:
    """Content key of one episode's frames (the same episode seen through two splits counts once)."""
    h = hashlib.sha1(frames.env_id.encode())
    for k in (STATE, ENV_STATE, ACTION):
        h.update(np.ascontiguousarray(frames.arrays[k]).tobytes())
    return h.hexdigest()


class StatsAccumulator:
    """Collects distinct episodes' numeric frames; ``stats()`` computes the statistics once over all."""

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
        """Per-dimension min/max/mean/std/count and the quantiles LeRobot's stats.json carries (exact,
        numpy, in float64; the same keys and shapes as ``lerobot.datasets.compute_stats``)."""
        out = {}
        for k, parts in self._parts.items():
            if not parts:
                continue
            # content order, so the same episodes give the same stats whatever order they came in
            arr = np.concatenate([a for _, a in sorted(parts, key=lambda p: p[0])], axis=0).astype(np.float64)
            out[k] = feature_stats(arr)
        return out


def feature_stats(arr: np.ndarray) -> dict[str, np.ndarray]:
    """Statistics of (N, D) samples, per dimension."""
    q = np.quantile(arr, QUANTILES, axis=0)
    d = {
        "min": arr.min(axis=0),
        "max": arr.max(axis=0),
        "mean": arr.mean(axis=0),
        "std": arr.std(axis=0),
        "count": np.array([arr.shape[0]]),
    }
    d.update({name: q[i] for i, name in enumerate(QUANTILE_KEYS)})
    return d


def stats_to_json(stats: dict[str, dict[str, np.ndarray]]) -> dict[str, dict[str, list]]:
    return {k: {s: np.asarray(v).tolist() for s, v in d.items()} for k, d in stats.items()}
