"""Camera videos encoded ahead in a thread: same options as LeRobot's encoder, order kept, nothing left
behind, errors raised in the consumer, and the same dataset bytes as encoding inside save_episode."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from demokit.formats.export_frames import ACTION, DONE, REWARD, SUCCESS, Frames
from demokit.formats.lerobot.video import CRF, GOP, H264_OPTIONS, image_stats
from demokit.formats.lerobot.video_appends import HOLD
from demokit.formats.lerobot.video_prefetch import VideoPrefetch, held_bytes, without_video_pixels
from demokit.layout import ENV_STATE, STATE, Field, Layout, TaskFields


def _frames(i: int, T: int = 6) -> Frames:
    rng = np.random.default_rng(i)
    arrays = {
        STATE: rng.standard_normal((T, 2)).astype(np.float32),
        ENV_STATE: rng.standard_normal((T, 1)).astype(np.float32),
        ACTION: rng.standard_normal((T, 1)).astype(np.float32),
        REWARD: np.zeros((T, 1), np.float32),
        DONE: np.zeros((T, 1), bool),
        SUCCESS: np.zeros((T, 1), bool),
    }
    images = {"cam": rng.integers(0, 256, (T, 16, 16, 3), dtype=np.uint8)}
    return Frames("Toy-v1", "do it", arrays, images, "reward")


def test_h264_options_are_lerobots_own():
    from lerobot.datasets.video_utils import _get_codec_options

    assert H264_OPTIONS == _get_codec_options("h264", GOP, CRF, None)


def test_prefetch_keeps_order_encodes_every_episode_and_leaves_nothing(tmp_path):
    episodes = [_frames(i) for i in range(5)]
    with VideoPrefetch(iter(episodes), tmp_path, 20, "h264", max_held_bytes=1) as pre:
        got = list(pre)
        for (fr, encoded), want in zip(got, episodes, strict=True):
            for key in want.arrays:
                assert fr.arrays[key] is want.arrays[key]
            # the pixels are released once encoded: a placeholder of the same shape, holding no memory
            assert fr.images["cam"].shape == want.images["cam"].shape and held_bytes(fr) < held_bytes(want)
            assert not fr.images["cam"].any() and fr.images["cam"].strides == (0, 0, 0, 0)
            path, stats = encoded["observation.images.cam"]
            assert path.is_file() and path.stat().st_size > 0
            np.testing.assert_array_equal(stats["mean"], image_stats(want.images["cam"])["mean"])
    assert len(got) == 5
    assert list(tmp_path.iterdir()) == []  # its folder is gone, untaken videos with it


def test_prefetch_raises_a_readers_error_in_the_consumer_and_stops_early(tmp_path):
    def broken():
        yield _frames(0)
        raise ValueError("episode 1: bad frames")

    with pytest.raises(ValueError, match="episode 1: bad frames"):
        with VideoPrefetch(broken(), tmp_path, 20, "h264") as pre:
            list(pre)
    endless = (_frames(i) for i in range(10_000))
    with VideoPrefetch(endless, tmp_path, 20, "h264", max_held_bytes=1) as pre:
        next(iter(pre))  # the consumer stops after one; close() must not wait for the rest
    assert list(tmp_path.iterdir()) == []


def test_prefetch_holds_encoded_episodes_within_its_byte_budget(tmp_path):
    """The producer runs ahead while what waits fits the budget (one episode always may)."""
    import time

    episodes = [_frames(i) for i in range(8)]
    one = held_bytes(without_video_pixels(episodes[0]))
    with VideoPrefetch(iter(episodes), tmp_path, 20, "h264", max_held_bytes=3 * one) as pre:
        deadline = time.monotonic() + 30
        while pre._queue.qsize() < 3 and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.3)  # room for a fourth, were the budget not kept
        assert pre._queue.qsize() == 3 and pre._held == 3 * one
        assert len(list(pre)) == 8


def _digest(root: Path) -> dict[str, str]:
    skip = {"lerobot_train.json", "lerobot_train.sh"}
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name not in skip
    }


def test_prefetched_videos_give_the_bytes_of_encoding_inside_save_episode(tmp_path):
    from demokit.formats.lerobot.write import VIDEO_CODEC, LeRobotWriter

    toy = TaskFields("Toy-v1", (Field("agent/qpos", 2), Field("extra/e", 1)))
    layout = Layout.build([toy], "fields", {"Toy-v1": 1})
    episodes = [_frames(i) for i in range(3)]
    cams = {"cam": (16, 16, 3)}
    roots = []
    for name, prefetch in (("inline", False), ("prefetched", True)):
        root = tmp_path / name
        w = LeRobotWriter(root, f"t/{name}", 20, layout, cams)
        try:
            if prefetch:
                with VideoPrefetch(iter(episodes), tmp_path, 20, VIDEO_CODEC) as pre:
                    for fr, encoded in pre:
                        w.write(fr, encoded)
            else:
                for fr in episodes:
                    w.write(fr)
        finally:
            w.close()
        roots.append(root)
    a, b = (_digest(r) for r in roots)
    assert a and a == b


def _packets(mp4: Path) -> list[tuple]:
    import av

    with av.open(str(mp4)) as c:
        return [(p.pts, p.dts, bytes(p)) for p in c.demux(video=0) if p.dts is not None]


def test_deferred_appends_give_the_packets_and_files_of_appending_episode_by_episode(tmp_path, monkeypatch):
    """Each video file concatenated once at the end holds what LeRobot's per-episode appends give: the same
    packets; every other file (parquet, meta, stats) byte for byte."""
    from demokit.formats.lerobot.write import LeRobotWriter

    layout = Layout.build(
        [TaskFields("Toy-v1", (Field("agent/qpos", 2), Field("extra/e", 1)))], "fields", {"Toy-v1": 1}
    )
    episodes = [_frames(i, T=5 + i) for i in range(4)]
    roots = {}
    for name in ("deferred", "per-episode"):
        if name == "per-episode":  # no DeferredAppends: LeRobot's own append per episode
            monkeypatch.setattr("demokit.formats.lerobot.write.DeferredAppends", lambda root: None)
        root = roots[name] = tmp_path / name
        with LeRobotWriter(root, f"t/{name}", 20, layout, {"cam": (16, 16, 3)}) as w:
            assert (w.appends is None) == (name == "per-episode")
            for fr in episodes:
                w.write(fr)
            held = sum(len(v) for v in w.appends.pending.values()) if w.appends else 0
            assert held == (3 if name == "deferred" else 0)  # episodes 1-3 wait for the one concatenation
        assert not (root / HOLD).exists()  # nothing held is left in the dataset
    (a, b) = (sorted(r.rglob("*.mp4")) for r in roots.values())
    assert len(a) == len(b) == 1 and _packets(a[0]) == _packets(b[0])
    da, db = (_digest(r) for r in roots.values())
    videos = {k for k in da if k.endswith(".mp4")}
    assert {k: v for k, v in da.items() if k not in videos} == {
        k: v for k, v in db.items() if k not in videos
    }
