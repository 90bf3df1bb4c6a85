"""Each LeRobot video file concatenated once, at the end, instead of once per episode.

LeRobot 0.4.4's ``save_episode`` appends an episode's video to its camera's current file by re-muxing the
whole file with the new episode (``concatenate_video_files([file, episode], file)``): quadratic in the
episodes per file (200 MB by default, so a whole dataset of small camera videos is one file). Measured on 60
episodes of one 128x128 camera: 2.8 s of a 10.5 s export, 30 times the packets muxed. ``DeferredAppends``
stands in for that call and for the file-size check before it while ``save_episode`` runs: it keeps each
episode's video and, at ``flush()``, concatenates every file's episodes in one call of LeRobot's own
function. The files hold the same packets in the same order, the episodes the same timestamps; only the mp4
``btrt`` box's maximum bitrate can differ from the episode-by-episode result. The file-size check sees the
file plus its held episodes, so a file starts anew where LeRobot would start it (give or take the few
hundred bytes of container overhead per concatenation).
"""

from __future__ import annotations

import shutil
from pathlib import Path

HOLD = ".demokit-held-videos"


class DeferredAppends:
    def __init__(self, root: Path):
        self.hold = Path(root) / HOLD
        self.pending: dict[Path, list[Path]] = {}
        self._held_mb: dict[Path, float] = {}  # per file: the size of its held episodes, kept as they come
        self._held = 0

    def concatenate(self, inputs: list[Path], output: Path, overwrite: bool = True) -> None:
        """Stands in for ``concatenate_video_files([file, episode], file)``: holds the episode's video (its
        temporary folder is removed right after this call)."""
        first, *rest = (Path(p) for p in inputs)
        output = Path(output)
        if first != output or not overwrite:  # not the append save_episode makes: do it now, as LeRobot would
            from lerobot.datasets.video_utils import concatenate_video_files

            concatenate_video_files(list(inputs), output, overwrite)
            return
        from lerobot.datasets.utils import get_file_size_in_mb

        self.hold.mkdir(exist_ok=True)
        for episode in rest:
            kept = self.hold / f"{self._held:06d}.mp4"
            shutil.move(str(episode), str(kept))
            self._held += 1
            self.pending.setdefault(output, []).append(kept)
            self._held_mb[output] = self._held_mb.get(output, 0.0) + get_file_size_in_mb(kept)

    def size_in_mb(self, path: Path) -> float:
        """``get_file_size_in_mb`` of a file with its held episodes counted in."""
        from lerobot.datasets.utils import get_file_size_in_mb

        return get_file_size_in_mb(Path(path)) + self._held_mb.get(Path(path), 0.0)

    def flush(self) -> None:
        """Concatenate every file with its held episodes (LeRobot's function, one call a file)."""
        from lerobot.datasets.video_utils import concatenate_video_files

        for output, episodes in self.pending.items():
            concatenate_video_files([output, *episodes], output)
        self.pending, self._held_mb = {}, {}
        shutil.rmtree(self.hold, ignore_errors=True)
