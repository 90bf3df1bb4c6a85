"""Whole-episode camera video for LeRobot exports: LeRobot's encoder settings, exact image statistics.

``EpisodeVideoEncoder`` stands in for LeRobot's ``StreamingVideoEncoder`` inside ``save_episode`` (the
object it asks for each camera's temporary mp4 and statistics): it gets an episode's frames as one array,
encodes them with the settings LeRobot's own encoder uses (``vcodec``, ``yuv420p``, GOP 2, CRF 30, pts =
frame index at 1/fps; pyav, which releases the GIL), plus x264's veryfast preset and one encoder thread
(``X264_SPEED``: twice as fast, same size, machine-independent bytes), and never drops a frame
(LeRobot's streaming queue drops frames when its encoder falls behind).

Image statistics (``image_stats``) are exact over every pixel of every frame: a 256-bin histogram per
channel of the uint8 frames gives min, max, mean, std and the quantiles ``np.quantile`` would give over all
pixels (LeRobot's own paths estimate them: its batch path from up to ~100 sampled, downsampled frames, its
streaming path from running histograms over every pixel, at about 4 ms a 128x128 frame). They come in
LeRobot's ``stats.json`` format (per channel, scaled to [0, 1], shape (3, 1, 1); ``count`` is the number of
frames, as in LeRobot's batch path), and LeRobot aggregates them over episodes as it does its own.
"""

from __future__ import annotations

import shutil
import tempfile
from concurrent.futures import ThreadPoolExecutor
from fractions import Fraction
from pathlib import Path

import numpy as np

QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}
GOP, CRF, PIX_FMT = 2, 30, "yuv420p"  # what LeRobotDataset.create gives its StreamingVideoEncoder
# LeRobot's _get_codec_options("h264", GOP, CRF) (tests/formats/test_video_prefetch.py checks they agree):
# known here so that encoding can start before LeRobot (torch, torchvision) has been imported
H264_OPTIONS = {"g": str(GOP), "crf": str(CRF)}
# demokit's own choice on top (LeRobot leaves x264 at its defaults: preset medium, threads by core count):
# x264's veryfast preset, one thread per video. Measured on 20 episodes of a 128x128 camera: 0.35 against
# 0.74 ms a frame, 1.22 against 1.26 MB; and one thread makes the bytes the same on any number of cores.
X264_SPEED = {"preset": "veryfast"}
ENCODER_THREADS = 1
STATS_NOTE = (
    "camera statistics: exact per-channel min, max, mean, std and quantiles over every pixel of every frame "
    "(256-bin histograms of the uint8 frames), per episode, aggregated over episodes by LeRobot"
)


def image_stats(frames: np.ndarray) -> dict[str, np.ndarray]:
    """Per-channel statistics of (T, H, W, C) uint8 frames in 0-255 units (LeRobot scales them)."""
    T, C = frames.shape[0], frames.shape[-1]
    flat = frames.reshape(-1, C)  # one bincount per channel on its uint8 view: 6x faster than one over codes
    hist = np.stack([np.bincount(flat[:, c], minlength=256) for c in range(C)])
    values = np.arange(256, dtype=np.float64)
    n = hist.sum(axis=1)
    mean = hist @ values / n
    var = np.maximum(hist @ values**2 / n - mean**2, 0.0)
    nonzero = hist > 0
    out = {
        "min": np.argmax(nonzero, axis=1).astype(np.float64),
        "max": (255 - np.argmax(nonzero[:, ::-1], axis=1)).astype(np.float64),
        "mean": mean,
        "std": np.sqrt(var),
        "count": np.array([T]),
    }
    cum = np.cumsum(hist, axis=1)
    for key, q in QUANTILES.items():
        out[key] = np.array([_quantile(cum[c], q) for c in range(C)])
    return out


def _quantile(cum: np.ndarray, q: float) -> float:
    """``np.quantile(x, q)`` (linear) of the values a cumulative histogram over 0..255 describes."""
    h = (int(cum[-1]) - 1) * q
    lo = int(np.floor(h))
    a = int(np.searchsorted(cum, lo, side="right"))
    b = int(np.searchsorted(cum, min(lo + 1, int(cum[-1]) - 1), side="right"))
    return float(a + (h - lo) * (b - a))


