"""The zarr writer: a Diffusion Policy replay buffer (zarr format 2) with ``stats.json`` beside the store."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from demokit.export.norm_stats import StatsAccumulator, stats_to_json
from demokit.export.plan import ExportPlan, iter_frames
from demokit.export.write_result import WriteResult
from demokit.formats.export_frames import is_depth
from demokit.formats.zarr.write import ZarrWriter
from demokit.layout import ENV_STATE as ENV_STATE_KEY
from demokit.layout import STATE as STATE_KEY
from demokit.layout import Layout

STATS_FILE = "stats.json"  # zarr exports: the normalization stats beside the store
STORE = "the export folder is the zarr (format 2) replay buffer"


def write_zarr(plan: ExportPlan, tmp: Path) -> WriteResult:
    """Write the store and its statistics: the union's, or (``--stats own``) its distinct episodes'."""

    lay = plan.layout
    writer, own = ZarrWriter(tmp), StatsAccumulator()
    for p, fr in iter_frames(plan.sources, plan.episodes, lay):
        writer.write(fr)
        if p.copy == 0:
            own.add(fr)
    writer.close()
    about = _zarr_attrs(lay, plan.fps, plan.common.control_mode, plan.tasks, plan.action_names, plan.cameras)
    writer.describe(about, _zarr_array_attrs(lay, about["action_names"], about["cameras"]))
    stats = (plan.union or own).stats()
    (tmp / STATS_FILE).write_text(json.dumps(stats_to_json(stats), indent=1) + "\n")
    return WriteResult(plan.frames, STORE)


def _zarr_attrs(
    lay: Layout, fps: int, control_mode: str, tasks: dict[str, str], names: list[str], cameras: dict
) -> dict[str, Any]:
    """The store's own description (root ``.zattrs``; each array's repeats it)."""
    return {
        "format": "Diffusion Policy replay buffer (demokit export)",
        "fps": fps,
        "env_ids": lay.env_ids,
        "control_mode": control_mode,
        "tasks": tasks,
        "state": f"{STATE_KEY} then {ENV_STATE_KEY}, padded to the layout",
        "state_names": lay.dim_names(STATE_KEY) + lay.dim_names(ENV_STATE_KEY),
        "action_names": names,
        "cameras": sorted(cameras),
        "layout": lay.to_dict(),
    }


def _zarr_array_attrs(lay: Layout, names: list[str], cameras: list[str]) -> dict[str, dict[str, Any]]:
    n_state = lay.sizes[STATE_KEY]
    out: dict[str, dict[str, Any]] = {
        "data/state": {
            "names": lay.dim_names(STATE_KEY) + lay.dim_names(ENV_STATE_KEY),
            "parts": {STATE_KEY: [0, n_state], ENV_STATE_KEY: [n_state, n_state + lay.sizes[ENV_STATE_KEY]]},
        },
        "data/action": {"names": names},
        "data/reward": {"description": "reward of the step"},
        "data/done": {"description": "true on the last frame of an episode"},
        "data/success": {"description": "the env's success flag after the step"},
        "meta/episode_ends": {"description": "end index (exclusive) of each episode in data/*"},
    }
    for cam in cameras:
        what = "depth, int16 millimetres" if is_depth(cam) else "rgb"
        out[f"data/{cam}"] = {
            "names": ["height", "width", "channels"],
            "description": f"camera {cam}, {what}",
        }
    return out
