"""Write export frames into a LeRobot v3.0 dataset through LeRobot's own API.

``LeRobotDataset.create`` makes the dataset; every episode is handed to ``save_episode`` as one
whole-array episode buffer (no per-frame Python): camera frames go to ``video``'s encoder, which
``save_episode`` asks for each camera's video and statistics; depth (int16 millimetres, as ManiSkill stores
it) is a parquet feature ``observation.depth.<cam>`` (lossless; LeRobot's per-pixel statistics).
``finalize()`` always runs, also on error.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from demokit.formats.export_frames import (
    ACTION,
    DEPTH_PREFIX,
    DEPTH_SUFFIX,
    DONE,
    IMAGE_PREFIX,
    REWARD,
    SUCCESS,
    Frames,
    is_depth,
)
from demokit.formats.lerobot.video import EpisodeVideoEncoder
from demokit.formats.lerobot.video_appends import DeferredAppends
from demokit.layout import ENV_STATE, STATE, Layout

VIDEO_CODEC = "h264"  # decodable by pyav everywhere; LeRobot's default (libsvtav1) is slower on CPU


def stream_key(stream: str) -> str:
    """LeRobot feature of a camera stream: ``observation.images.<cam>`` (video) or ``observation.depth.<cam>``."""
    return DEPTH_PREFIX + stream.removesuffix(DEPTH_SUFFIX) if is_depth(stream) else IMAGE_PREFIX + stream


def video_streams(frames: Frames) -> dict[str, np.ndarray]:
    """An episode's LeRobot video features: {video key: (T, H, W, 3) frames}; depth stays a parquet feature."""
    return {stream_key(s): a for s, a in frames.images.items() if not is_depth(s)}


def lerobot_features(
    layout: Layout, cameras: dict[str, tuple[int, ...]] | None = None, names: list[str] | None = None
) -> dict[str, dict]:
    """LeRobot feature schema of an export: padded groups with per-dimension names, per-frame flags."""
    action_dim = layout.action_dim
    if action_dim is None:
        raise ValueError("the layout has no action size")
    feats: dict[str, dict[str, Any]] = {
        STATE: {"dtype": "float32", "shape": (layout.sizes[STATE],), "names": layout.dim_names(STATE)},
        ENV_STATE: {
            "dtype": "float32",
            "shape": (layout.sizes[ENV_STATE],),
            "names": layout.dim_names(ENV_STATE),
        },
        ACTION: {"dtype": "float32", "shape": (action_dim,), "names": padded_action_names(layout, names)},
        REWARD: {"dtype": "float32", "shape": (1,), "names": None},
        DONE: {"dtype": "bool", "shape": (1,), "names": None},
        SUCCESS: {"dtype": "bool", "shape": (1,), "names": None},
    }
    for cam, shape in (cameras or {}).items():
        feats[stream_key(cam)] = {
            "dtype": "int16" if is_depth(cam) else "video",
            "shape": tuple(int(s) for s in shape),
            "names": ["height", "width", "channels"],
        }
    return feats


def padded_action_names(layout: Layout, names: list[str] | None = None) -> list[str]:
    """``names`` (what each dimension commands, demokit.action_spec) or ``action.<i>`` for dimensions some
    task uses, ``pad`` for dimensions no task fills."""
    used = max(layout.action_dims.values())
    names = list(names or [])
    return [
        (names[i] if i < len(names) else f"action.{i}") if i < used else "pad"
        for i in range(layout.action_dim or 0)
    ]


