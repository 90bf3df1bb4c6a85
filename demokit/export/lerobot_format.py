"""The LeRobot v3.0 writer: LeRobot's own ``LeRobotDataset`` (optionally shards in worker processes joined by
``aggregate_datasets``), the union statistics, and the ``lerobot-train`` command that works for it."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import shutil
from pathlib import Path
from typing import Any

from demokit.execution import MapOptions, executor_for
from demokit.export.plan import ExportPlan, PlannedEpisode, iter_frames
from demokit.export.write_result import WriteResult
from demokit.formats.export_frames import is_depth
from demokit.formats.lerobot.video_prefetch import VideoPrefetch
from demokit.formats.lerobot.write import VIDEO_CODEC, LeRobotWriter, fix_index_stats, sort_stats, write_stats
from demokit.formats.maniskill.read import ManiSkillSource
from demokit.layout import Layout
from demokit.pool import fork_is_safe

STORE = "the export folder is the LeRobot dataset root"


def write_lerobot(plan: ExportPlan, tmp: Path) -> WriteResult:
    """Write the dataset, its statistics (union stats replace LeRobot's own) and its train files."""
    from demokit.training.train_command import write_train_files

    _write_frames(plan, tmp)
    if plan.union is not None:
        write_stats(tmp, plan.union.stats())
    sort_stats(tmp)
    write_train_files(tmp, plan.repo_id)  # the lerobot-train command that works for it
    return WriteResult(plan.frames, STORE)


@dataclasses.dataclass
class _ShardJob:
    paths: list[str]
    plan: list[PlannedEpisode]
    layout: dict[str, Any]
    root: str
    repo_id: str
    fps: int
    cameras: dict[str, tuple[int, ...]]
    action_names: list[str] = dataclasses.field(default_factory=list)
    robot_type: str = ""


def _write_lerobot_shard(job: _ShardJob) -> int:
    """Worker: write one LeRobot dataset from a slice of the plan (also used in-process). Camera videos are
    encoded ahead in a thread (``VideoPrefetch``), started before LeRobot is imported."""

    layout = Layout.from_dict(job.layout)
    if Path(job.root).exists():  # a retried shard (its worker died): LeRobot writes a new root
        shutil.rmtree(job.root)
    sources = [ManiSkillSource(p) for p in job.paths]
    try:
        with contextlib.ExitStack() as stack:
            frames = (fr for _, fr in iter_frames(sources, job.plan, layout))
            if any(not is_depth(c) for c in job.cameras):
                items = iter(
                    stack.enter_context(VideoPrefetch(frames, Path(job.root).parent, job.fps, VIDEO_CODEC))
                )
            else:
                items = ((fr, None) for fr in frames)
            quiet_datasets()
            writer = LeRobotWriter(
                job.root, job.repo_id, job.fps, layout, job.cameras, job.action_names, job.robot_type
            )
            try:
                for fr, encoded in items:
                    writer.write(fr, encoded)
            finally:
                writer.close()
            return writer.frames
    finally:
        for s in sources:
            s.close()


def quiet_datasets() -> None:
    import logging

    try:
        import datasets

        datasets.disable_progress_bars()
    except ImportError:  # pragma: no cover
        pass
    logging.getLogger("lerobot").setLevel(logging.WARNING)
    try:  # libav's informational lines ("Starting second pass: moving the moov atom ...") are not actionable
        import av

        av.logging.set_libav_level(av.logging.ERROR)  # LeRobot hands logging back to libav's own printer
    except ImportError:  # pragma: no cover
        pass


def _shards(plan: list[PlannedEpisode], n: int) -> list[list[PlannedEpisode]]:
    """Contiguous slices with about equal frame counts (order kept, so ids match a 1-worker export)."""
    total = sum(p.length for p in plan)
    out, cur, acc = [], [], 0
    for p in plan:
        cur.append(p)
        acc += p.length
        if acc >= total * (len(out) + 1) / n and len(out) < n - 1:
            out.append(cur)
            cur = []
    if cur:
        out.append(cur)
    return out


def _write_frames(plan: ExportPlan, tmp: Path) -> None:
    """The LeRobot dataset at ``tmp``: in-process, or shards on ``workers`` workers of the executor (local
    processes or Ray tasks) joined by LeRobot."""
    sources, episodes, layout, repo_id = plan.sources, plan.episodes, plan.layout, plan.repo_id
    fps, cameras, names, workers = plan.fps, plan.cameras, plan.action_names, plan.request.workers

    paths = [str(Path(s.h5_path).resolve()) for s in sources]  # absolute: Ray workers run elsewhere

    def job(part: list[PlannedEpisode], root: Path) -> _ShardJob:
        return _ShardJob(
            paths, part, layout.to_dict(), str(root), repo_id, fps, cameras, names, plan.robot_type
        )

    tmp.rmdir()  # LeRobotDataset.create makes the root itself
    if workers <= 1 or len(episodes) < 2:
        _write_lerobot_shard(job(episodes, tmp))
        return
    from lerobot.datasets.aggregate import aggregate_datasets

    shard_dir = tmp.resolve().parent / f"{tmp.name}.shards"
    if shard_dir.exists():
        shutil.rmtree(shard_dir)
    shard_dir.mkdir()
    try:
        parts = _shards(episodes, workers)
        jobs = [job(part, shard_dir / f"shard-{i:03d}") for i, part in enumerate(parts)]
        # this process imported LeRobot and built no simulator: forked shard writers skip the imports
        start = "fork" if fork_is_safe() else "spawn"
        mapping = MapOptions(workers=min(workers, len(jobs)), start_method=start)
        list(executor_for(plan.request.executor).map(_write_lerobot_shard, jobs, mapping))
        quiet_datasets()
        with contextlib.redirect_stderr(io.StringIO()):  # aggregate_datasets' own progress bars
            aggregate_datasets(
                [f"{repo_id}-shard{i}" for i in range(len(jobs))],
                repo_id,
                roots=[Path(j.root) for j in jobs],
                aggr_root=tmp,
            )

        fix_index_stats(tmp)  # the shards' own numbering, as one writer would have written it
    finally:
        shutil.rmtree(shard_dir, ignore_errors=True)
