"""The generation manifest: the run's parameters, seeds, attempt log, statistics and output files."""

from __future__ import annotations

import dataclasses
import inspect
from collections import Counter
from pathlib import Path
from typing import Any

from demokit.experts.base import Expert
from demokit.experts.generation_run import BLOCK, GenerationRun
from demokit.experts.generation_worker import SIM_BACKEND
from demokit.lengths import length_summary
from demokit.manifest import Manifest, file_entry
from demokit.manifest_types import GenerationManifest
from demokit.names import MANIFEST_FILE, trajectory_paths
from demokit.portable import write_manifest

FAILED_SUBDIR = "failed"  # DIR/failed/trajectory.{h5,json}: the failures, with keep_failed
SEED_POLICY = "demokit.seeds: from --seed upward, skipping the workspace's seeds; failures consume seeds"


def _lengths(xs: list[int]) -> dict[str, float | int | None]:
    return length_summary(xs).pick("count", "min", "max", "mean", "median", digits=3)


def _expert_inputs(ex: Expert) -> list[tuple[Path, str]]:
    found: list[tuple[Path, str]] = []
    src = inspect.getsourcefile(type(ex))
    if src:
        found.append((Path(src), "expert source"))
    return found + ex.input_files()


def _parameters(run: GenerationRun, ex: Expert) -> dict[str, Any]:
    p = dataclasses.asdict(run.params)
    return {
        **{k: p[k] for k in ("env_id", "expert", "n", "seed", "control_mode", "obs_mode")},
        **{
            k: p[k]
            for k in ("max_episode_steps", "max_episode_steps_is_env_default", "env_max_episode_steps")
        },
        "max_attempts": p["max_attempts"],
        "keep_failed": p["keep_failed"],
        "sim_backend": SIM_BACKEND,
        "scene_block": BLOCK,
        "expert_info": ex.describe(),
    }


def _seeds(run: GenerationRun) -> dict[str, Any]:
    return {
        "policy": SEED_POLICY,
        "start": run.params.seed,
        "attempted": [a.seed for a in run.log],
        "successful": [a.seed for a in run.log if a.success],
        "failed": [a.seed for a in run.log if not a.success],
        "skipped_reserved": run.skipped,
    }


def _results(run: GenerationRun, wall: float) -> dict[str, Any]:
    log = run.log
    ok = [a for a in log if a.success]
    bad = [a for a in log if not a.success]
    return {
        "complete": len(ok) >= run.params.n,
        "stopped": run.stopped,
        "attempts": len(log),
        "successes": len(ok),
        "failures": len(bad),
        "success_rate": round(len(ok) / len(log), 4) if log else None,
        "failure_reasons": dict(Counter(a.reason or "unknown" for a in bad).most_common()),
        "episode_length": _lengths([a.steps for a in ok]),
        "failed_episode_length": _lengths([a.steps for a in bad]),
        "wall_time_s": round(wall, 3),
        "successes_per_s": round(len(ok) / wall, 3) if wall > 0 else None,
        "resumed": run.previous is not None,
        "attempt_log": [a.to_dict() for a in log],
    }


def generation_manifest(run: GenerationRun, ex: Expert, wall: float) -> GenerationManifest:
    """The typed manifest of a run."""
    return GenerationManifest(**_parameters(run, ex), **_seeds(run), **_results(run, wall))


def write_generation_manifest(tmp: Path, run: GenerationRun, ex: Expert, wall: float, command: str) -> None:
    """Write ``tmp/manifest.json`` for the run whose files are in ``tmp`` (``command``: the one that ran)."""

    m = Manifest.of(generation_manifest(run, ex, wall), command=command)
    if (made_expert := ex.provenance()) is not None:
        m.add_parent(Manifest.from_dict(made_expert))
    for path, role in _expert_inputs(ex):
        m.add_input(path, role)
    files = [(trajectory_paths(tmp), "trajectory")]
    if run.params.keep_failed:
        files.append((trajectory_paths(tmp / FAILED_SUBDIR), "failed attempts"))
    for (h5p, jsp), role in files:
        for f in (h5p, jsp):
            e = file_entry(f, role)
            e["path"] = str(f.relative_to(tmp))
            m.outputs.append(e)
    write_manifest(m, tmp / MANIFEST_FILE)
