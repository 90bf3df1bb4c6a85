"""Read a demokit zarr export (Diffusion Policy replay buffer) back as Episodes.

``Episode.obs`` holds T frames per episode, like the LeRobot reader: ``data/state`` split back into
``observation.state`` and ``observation.environment_state`` by the export's layout, plus camera arrays
(``data/<cam>``, uint8 HWC) under ``observation.images.<cam>``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from demokit.converters.frames import IMAGE_PREFIX
from demokit.episode import Episode
from demokit.errors import BadInput
from demokit.layout import ENV_STATE, STATE
from demokit.sources.export_common import ExportMeta, ExportSourceMixin, make_episode

_LOW_DIM = ("state", "action", "reward", "done", "success")


def is_zarr(p: Path) -> bool:
    return p.is_dir() and (p / ".zgroup").is_file() and (p / "meta" / "episode_ends").exists()


class ZarrSource(ExportSourceMixin):
    """A replay-buffer zarr store written by ``demokit export --format zarr``."""

    format = "zarr"

    def __init__(self, path: Path | str):
        import zarr

        self.root = Path(path)
        if not is_zarr(self.root):
            raise BadInput(f"{self.root}: not a zarr replay buffer (no .zgroup with meta/episode_ends)")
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
        return make_episode(
            self._meta,
            index,
            state[:, :n_state],
            state[:, n_state:],
            np.asarray(self.data["action"][a:b]),
            col("reward", np.float32),
            col("done", bool),
            col("success", bool),
            images,
        )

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
