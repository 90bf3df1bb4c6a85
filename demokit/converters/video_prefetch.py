"""Camera videos encoded ahead, in a background thread, while the writer saves earlier episodes.

The encoder (pyav) releases the GIL, so the next episodes' videos are read and encoded while this process
imports LeRobot (torch, torchvision: about 3 s) and while ``save_episode`` writes the current episode's
parquet and moves its videos. At most ``ahead`` episodes wait, so memory stays bounded. Episodes come out in
order, each with its encoded videos; the bytes are those of encoding in ``save_episode`` itself.
"""

from __future__ import annotations

import queue
import shutil
import tempfile
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path

from demokit.converters.frames import Frames
from demokit.converters.lerobot import video_streams
from demokit.converters.video import Encoded, encode_episode

_DONE = object()


class VideoPrefetch:
    """Iterate ``(frames, encoded videos)`` over ``episodes``, encoding up to ``ahead`` episodes ahead."""

    def __init__(self, episodes: Iterable[Frames], near: Path, fps: int, vcodec: str, ahead: int = 3):
        self._episodes, self._fps, self._vcodec = episodes, int(fps), vcodec
        self._folder = Path(tempfile.mkdtemp(dir=near, prefix=".videos-"))
        self._queue: queue.Queue = queue.Queue(maxsize=ahead)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._produce, name="demokit-video-prefetch", daemon=True)
        self._thread.start()

    def _produce(self) -> None:
        try:
            for fr in self._episodes:
                if self._stop.is_set():
                    return
                encoded = encode_episode(video_streams(fr), self._folder, self._fps, self._vcodec)
                self._put((fr, encoded))
            self._put(_DONE)
        except BaseException as e:  # handed to the consumer, which raises it
            self._put(e)

    def _put(self, item: object) -> None:
        while not self._stop.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return
            except queue.Full:
                continue

    def __iter__(self) -> Iterator[tuple[Frames, Encoded]]:
        while True:
            item = self._queue.get()
            if item is _DONE:
                return
            if isinstance(item, BaseException):
                raise item
            yield item

    def close(self) -> None:
        """Stop the thread and remove what it encoded that no episode took."""
        self._stop.set()
        self._thread.join()
        shutil.rmtree(self._folder, ignore_errors=True)

    def __enter__(self) -> VideoPrefetch:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
