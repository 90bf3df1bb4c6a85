"""The export's manifest: the plan and the writer's result as an ``ExportManifest``."""

from __future__ import annotations

from typing import Any

from demokit.export.hold import HOLD_RULE
from demokit.export.plan import ExportPlan
from demokit.export.write_result import WriteResult
from demokit.formats.export_frames import TIME_PADDING
from demokit.formats.lerobot.video import STATS_NOTE
from demokit.manifest import Manifest, manifest_beside
from demokit.manifest_types import ExportManifest


def export_manifest(plan: ExportPlan, result: WriteResult) -> ExportManifest:
    """What the export was asked for, resolved to and wrote."""
    lay, req, acc = plan.layout, plan.request, plan.union
    stats_over: dict[str, Any] | str = (
        {"episodes": acc.episodes, "frames": acc.frames, "per_task": acc.env_ids}
        if acc is not None
        else "this export's frames"
    )
    return ExportManifest(
        format=plan.fmt,
        out=str(plan.out),
        repo_id=plan.repo_id,
        pad_to=lay.env_ids,
        align=lay.align,
        stats=plan.common.stats,
        stats_over=stats_over,
        stats_inputs=plan.stat_paths,
        mix=req.mix,
        workers=req.workers,
        mix_seed=req.seed if req.mix is not None else None,
        hold=req.hold or None,
        hold_rule=HOLD_RULE if req.hold else None,
        episodes=len(plan.episodes),
        frames=result.frames,
        distinct_episodes=sum(1 for p in plan.episodes if p.copy == 0),
        fps=plan.fps,
        fps_source="env control frequency (demokit.sim.control_freq)",
        control_mode=plan.common.control_mode,
        obs_modes=plan.obs_modes,
        cameras={k: list(v) for k, v in plan.cameras.items()},
        **_camera_notes(plan),
        tasks=plan.tasks,
        time_padding=TIME_PADDING,
        layout=lay.to_dict(),
        target_share=plan.share,
        episode_table=_episode_table(plan),
        reward="source rewards"
        if _has_rewards(plan.sources)
        else "sparse: 1.0 where success (source has none)",
        store=result.store,
        demonstrators=plan.demonstrators.to_dict() if plan.demonstrators is not None else None,
    )


def _camera_notes(plan: ExportPlan) -> dict[str, str]:
    """How the export stores its cameras and computes their statistics (the card repeats it)."""
    if not plan.cameras:
        return {}

    lerobot = (
        "rgb as h264 video (LeRobot's encoder settings), depth as int16 parquet `observation.depth.<cam>`"
    )
    zarr = "rgb as uint8 `data/<cam>`, depth as int16 `data/<cam>_depth`"
    notes = {
        "camera_storage": (lerobot if plan.fmt == "lerobot" else zarr) + "; depth in millimetres, lossless"
    }
    if plan.fmt == "lerobot":
        notes["camera_stats"] = STATS_NOTE
    return notes


def export_envelope(plan: ExportPlan, result: WriteResult) -> Manifest:
    """The manifest to write: the typed export manifest with its inputs and parents."""
    m = Manifest.of(export_manifest(plan, result), command=plan.request.command)
    for s in plan.sources:
        m.add_input(s.h5_path, "trajectory")
        m.add_input(s.json_path, "trajectory-json")
        m.add_parent(manifest_beside(s.h5_path))
    return m


def _episode_table(plan: ExportPlan) -> list[dict[str, Any]]:
    rows = []
    by_id = [{r.episode_id: r for r in s.records} for s in plan.sources]
    for i, p in enumerate(plan.episodes):
        src = plan.sources[p.source]
        rec = by_id[p.source][p.episode_id]
        rows.append(
            {
                "index": i,
                "env_id": p.env_id,
                "task": p.task,
                "role": p.role,
                "episode_id": p.episode_id,
                "episode_seed": rec.episode_seed,
                "reset_kwargs": rec.reset_kwargs,
                "control_mode": rec.control_mode or plan.common.control_mode,
                "elapsed_steps": rec.elapsed_steps,
                "success": rec.success,
                "length": p.length,
                "copy": p.copy,
                "copies": p.copies,
                "origin": rec.origin
                or {"file": str(src.h5_path), "sha256": src.sha256, "episode_id": p.episode_id},
            }
        )
    return rows


def _has_rewards(sources) -> bool:
    for s in sources:
        if s.records:
            g = s.h5.get(s.group_name(s.records[0].episode_id))
            return g is not None and "rewards" in g
    return False
