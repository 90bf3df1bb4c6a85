"""Read a demokit LeRobot export back as Episodes (through LeRobot's own loader, offline).

``Episode.obs`` of an export holds T frames per episode (the terminal observation is not exported, see
``demokit.formats.export_frames``): ``{"observation.state": (T, 18), "observation.environment_state": (T, De),
"observation.images.<cam>": (T, H, W, 3) uint8}``; ``layout.unpack(env_id, obs)`` gives the task's own
flat state. Actions are cut back to the task's own action size.
"""

from __future__ import annotations

import contextlib
import logging
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from demokit.episode import Episode
from demokit.errors import BadInput
from demokit.formats.export_frames import ACTION, DEPTH_PREFIX, DONE, IMAGE_PREFIX, REWARD, SUCCESS
from demokit.formats.export_read import ExportFrames, ExportMeta, ExportSourceMixin, make_episode
from demokit.formats.lerobot.detect import is_lerobot
from demokit.formats.lerobot.folder_checks import info_problem, missing_parts, read_info
from demokit.layout import ENV_STATE, STATE

# LeRobot's loader (through ``datasets`` and tqdm's thread_map) is not safe in two threads at once: tqdm's
# ``ensure_lock`` deletes the class-wide lock one thread made while another still uses it ("type object
# 'tqdm' has no attribute '_lock'"), which failed a study training whose neighbour opened its data at the
# same moment. Every in-process load takes this lock.
_LOAD_LOCK = threading.Lock()


@contextlib.contextmanager
def _quiet_datasets() -> Iterator[None]:
    """Silence the ``datasets`` library's own error log (the BadInput raised instead is the one line)."""
    log = logging.getLogger("datasets")
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        log.setLevel(level)


def load_lerobot(root: Path, repo_id: str | None = None):
    """``LeRobotDataset`` of the folder ``root`` (offline, one load at a time), or BadInput naming it."""
    import os

    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    try:
        with _LOAD_LOCK, _quiet_datasets():  # its loader logs each unreadable file besides raising
            return LeRobotDataset(repo_id or f"local/{root.name}", root=root, video_backend="pyav")
    except Exception as e:  # LeRobot raises many types on a broken folder
        raise BadInput(f"{root}: LeRobot cannot load this dataset ({type(e).__name__}: {e})") from e


def is_demokit_export(root: Path) -> bool:
    """A LeRobot folder with the features demokit writes (state, environment state, action)."""

    info = read_info(root)
    return (
        isinstance(info, dict)
        and isinstance(info.get("features"), dict)
        and all(k in info["features"] for k in (STATE, ENV_STATE, ACTION))
    )


class LeRobotSource(ExportSourceMixin):
    """A LeRobot dataset folder (a demokit export, or any LeRobot v3.0 dataset with these features)."""

    format = "lerobot"

    def __init__(self, path: Path | str, repo_id: str | None = None):
        self.root = Path(path)
        if not is_lerobot(self.root):
            raise BadInput(f"{self.root}: not a LeRobot dataset (no meta/info.json)")
        problem = missing_parts(self.root) or info_problem(self.root)
        if problem:
            raise BadInput(problem)
        self._meta = ExportMeta(self.root)
        m = self._meta.manifest
        self.repo_id = repo_id or (m.parameters.get("repo_id") if m else None) or f"local/{self.root.name}"
        self.dataset = load_lerobot(self.root, self.repo_id)
        for key in (STATE, ENV_STATE, ACTION):
            if key not in self.dataset.features:
                raise BadInput(f"{self.root}: has no {key} feature (not a demokit export)")
        self._columns = None

    # --- metadata -------------------------------------------------------------------------
    @property
    def fps(self) -> int:
        return int(self.dataset.fps)

    @property
    def ids(self) -> list[int]:
        return list(range(self.dataset.meta.total_episodes))

    def __len__(self) -> int:
        return int(self.dataset.meta.total_episodes)

    def lengths(self) -> np.ndarray:
        eps = self.dataset.meta.episodes
        return np.asarray([int(eps[i]["length"]) for i in self.ids], dtype=np.int64)

    # --- data -----------------------------------------------------------------------------
    def _cols(self) -> dict[str, np.ndarray]:
        if self._columns is None:
            hf = self.dataset.hf_dataset.with_format("numpy")
            keys = [STATE, ENV_STATE, ACTION, REWARD, DONE, SUCCESS, "index", *self._depth_keys()]
            self._columns = {k: np.asarray(hf[k]) for k in keys if k in hf.column_names}
        return self._columns

    def read(self, index: int) -> Episode:
        ep = self.dataset.meta.episodes[index]
        a, b = int(ep["dataset_from_index"]), int(ep["dataset_to_index"])
        c = self._cols()
        T = b - a
        images = {}
        for key in self.dataset.meta.video_keys:
            images[key] = self._decode(index, key, T)
        for key in self._depth_keys():
            images[key] = c[key][a:b]
        zeros, no = np.zeros(b, dtype=np.float32), np.zeros(b, dtype=bool)
        frames = ExportFrames(
            state=c[STATE][a:b],
            env_state=c[ENV_STATE][a:b],
            actions=c[ACTION][a:b],
            reward=c.get(REWARD, zeros)[a:b],
            done=c.get(DONE, no)[a:b],
            success=c.get(SUCCESS, no)[a:b],
            images=images,
        )
        return make_episode(self._meta, index, frames)

    def _depth_keys(self) -> list[str]:
        return [k for k in self.dataset.features if k.startswith(DEPTH_PREFIX)]

    def _decode(self, index: int, key: str, T: int) -> np.ndarray:
        from lerobot.datasets.video_utils import decode_video_frames

        ep = self.dataset.meta.episodes[index]
        start = float(ep[f"videos/{key}/from_timestamp"])
        ts = [start + t / self.fps for t in range(T)]
        path = self.root / self.dataset.meta.get_video_file_path(index, key)
        frames = decode_video_frames(path, ts, self.dataset.tolerance_s, backend="pyav")
        return (frames.permute(0, 2, 3, 1).numpy() * 255.0).round().clip(0, 255).astype(np.uint8)

    def obs_shapes(self) -> dict[str, tuple[int, ...]]:
        return {
            k: tuple(f["shape"])
            for k, f in self.dataset.features.items()
            if k in (STATE, ENV_STATE) or k.startswith((IMAGE_PREFIX, DEPTH_PREFIX))
        }

    def close(self) -> None:
        self._columns = None

    def __enter__(self) -> LeRobotSource:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
