"""Writing what an evaluation saw: the rollouts as one ManiSkill trajectory file, and a Rerun recording."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from demokit.errors import BadInput
from demokit.formats.maniskill.read import ManiSkillSource
from demokit.formats.maniskill.write import ManiSkillWriter
from demokit.names import trajectory_paths


def merge_chunks(
    chunk_dirs: list[Path], seeds: list[int], out_dir: Path, chunk_seeds: list[list[int]] | None = None
) -> Path:
    """Join the per-worker RecordEpisode files into ``out_dir/trajectory.{h5,json}``, episodes in seed order
    with ids 0..N-1 (the same file whatever the worker count). Videos are moved beside it as ``seed<S>.mp4``."""
    by_seed: dict[int, tuple[ManiSkillSource, Any]] = {}
    sources = []
    try:
        for d in chunk_dirs:
            h5, _ = trajectory_paths(d)
            src = ManiSkillSource(h5)
            sources.append(src)
            for rec in src.records:
                by_seed[int(rec.episode_seed)] = (src, rec)
        missing = [s for s in seeds if s not in by_seed]
        if missing:
            raise BadInput(f"recording lost the episodes of seeds {missing[:5]}")
        h5_out, _ = trajectory_paths(out_dir)
        src0 = by_seed[seeds[0]][0]
        meta = src0.meta
        with ManiSkillWriter(h5_out, src0.env_info, meta.get("source_type"), meta.get("source_desc")) as w:
            for new_id, s in enumerate(seeds):
                src, rec = by_seed[s]
                w.copy_from(src.h5, rec, new_id=new_id)
    finally:
        for src in sources:
            src.close()
    for d, its in zip(chunk_dirs, chunk_seeds or [[] for _ in chunk_dirs], strict=True):
        for j, s in enumerate(its):  # RecordEpisode numbers a worker's videos 0, 1, ... in episode order
            if (d / f"{j}.mp4").is_file():
                (d / f"{j}.mp4").rename(out_dir / f"seed{s}.mp4")
        for v in d.glob("*.mp4"):
            v.rename(out_dir / f"{d.name}-{v.name}")
    return h5_out


def write_rrd(path: Path, env_id: str, episodes: list[dict[str, Any]], fps: float) -> None:
    """A Rerun recording of the rollouts: per seed, actions, reward and success over time (whole columns)."""
    import rerun as rr

    rec = rr.RecordingStream("demokit_eval", recording_id=f"eval-{env_id}")
    rec.save(str(path))
    for ep in episodes:
        arr = ep.get("arrays")
        if arr is None:
            continue
        steps = np.arange(len(arr["reward"]))
        times = [rr.TimeColumn("step", sequence=steps), rr.TimeColumn("time", duration=steps / fps)]
        base = f"eval/{env_id}/seed_{ep['seed']}"
        rec.send_columns(f"{base}/reward", indexes=times, columns=rr.Scalars.columns(scalars=arr["reward"]))
        rec.send_columns(
            f"{base}/success", indexes=times, columns=rr.Scalars.columns(scalars=arr["success"].astype(float))
        )
        for j in range(arr["action"].shape[1]):
            rec.send_columns(
                f"{base}/action/{j}", indexes=times, columns=rr.Scalars.columns(scalars=arr["action"][:, j])
            )
    rec.flush()
    rec.disconnect()
