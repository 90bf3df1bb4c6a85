"""Read a demokit LeRobot export back as Episodes (through LeRobot's own loader, offline).

``Episode.obs`` of an export holds T frames per episode (the terminal observation is not exported, see
``demokit.converters.frames``): ``{"observation.state": (T, 18), "observation.environment_state": (T, De),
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

from demokit.converters.frames import ACTION, DEPTH_PREFIX, DONE, IMAGE_PREFIX, REWARD, SUCCESS
from demokit.episode import Episode
from demokit.errors import BadInput
from demokit.layout import ENV_STATE, STATE
from demokit.sources.export_common import ExportFrames, ExportMeta, ExportSourceMixin, make_episode
from demokit.sources.formats import is_lerobot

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


_NEEDED = ("meta/tasks.parquet", "meta/episodes/**/*.parquet", "data/**/*.parquet")


def missing_parts(root: Path) -> str | None:
    """What a LeRobot v3.0 folder lacks of the files its loader needs, or None. Checked before loading:
    LeRobot asks the Hub for a missing file, which offline reads as "Cannot reach huggingface.co"."""
    for pattern in _NEEDED:
        if not any(root.glob(pattern)):
            return f"{root}: incomplete LeRobot dataset (no {pattern.replace('**/', '')})"
    return None


def info_problem(root: Path) -> str | None:
    """What is wrong with ``meta/info.json`` against the parquet files beside it, or None: the counts LeRobot
    trusts (a wrong ``total_frames`` makes its loader ask the Hub, which offline reads as "Cannot reach
    huggingface.co"), of their JSON types. Reads parquet footers only."""
    import json

    import pyarrow.parquet as pq

    where = f"{root}: meta/info.json"
    try:
        info = json.loads((root / "meta" / "info.json").read_text())
    except (OSError, UnicodeDecodeError, ValueError) as e:
        return f"{where} is not valid JSON ({type(e).__name__}: {e})"
    if not isinstance(info, dict):
        return f"{where} is not a JSON object"
    for key in ("total_frames", "total_episodes", "fps"):
        v = info.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            return f"{where}: '{key}' is {v!r}, expected a whole number"
    if not isinstance(info.get("features"), dict):
        return f"{where}: 'features' is missing or not an object"
    try:
        frames = sum(pq.ParquetFile(p).metadata.num_rows for p in sorted(root.glob("data/**/*.parquet")))
        episodes = sum(
            pq.ParquetFile(p).metadata.num_rows for p in sorted(root.glob("meta/episodes/**/*.parquet"))
        )
    except (OSError, ValueError) as e:  # pyarrow's ArrowInvalid is a ValueError
        return f"{root}: a parquet file is unreadable, truncated or corrupt ({e})"
    problem = _episode_rows_problem(root, frames)
    if problem:
        return problem
    if frames != info["total_frames"]:
        return f"{where} says total_frames {info['total_frames']}, the data files hold {frames} frames"
    if episodes != info["total_episodes"]:
        return f"{where} says total_episodes {info['total_episodes']}, meta/episodes lists {episodes}"
    return None


def _episode_rows_problem(root: Path, frames: int) -> str | None:
    """``meta/episodes`` rows that cut the data into contiguous episodes of their stated lengths."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = ["episode_index", "dataset_from_index", "dataset_to_index", "length"]
    try:
        parts = [pq.read_table(p, columns=cols) for p in sorted(root.glob("meta/episodes/**/*.parquet"))]
        rows = pa.concat_tables(parts).to_pydict()
    except (OSError, ValueError, KeyError) as e:
        return f"{root}: meta/episodes lacks {', '.join(cols)} or is unreadable ({type(e).__name__}: {e})"
    where, start = f"{root}: meta/episodes", 0
    order = sorted(range(len(rows["episode_index"])), key=lambda i: rows["episode_index"][i])
    for k, i in enumerate(order):
        e, a, b, n = (rows[c][i] for c in cols)
        if e != k or a != start or b - a != n or n < 1:
            return f"{where}: episode {e} spans rows {a}-{b} with length {n}; expected episode {k} from row {start}"
        start = b
    if start != frames:
        return f"{where} covers {start} frames, the data files hold {frames}"
    return None


class LeRobotSource(ExportSourceMixin):
    """A LeRobot dataset folder (a demokit export, or any LeRobot v3.0 dataset with these features)."""

    format = "lerobot"

    def __init__(self, path: Path | str, repo_id: str | None = None):
        import os

        os.environ.setdefault("HF_HUB_OFFLINE", "1")
        self.root = Path(path)
        if not is_lerobot(self.root):
            raise BadInput(f"{self.root}: not a LeRobot dataset (no meta/info.json)")
        problem = missing_parts(self.root) or info_problem(self.root)
        if problem:
            raise BadInput(problem)
        self._meta = ExportMeta(self.root)
        m = self._meta.manifest
        self.repo_id = repo_id or (m.parameters.get("repo_id") if m else None) or f"local/{self.root.name}"
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        try:
            with _LOAD_LOCK, _quiet_datasets():  # its loader logs each unreadable file besides raising
                self.dataset = LeRobotDataset(self.repo_id, root=self.root, video_backend="pyav")
        except Exception as e:  # LeRobot raises many types on a broken folder
            raise BadInput(f"{self.root}: LeRobot cannot load this dataset ({type(e).__name__}: {e})") from e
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
