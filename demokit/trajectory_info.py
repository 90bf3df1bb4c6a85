"""``demokit info``: what is in a trajectory file, in one dictionary."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from demokit.formats.maniskill.validate import open_validated
from demokit.lengths import LengthSummary, length_summary
from demokit.seeds import duplicate_seeds
from demokit.sim import env_spec


def _steps(s: LengthSummary) -> dict[str, Any]:
    if not s.count:
        return {"total": 0, "min": 0, "median": 0.0, "max": 0}
    return {"total": s.total, "min": s.min, "median": float(s.median), "max": s.max}


def trajectory_info(path: Path | str) -> dict[str, Any]:
    with open_validated(path) as src:
        lengths = src.lengths()
        limit = src.max_episode_steps
        if limit is None:
            limit = env_spec(src.env_id)["max_episode_steps"]
        successes = [r.success for r in src.records if r.success is not None]
        over = [r.episode_id for r, n in zip(src.records, lengths, strict=True) if limit and n > limit]
        return {
            "path": str(src.h5_path),
            "env_id": src.env_id,
            "control_mode": src.control_mode,
            "obs_mode": src.obs_mode,
            "sim_backend": src.sim_backend,
            "source_type": src.header.source_type,
            "max_episode_steps": limit,
            "episodes": len(src),
            "episodes_over_step_limit": len(over),
            "episode_ids_over_step_limit": over,
            "steps": _steps(length_summary(lengths)),
            "success_rate": (sum(map(bool, successes)) / len(successes)) if successes else None,
            "duplicate_seeds": {
                str(k): v
                for k, v in duplicate_seeds((r.episode_id, r.episode_seed) for r in src.records).items()
            },
            "obs": {k: list(v) for k, v in src.obs_shapes().items()},
            "action_dim": int(src.h5[src.group_name(src.ids[0])]["actions"].shape[1]) if len(src) else None,
            "file_bytes": src.h5_path.stat().st_size + src.json_path.stat().st_size,
            "sha256": src.sha256,
        }
