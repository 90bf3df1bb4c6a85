"""Write export frames as a Diffusion Policy replay buffer (zarr format 2, numcodecs Blosc).

On-disk layout (the store is the export folder itself, so ``ReplayBuffer.copy_from_path(out)`` opens it)::

    .zgroup
    data/state           (N, 18 + De) float32   Layout.pack_vector: observation.state then environment_state
    data/action          (N, A) float32         padded to the layout's action size
    data/reward          (N,) float32
    data/done            (N,) bool
    data/success         (N,) bool
    data/<camera>        (N, H, W, 3) uint8     e.g. data/base_camera (files with cameras)
    data/<camera>_depth  (N, H, W, 1) int16     depth in millimetres, as ManiSkill stores it (rgbd, sensor_data)
    meta/episode_ends    (E,) int64             end index (exclusive) of each episode in data/*

The root and every array carry fps, env ids, control mode, the layout and (per array) dimension names in
their ``.zattrs`` (``ZarrWriter.describe``). Arrays are chunked along time only; frames are buffered in memory and appended in large blocks.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from demokit.errors import BadInput
from demokit.formats.export_frames import ACTION, DONE, REWARD, SUCCESS, Frames
from demokit.layout import ENV_STATE, STATE

CHUNK_BYTES = 1 << 21  # ~2 MiB per chunk (Diffusion Policy's ReplayBuffer aims at the same order)
FLUSH_BYTES = 1 << 26  # append to the store every ~64 MiB of buffered frames
KEYS = {"state": None, "action": ACTION, "reward": REWARD, "done": DONE, "success": SUCCESS}


def compressor(image: bool = False):
    from numcodecs import Blosc

    return Blosc(cname="zstd" if not image else "lz4", clevel=3 if not image else 5, shuffle=Blosc.BITSHUFFLE)


def time_chunks(row_shape: tuple[int, ...], dtype: np.dtype) -> tuple[int, ...]:
    row = int(np.prod(row_shape, dtype=np.int64)) * np.dtype(dtype).itemsize
    return (max(1, CHUNK_BYTES // max(row, 1)), *row_shape)


class ZarrWriter:
    """A replay-buffer store at ``root`` (an existing empty folder or a new path)."""

    format = "zarr"

    def __init__(self, root: Path | str):
        import zarr

        self.root = Path(root)
        self.group = zarr.open_group(str(self.root), mode="w", zarr_format=2)
        self.data = self.group.require_group("data")
        self.meta = self.group.require_group("meta")
        self._buf: dict[str, list[np.ndarray]] = {}
        self._buf_bytes = 0
        self._arrays: dict = {}
        self.ends: list[int] = []
        self.frames = 0
        self.episodes = 0

    def _rows(self, frames: Frames) -> dict[str, np.ndarray]:
        a = frames.arrays
        rows = {"state": np.concatenate([a[STATE], a[ENV_STATE]], axis=1).astype(np.float32)}
        for name, key in KEYS.items():
            if key is not None:
                rows[name] = a[key]
        for cam, img in frames.images.items():  # rgb uint8, depth int16 (as ManiSkill stores them)
            rows[cam] = np.ascontiguousarray(img)
        return rows

    def write(self, frames: Frames) -> None:
        rows = self._rows(frames)
        if self._arrays and set(rows) != set(self._arrays):
            raise BadInput(
                f"episode {self.episodes} has keys {sorted(rows)} but the store has {sorted(self._arrays)}"
            )
        for k, v in rows.items():
            if k not in self._arrays:
                self._arrays[k] = self.data.create_array(
                    k,
                    shape=(0, *v.shape[1:]),
                    dtype=v.dtype,
                    chunks=time_chunks(v.shape[1:], v.dtype),
                    compressors=compressor(image=v.ndim == 4),
                    config={"write_empty_chunks": True},  # every chunk on disk: readers check that they are
                )
            self._buf.setdefault(k, []).append(v)
            self._buf_bytes += v.nbytes
        self.frames += frames.length
        self.episodes += 1
        self.ends.append(self.frames)
        if self._buf_bytes >= FLUSH_BYTES:
            self._flush()

    def _flush(self) -> None:
        for k, parts in self._buf.items():
            if parts:
                self._arrays[k].append(np.concatenate(parts, axis=0), axis=0)
        self._buf = {k: [] for k in self._buf}
        self._buf_bytes = 0

    def close(self) -> None:
        self._flush()
        ends = np.asarray(self.ends, dtype=np.int64)
        self.meta.create_array(
            "episode_ends",
            shape=ends.shape,
            dtype=np.int64,
            chunks=(max(1, len(ends)),),
            compressors=compressor(),
            config={"write_empty_chunks": True},
        )[:] = ends

    def describe(self, common: dict[str, Any], arrays: dict[str, dict[str, Any]]) -> None:
        """Write what the store holds into its own attributes (``.zattrs``): ``common`` on the root and on
        every array, ``arrays[path]`` on that array (e.g. ``data/action``: its dimension names)."""
        self.group.attrs.update(common)
        for path, extra in arrays.items():
            if path in self.group:
                self.group[path].attrs.update({**common, **extra})

    def __enter__(self) -> ZarrWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
