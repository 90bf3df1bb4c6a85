"""Read a demokit zarr export (Diffusion Policy replay buffer) back as Episodes.

``Episode.obs`` holds T frames per episode, like the LeRobot reader: ``data/state`` split back into
``observation.state`` and ``observation.environment_state`` by the export's layout, plus camera arrays
(``data/<cam>``, uint8 HWC) under ``observation.images.<cam>``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from demokit.episode import Episode
from demokit.errors import BadInput
from demokit.formats.export_frames import IMAGE_PREFIX
from demokit.formats.export_read import ExportFrames, ExportMeta, ExportSourceMixin, make_episode
from demokit.formats.zarr.detect import is_zarr
from demokit.layout import ENV_STATE, STATE

_LOW_DIM = ("state", "action", "reward", "done", "success")


def missing_chunk(array_dir: Path) -> str | None:
    """The key of the first chunk a zarr v2 array's shape implies that is not on disk, or None."""
    import itertools
    import json
    import math

    try:
        meta = json.loads((array_dir / ".zarray").read_text())
        shape, chunks = [int(n) for n in meta["shape"]], [int(n) for n in meta["chunks"]]
    except (OSError, ValueError, KeyError, TypeError) as e:
        return f"metadata ({type(e).__name__}: {e})"
    sep = meta.get("dimension_separator") or "."
    have = {str(p.relative_to(array_dir)).replace("/", sep) for p in array_dir.rglob("*") if p.is_file()}
    counts = [math.ceil(s / c) if c else 0 for s, c in zip(shape, chunks, strict=True)]
    for index in itertools.product(*(range(n) for n in counts)):
        key = sep.join(map(str, index)) or "0"
        if key not in have:
            return key
    return None


class ZarrSource(ExportSourceMixin):
    """A replay-buffer zarr store written by ``demokit export --format zarr``."""

    format = "zarr"

    def __init__(self, path: Path | str):
        import zarr

        self.root = Path(path)
        if not is_zarr(self.root):
            raise BadInput(f"{self.root}: not a zarr replay buffer (no .zgroup with meta/ or data/)")
        if not (self.root / "meta" / "episode_ends" / ".zarray").is_file():
            raise BadInput(f"{self.root}: has no meta/episode_ends (cannot tell where episodes end)")
        self._meta = ExportMeta(self.root)
        try:
            self.group = zarr.open_group(str(self.root), mode="r")
            self.ends = np.asarray(self.group["meta/episode_ends"][:], dtype=np.int64)
            self.data = self.group["data"]
            missing = [k for k in ("state", "action") if k not in self.data]
            arrays = list(self.data.array_keys())
        except Exception as e:  # zarr and numcodecs raise many types on a damaged store
            raise BadInput(f"{self.root}: unreadable zarr store ({type(e).__name__}: {e})") from e
        if missing:
            raise BadInput(f"{self.root}: has no data/{missing[0]}")
        if self._meta.layout is None:
            raise BadInput(f"{self.root}: has no layout.json (not a demokit export)")
        self.cameras = [k for k in arrays if k not in _LOW_DIM]
        self._check_store(arrays)

    def _check_store(self, arrays: list[str]) -> None:
        """Episode ends that cut the data into episodes, and every chunk the arrays' shapes imply on disk
        (a missing chunk reads as the fill value, zeros, without any error)."""
        ends, where = self.ends, f"{self.root}: meta/episode_ends"
        if self.group["meta/episode_ends"].dtype.kind not in "iu":
            raise BadInput(f"{where} has dtype {self.group['meta/episode_ends'].dtype}, expected integers")
        if ends.ndim != 1 or ends.size == 0:
            raise BadInput(f"{where} is empty or not 1-D (shape {ends.shape}): the store holds no episodes")
        steps = np.diff(np.concatenate([[0], ends]))
        if (steps <= 0).any():
            i = int(np.flatnonzero(steps <= 0)[0])
            raise BadInput(
                f"{where} does not increase at episode {i} ({int(ends[i])} after {int(ends[i] - steps[i])})"
            )
        for name in arrays:
            n = int(self.data[name].shape[0])
            if n != int(ends[-1]):
                raise BadInput(
                    f"{self.root}: data/{name} has {n} rows, meta/episode_ends says {int(ends[-1])} frames"
                )
        for name in [f"data/{k}" for k in arrays] + ["meta/episode_ends"]:
            gap = missing_chunk(self.root / name)
            if gap is not None:
                raise BadInput(f"{self.root}: {name} lacks chunk {gap} (deleted or never written)")

    @property
    def ids(self) -> list[int]:
        return list(range(len(self.ends)))

    def __len__(self) -> int:
        return len(self.ends)

    def lengths(self) -> np.ndarray:
        return np.diff(np.concatenate([[0], self.ends]))

    def read(self, index: int) -> Episode:
        try:
            return self._read(index)
        except BadInput:
            raise
        except Exception as e:  # a damaged chunk: zarr and numcodecs raise many types
            raise BadInput(f"{self.root}: episode {index} cannot be read ({type(e).__name__}: {e})") from e

    def _read(self, index: int) -> Episode:
        a = int(self.ends[index - 1]) if index > 0 else 0
        b = int(self.ends[index])
        n_state = self.layout.sizes[STATE]
        state = np.asarray(self.data["state"][a:b])
        T = b - a

        def col(name: str, dtype) -> np.ndarray:
            return np.asarray(self.data[name][a:b]) if name in self.data else np.zeros(T, dtype=dtype)

        images = {IMAGE_PREFIX + c: np.asarray(self.data[c][a:b]) for c in self.cameras}
        frames = ExportFrames(
            state=state[:, :n_state],
            env_state=state[:, n_state:],
            actions=np.asarray(self.data["action"][a:b]),
            reward=col("reward", np.float32),
            done=col("done", bool),
            success=col("success", bool),
            images=images,
        )
        return make_episode(self._meta, index, frames)

    def obs_shapes(self) -> dict[str, tuple[int, ...]]:
        out = {STATE: (self.layout.sizes[STATE],), ENV_STATE: (self.layout.sizes[ENV_STATE],)}
        out.update({IMAGE_PREFIX + c: tuple(self.data[c].shape[1:]) for c in self.cameras})
        return out

    def close(self) -> None:
        pass

    def __enter__(self) -> ZarrSource:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