@contextlib.contextmanager
def lean_save_episode(dataset: Any, features: dict[str, dict], appends: Any = None) -> Iterator[None]:
    """Skip three passes of LeRobot's ``save_episode`` whose results never reach the files it writes.

    - The per-row ``embed_images`` map, for a dataset without ``image`` features: there it is an identity
      (``embed_table_storage`` only rewrites image columns).
    - ``datasets``' content fingerprint of the temporary one-episode ``Dataset`` (it dill-pickles every
      row; only ``datasets``' cache uses it, and it is not written to the parquet).
    - A pandas lookup of the task index for every frame of the episode: memoized for the call (tasks are
      registered before the lookups).
    - Rewriting ``meta/info.json`` and ``meta/stats.json`` after every episode: deferred to
      ``write_deferred_meta``, which writes the same in-memory ``info`` and ``stats`` once at the end.
    - With ``appends`` (a ``video_appends.DeferredAppends``): re-muxing a camera's whole video file to append
      each episode; the file is concatenated once at the end instead.

    The files hold the same columns, types, values, metadata and stats (only the fingerprint that
    ``datasets.map`` stamps is absent; tests/test_export.py compares every file).
    """
    import datasets.arrow_dataset as hf_arrow
    import lerobot.datasets.lerobot_dataset as lrd

    saved = {
        "embed": lrd.embed_images,
        "fingerprint": hf_arrow.generate_fingerprint,
        "info": lrd.write_info,
        "stats": lrd.write_stats,
        "concat": lrd.concatenate_video_files,
        "size": lrd.get_file_size_in_mb,
    }
    if not any(f["dtype"] == "image" for f in features.values()):
        lrd.embed_images = _identity
    hf_arrow.generate_fingerprint = _episode_buffer_fingerprint
    lrd.write_info = lrd.write_stats = _deferred
    if appends is not None:
        lrd.concatenate_video_files, lrd.get_file_size_in_mb = appends.concatenate, appends.size_in_mb
    meta = dataset.meta
    lookup = meta.get_task_index
    known: dict[str, int] = {}

    def task_index(task: str) -> int | None:
        if task not in known:
            index = lookup(task)
            if index is None:
                return None
            known[task] = index
        return known[task]

    meta.get_task_index = task_index
    try:
        yield
    finally:
        lrd.embed_images = saved["embed"]
        hf_arrow.generate_fingerprint = saved["fingerprint"]
        lrd.write_info, lrd.write_stats = saved["info"], saved["stats"]
        lrd.concatenate_video_files, lrd.get_file_size_in_mb = saved["concat"], saved["size"]
        del meta.get_task_index  # the instance attribute; the class's method is back


def _identity(dataset):
    return dataset


def _deferred(*_args: Any) -> None:
    """Stands in for LeRobot's per-episode ``write_info`` / ``write_stats`` (see ``write_deferred_meta``)."""


def write_deferred_meta(dataset: Any) -> None:
    """Write the ``info.json`` and ``stats.json`` that ``lean_save_episode`` deferred, from LeRobot's own
    in-memory metadata, with LeRobot's own writers."""
    from lerobot.datasets.utils import write_info
    from lerobot.datasets.utils import write_stats as lr_write_stats

    meta = dataset.meta
    write_info(meta.info, meta.root)
    if meta.stats is not None:
        lr_write_stats(meta.stats, meta.root)


def _episode_buffer_fingerprint(dataset) -> str:
    return "demokit-episode-buffer"


