"""Camera videos encoded ahead, in a background thread, while the writer saves earlier episodes.

The encoder (pyav) releases the GIL, so the next episodes' videos are read and encoded while this process
imports LeRobot (torch, torchvision: about 3 s) and while ``save_episode`` writes the current episode's
parquet and moves its videos. An encoded episode keeps only what ``save_episode`` still needs: its camera
pixels are released (a zero-cost placeholder of the same shape stands in), so many episodes can wait while
the imports run. What waits is bounded in bytes (``max_held_bytes``). Episodes come out in order, each with
its encoded videos; the bytes are those of encoding in ``save_episode`` itself.
"""

from __future__ import annotations

import dataclasses
import queue
import shutil
import tempfile
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from demokit.formats.export_frames import Frames, is_depth
from demokit.formats.lerobot.video import Encoded, encode_episode
from demokit.formats.lerobot.write import video_streams

_DONE = object()
MAX_HELD_BYTES = 256 * 2**20


def without_video_pixels(frames: Frames) -> Frames:
    """``frames`` with each video stream's pixels replaced by a read-only zero placeholder of the same shape
    and dtype (no memory): once encoded, ``save_episode`` needs only their keys and length."""
    images = {
        s: a if is_depth(s) else np.broadcast_to(np.zeros((), a.dtype), a.shape)
        for s, a in frames.images.items()
    }
    return dataclasses.replace(frames, images=images)


def held_bytes(frames: Frames) -> int:
    """Memory an encoded episode keeps while it waits (placeholders count nothing)."""
    arrays = list(frames.arrays.values()) + [a for a in frames.images.values() if a.strides != (0,) * a.ndim]
    return sum(a.nbytes for a in arrays)


class VideoPrefetch:
    """Iterate ``(frames, encoded videos)`` over ``episodes``, encoding ahead while at most
    ``max_held_bytes`` of encoded episodes wait (always at least one)."""

    def __init__(
        self,
        episodes: Iterable[Frames],
        near: Path,
        fps: int,
        vcodec: str,
        max_held_bytes: int = MAX_HELD_BYTES,
    ):
        self._episodes, self._fps, self._vcodec = episodes, int(fps), vcodec
        self._folder = Path(tempfile.mkdtemp(dir=near, prefix=".videos-"))
        self._queue: queue.Queue = queue.Queue()
        self._budget, self._held = int(max_held_bytes), 0
        self._room = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._produce, name="demokit-video-prefetch", daemon=True)
        self._thread.start()

    def _produce(self) -> None:
        try:
            for fr in self._episodes:
                if self._stop.is_set():
                    return
                encoded = encode_episode(video_streams(fr), self._folder, self._fps, self._vcodec)
                fr = without_video_pixels(fr)
                nbytes = held_bytes(fr)
                if not self._wait_for_room(nbytes):
                    return
                self._queue.put((fr, encoded, nbytes))
            self._queue.put(_DONE)
        except BaseException as e:  # handed to the consumer, which raises it
            self._queue.put(e)

    def _wait_for_room(self, nbytes: int) -> bool:
        with self._room:
            self._room.wait_for(
                lambda: self._stop.is_set() or self._held == 0 or self._held + nbytes <= self._budget
            )
            if self._stop.is_set():
                return False
            self._held += nbytes
            return True

    def __iter__(self) -> Iterator[tuple[Frames, Encoded]]:
        while True:
            item = self._queue.get()
            if item is _DONE:
                return
            if isinstance(item, BaseException):
                raise item
            fr, encoded, nbytes = item
            with self._room:
                self._held -= nbytes
                self._room.notify_all()
            yield fr, encoded

    def close(self) -> None:
        """Stop the thread and remove what it encoded that no episode took."""
        with self._room:
            self._stop.set()
            self._room.notify_all()
        self._thread.join()
        shutil.rmtree(self._folder, ignore_errors=True)

    def __enter__(self) -> VideoPrefetch:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