def encode(frames: np.ndarray, path: Path, fps: int, vcodec: str) -> None:
    """(T, H, W, 3) uint8 frames -> an mp4 at ``path``, with LeRobot's encoder settings."""
    import av

    with av.open(str(path), "w") as container:
        stream = container.add_stream(vcodec, fps, options=codec_options(vcodec))
        stream.pix_fmt = PIX_FMT
        stream.codec_context.thread_count = ENCODER_THREADS
        stream.height, stream.width = int(frames.shape[1]), int(frames.shape[2])
        stream.time_base = Fraction(1, fps)
        for i, img in enumerate(frames):
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(img), format="rgb24")
            frame.pts = i
            frame.time_base = Fraction(1, fps)
            container.mux(stream.encode(frame))
        container.mux(stream.encode())


def codec_options(vcodec: str) -> dict[str, str]:
    """The encoder options LeRobot's own encoder uses for ``vcodec``."""
    if vcodec == "h264":
        return {**H264_OPTIONS, **X264_SPEED}
    from lerobot.datasets.video_utils import _get_codec_options

    return _get_codec_options(vcodec, GOP, CRF, None)


Encoded = dict[str, tuple[Path, dict[str, np.ndarray]]]  # video key -> (temporary mp4, statistics)


def encode_video(key: str, frames: np.ndarray, folder: Path, fps: int, vcodec: str) -> tuple[Path, dict]:
    """One camera's frames encoded into a new temporary folder under ``folder``, with their statistics."""
    tmp = Path(tempfile.mkdtemp(dir=folder, prefix=".video-"))
    path = tmp / f"{key.replace('/', '_')}.mp4"
    encode(frames, path, fps, vcodec)
    return path, image_stats(frames)


def encode_episode(videos: dict[str, np.ndarray], folder: Path, fps: int, vcodec: str) -> Encoded:
    """Each camera's frames encoded (``encode_video``), one after another."""
    return {key: encode_video(key, frames, folder, fps, vcodec) for key, frames in videos.items()}


class EpisodeVideoEncoder:
    """What ``LeRobotDataset.save_episode`` asks of its streaming encoder, for whole episodes:
    ``set_episode`` hands over the frames, ``finish_episode`` encodes them and returns
    {video key: (temporary mp4, statistics)}."""

    def __init__(self, root: Path, fps: int, vcodec: str):
        self.root, self.fps, self.vcodec = Path(root), int(fps), vcodec
        self._frames: dict[str, np.ndarray] = {}
        self._encoded: Encoded | None = None
        self._dirs: list[Path] = []
        self._pool = ThreadPoolExecutor(max_workers=2)

    def set_episode(self, frames: dict[str, np.ndarray], encoded: Encoded | None = None) -> None:
        """The episode's camera frames; ``encoded``: their videos already made (``VideoPrefetch``)."""
        self._frames = frames
        self._encoded = encoded
        if encoded:
            self._dirs.extend(path.parent for path, _ in encoded.values())

    def finish_episode(self) -> Encoded:
        if self._encoded is not None:
            done, self._encoded, self._frames = self._encoded, None, {}
            return done
        args = (self.root, self.fps, self.vcodec)
        futures = {k: self._pool.submit(encode_video, k, v, *args) for k, v in self._frames.items()}
        self._frames = {}
        done = {k: f.result() for k, f in futures.items()}
        self._dirs.extend(path.parent for path, _ in done.values())
        return done

    def cleanup(self) -> None:
        """Remove the temporary folders (``save_episode`` has moved their videos into the dataset)."""
        for d in self._dirs:
            shutil.rmtree(d, ignore_errors=True)
        self._dirs = []

    def cancel_episode(self) -> None:
        self._frames, self._encoded = {}, None
        self.cleanup()

    def close(self) -> None:
        self.cancel_episode()
        self._pool.shutdown(wait=True)
