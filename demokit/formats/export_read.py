"""What LeRobot and zarr export readers share: the export's manifest, layout and episode records."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from demokit.episode import Episode, EpisodeRecord
from demokit.errors import BadInput
from demokit.layout import ENV_STATE, STATE, Layout
from demokit.manifest import Manifest
from demokit.names import LAYOUT_FILE, MANIFEST_FILE


class ExportMeta:
    """Manifest + layout of an export folder, and per-episode records rebuilt from the manifest."""

    def __init__(self, root: Path):
        self.root = Path(root)
        mpath, lpath = self.root / MANIFEST_FILE, self.root / LAYOUT_FILE
        self.manifest: Manifest | None = Manifest.read(mpath) if mpath.is_file() else None
        if lpath.is_file():
            self.layout: Layout | None = Layout.read(lpath)
        elif self.manifest is not None and "layout" in self.manifest.results:
            self.layout = Layout.from_dict(self.manifest.results["layout"])
        else:
            self.layout = None
        self.table: list[dict[str, Any]] = list(
            (self.manifest.results if self.manifest else {}).get("episode_table", [])
        )

    @property
    def env_ids(self) -> list[str]:
        if self.table:
            return list(dict.fromkeys(e["env_id"] for e in self.table))
        return self.layout.env_ids if self.layout else []

    def record(self, index: int, length: int) -> EpisodeRecord:
        """The source record of export episode ``index`` (id, seed, reset kwargs, origin, copy)."""
        if index < len(self.table):
            e = self.table[index]
            origin = dict(e.get("origin") or {})
            origin.update({"export_index": index, "copy": e.get("copy", 0), "copies": e.get("copies", 1)})
            return EpisodeRecord(
                episode_id=int(e["episode_id"]),
                episode_seed=e.get("episode_seed"),
                reset_kwargs=dict(e.get("reset_kwargs") or {}),
                control_mode=e.get("control_mode", ""),
                elapsed_steps=int(e.get("elapsed_steps", length)),
                success=e.get("success"),
                origin=origin,
                extra={"env_id": e["env_id"], "task": e.get("task"), "role": e.get("role", "data")},
            )
        return EpisodeRecord(index, None, {}, "", length, None, {"export_index": index}, {})

    def env_of(self, index: int) -> str | None:
        return self.table[index]["env_id"] if index < len(self.table) else None


class ExportSourceMixin:
    """What LeRobot and zarr export readers share: metadata read from the export's manifest and layout."""

    _meta: ExportMeta

    @property
    def layout(self) -> Layout | None:
        return self._meta.layout

    @property
    def manifest(self) -> Manifest | None:
        return self._meta.manifest

    @property
    def env_ids(self) -> list[str]:
        return self._meta.env_ids

    @property
    def env_id(self) -> str:
        ids = self.env_ids
        return ids[0] if len(ids) == 1 else ",".join(ids)

    def episodes(self, ids: Iterable[int] | None = None, **_kw) -> Iterator[Episode]:
        """Episodes in export order (ids are export indexes 0..N-1), read lazily."""
        for i in self.ids if ids is None else ids:
            if not 0 <= int(i) < len(self):
                raise BadInput(f"{self.root}: no episode {i} (export has {len(self)})")
            yield self.read(int(i))

    def __iter__(self) -> Iterator[Episode]:
        return self.episodes()


@dataclasses.dataclass(frozen=True)
class ExportFrames:
    """One export episode's columns as its reader found them (T frames each)."""

    state: np.ndarray
    env_state: np.ndarray
    actions: np.ndarray
    reward: np.ndarray
    done: np.ndarray
    success: np.ndarray
    images: dict[str, np.ndarray]


def make_episode(meta: ExportMeta, index: int, frames: ExportFrames) -> Episode:
    """An export episode as an Episode: obs = padded groups (+ cameras), T frames (no terminal obs);
    actions cut back to the task's own action size."""
    f = frames
    T = int(f.actions.shape[0])
    env_id = meta.env_of(index)
    check_frames(meta, index, env_id, {"action": f.actions, STATE: f.state, ENV_STATE: f.env_state},
                 {"reward": f.reward}, {"done": f.done, "success": f.success})  # fmt: skip
    rec = meta.record(index, T)
    actions = f.actions
    if meta.layout is not None and env_id in meta.layout.action_dims:
        actions = actions[:, : meta.layout.action_dims[env_id]]
    obs: dict[str, np.ndarray] = {STATE: f.state, ENV_STATE: f.env_state, **f.images}
    return Episode(
        record=rec,
        actions=actions,
        obs=obs,
        rewards=f.reward.reshape(T),
        success=f.success.reshape(T).astype(bool),
        terminated=None,
        truncated=None,
        extra={"done": f.done.reshape(T).astype(bool)},
    )


def check_frames(
    meta: ExportMeta,
    index: int,
    env_id: str | None,
    floats: dict[str, np.ndarray],
    steps: dict[str, np.ndarray],
    flags: dict[str, np.ndarray],
) -> None:
    """The schema check of one export episode (the export counterpart of ``demokit.schema``): 2-D float
    state/action columns of T frames and the layout's widths, float rewards and bool flags of T frames, no
    NaN or Inf. BadInput naming the export, the episode and the column."""
    where = f"{meta.root}: episode {index}"
    T = int(floats["action"].shape[0]) if floats["action"].ndim else 0
    lay = meta.layout
    want = {STATE: lay.sizes[STATE], ENV_STATE: lay.sizes[ENV_STATE]} if lay is not None else {}
    if lay is not None and env_id in lay.action_dims:
        want["action"] = lay.action_dim or lay.action_dims[env_id]
    for name, a in {**floats, **steps, **flags}.items():
        kinds = "b" if name in flags else "f"
        if a.dtype.kind not in kinds:
            raise BadInput(
                f"{where}: {name} has dtype {a.dtype}, expected {'bool' if kinds == 'b' else 'float'}"
            )
        per_frame = a.shape[1:] if name in floats else tuple(n for n in a.shape[1:] if n != 1)
        if (
            a.ndim == 0
            or a.shape[0] != T
            or (name in floats and a.ndim != 2)
            or (name not in floats and per_frame)
        ):
            raise BadInput(
                f"{where}: {name} has shape {a.shape}, expected {T} frames of {'a row' if name in floats else 'one value'}"
            )
        if name in want and a.shape[1] != want[name]:
            raise BadInput(f"{where}: {name} has {a.shape[1]} columns, the layout says {want[name]}")
        if kinds == "f" and not np.isfinite(a).all():
            rows = np.unique(np.nonzero(~np.isfinite(a))[0])[:5]
            raise BadInput(f"{where}: {name} has NaN/Inf at frames {', '.join(map(str, rows))}")