class LeRobotWriter:
    """One LeRobot dataset at ``root`` (which must not exist yet)."""

    format = "lerobot"

    def __init__(
        self,
        root: Path | str,
        repo_id: str,
        fps: int,
        layout: Layout,
        cameras: dict[str, tuple[int, ...]] | None = None,
        action_names: list[str] | None = None,
        robot_type: str = "",
    ):
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        logging.getLogger("lerobot").setLevel(logging.WARNING)
        self.root = Path(root)
        self.features = lerobot_features(layout, cameras, action_names)
        self.has_video = any(f["dtype"] == "video" for f in self.features.values())
        self.dataset = LeRobotDataset.create(
            repo_id=repo_id,
            fps=int(fps),
            root=self.root,
            features=self.features,
            robot_type=robot_type or None,
            use_videos=self.has_video,
            vcodec=VIDEO_CODEC,
        )
        self.encoder = self.appends = None
        if self.has_video:
            self.appends = DeferredAppends(self.root)

            # save_episode takes each camera's video and statistics from its streaming encoder: ours
            self.encoder = EpisodeVideoEncoder(self.root, int(fps), VIDEO_CODEC)
            self.dataset._streaming_encoder = self.encoder
        self.episodes = 0
        self.frames = 0

    def write(self, frames: Frames, encoded: dict | None = None) -> None:
        """One episode; ``encoded``: its camera videos already encoded (``video_prefetch``)."""
        import warnings

        with warnings.catch_warnings(), lean_save_episode(self.dataset, self.features, self.appends):
            # LeRobot's stats note that bool flags are histogrammed as uint8
            warnings.filterwarnings("ignore", "Converting input from bool", RuntimeWarning)
            self._write_whole(frames, encoded)
        self.episodes += 1
        self.frames += frames.length

    def _write_whole(self, frames: Frames, encoded: dict | None) -> None:
        ds, T = self.dataset, frames.length
        buf = ds.create_episode_buffer()
        buf["size"] = T
        buf["task"] = [frames.task] * T
        buf["frame_index"] = np.arange(T, dtype=np.int64)
        buf["timestamp"] = (np.arange(T, dtype=np.float32) / np.float32(ds.fps)).astype(np.float32)
        buf["index"] = None
        buf["task_index"] = None
        for key in (STATE, ENV_STATE, ACTION):
            buf[key] = frames.arrays[key]
        for key in (REWARD, DONE, SUCCESS):
            buf[key] = frames.arrays[key].reshape(T)
        videos = video_streams(frames)
        for stream, arr in frames.images.items():
            key = stream_key(stream)
            # a video gets a placeholder, as LeRobot's streaming path keeps (no parquet column)
            buf[key] = [None] * T if key in videos else arr
        if self.encoder is not None:
            self.encoder.set_episode(videos, encoded)
        try:
            ds.save_episode(episode_data=buf)
        finally:
            if self.encoder is not None:
                self.encoder.cleanup()

    def close(self) -> None:
        try:
            if self.appends is not None:
                self.appends.flush()
            if self.episodes:
                write_deferred_meta(self.dataset)
        finally:
            self.dataset.finalize()

    def __enter__(self) -> LeRobotWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_stats(root: Path, stats: dict[str, dict[str, np.ndarray]]) -> None:
    """Replace the numeric features' entries of ``meta/stats.json`` (LeRobot's own writer)."""
    from lerobot.datasets.utils import load_stats
    from lerobot.datasets.utils import write_stats as lr_write_stats

    current = load_stats(root) or {}
    current.update(stats)
    lr_write_stats(current, root)


def sort_stats(root: Path) -> None:
    """Rewrite ``meta/stats.json`` with its keys sorted at every level, as LeRobot's writer formats it
    (indent 4): LeRobot's own key order follows set iteration, which varies with ``PYTHONHASHSEED``."""
    import json

    path = Path(root) / "meta" / "stats.json"
    if not path.is_file():
        return
    data = json.loads(path.read_text())
    path.write_text(json.dumps(data, indent=4, ensure_ascii=False, sort_keys=True))


_INDEX_FEATURES = {
    "index": {"dtype": "int64", "shape": (1,)},
    "episode_index": {"dtype": "int64", "shape": (1,)},
}


def fix_index_stats(root: Path) -> None:
    """After ``aggregate_datasets``: ``meta/episodes``' ``stats/index/*`` and ``stats/episode_index/*`` as
    one writer computes them (each shard kept its own numbering), and their totals in ``meta/stats.json``
    aggregated episode by episode, as ``save_episode`` does."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    from lerobot.datasets.compute_stats import aggregate_stats, compute_episode_stats
    from lerobot.datasets.utils import load_stats, write_stats

    total = None
    for path in sorted(Path(root).glob("meta/episodes/**/*.parquet")):
        table = pq.read_table(path)
        rows = table.to_pydict()
        per_episode = []
        for a, b, e in zip(
            rows["dataset_from_index"], rows["dataset_to_index"], rows["episode_index"], strict=True
        ):
            data = {
                "index": np.arange(a, b, dtype=np.int64),
                "episode_index": np.full(b - a, e, dtype=np.int64),
            }
            ep = compute_episode_stats(data, _INDEX_FEATURES)
            per_episode.append(ep)
            total = ep if total is None else aggregate_stats([total, ep])
        for i, name in enumerate(table.column_names):
            key, _, stat = name.removeprefix("stats/").partition("/")
            if not name.startswith("stats/") or key not in _INDEX_FEATURES:
                continue
            values = [np.asarray(ep[key][stat]).tolist() for ep in per_episode]
            table = table.set_column(i, name, pa.array(values, type=table.schema.field(name).type))
        pq.write_table(table, path)
    if total is not None:
        stats = load_stats(Path(root)) or {}
        stats.update(total)
        write_stats(stats, Path(root))
