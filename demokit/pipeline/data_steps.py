"""The main job's data steps: inspect, layout, generate, replay, merge, subsample, export."""

from __future__ import annotations

from pathlib import Path

from demokit.errors import BadInput
from demokit.export.run import export_workspace
from demokit.formats.maniskill.validate import validate
from demokit.layout import layout_for
from demokit.names import LAYOUT_FILE, TRAJECTORY_STEM
from demokit.pipeline.demos import describe_workspace
from demokit.pipeline.settings import (
    CONTROL_MODE,
    GENERATED,
    MERGED,
    OBS_MODE,
    PipelineConfig,
    StepResult,
    exists,
)
from demokit.replay.core import ReplayOptions, replay_file
from demokit.resolve.replay import default_out
from demokit.splits.merge import merge
from demokit.splits.subsample import SplitGrid, subsample
from demokit.trajectory_info import trajectory_info
from demokit.workspace import Workspace


def step_inspect(ws: Workspace, cfg: PipelineConfig) -> StepResult:

    demos = describe_workspace(ws)
    made, notes = [], [demos.line()] if demos.kind == "scripted" else []
    for env_id, paths in ws.sources.items():
        for p in paths:
            problems = validate(p)
            if problems:
                raise BadInput(f"{len(problems)} validation problems; first: {problems[0].line()}")
            info = trajectory_info(p)
            notes.append(
                f"{env_id}: {info['episodes']} episodes, {info['episodes_over_step_limit']} over the "
                f"{info['max_episode_steps']}-step limit, duplicate seeds {', '.join(info['duplicate_seeds']) or 'none'}"
            )
            made.append(p)
    return StepResult("info + validate", 0.0, made, "; ".join(notes))


def step_layout(ws: Workspace, cfg: PipelineConfig) -> StepResult:

    layout = layout_for(ws.pad_to(), ws.align())
    path = layout.write(ws.root / LAYOUT_FILE)
    sizes = ", ".join(f"{g} {n}" for g, n in layout.sizes.items())
    cfg.report.table(
        layout.table(), ["group", "indices", "field", "tasks"], f"union layout ({layout.align}): {sizes}"
    )
    return StepResult("layout", 0.0, [str(path)], sizes)


def generate_count(ws: Workspace, cfg: PipelineConfig, env_id: str) -> int:
    """Scripted demos for a task: the profile's own, plus, for a task without recorded demos, as many as
    would have been replayed (all of them: the largest split size), so the splits are the same sizes."""
    settings = cfg.settings(ws)
    if ws.sources.get(env_id):
        return settings.generate
    return settings.generate + (settings.replay if settings.replay is not None else max(settings.sizes))


def step_generate(ws: Workspace, cfg: PipelineConfig) -> StepResult:
    from demokit.experts.generate import GenerationRequest, RunOptions, generate_demos
    from demokit.resolve.generate import seed_workspace

    made, notes = [], []
    for env_id in ws.tasks:
        out = ws.demo_dir(env_id, GENERATED)
        n = generate_count(ws, cfg, env_id)
        if n <= 0:
            continue
        if exists(out) and not cfg.force:
            notes.append(f"{env_id}: up to date")
        else:
            req = GenerationRequest(env_id, "scripted", n, control_mode=CONTROL_MODE, obs_mode=OBS_MODE)
            r = generate_demos(
                req,
                out,
                RunOptions(workers=cfg.workers, force=True, command=cfg.command),
                seed_workspace(out),
            )
            notes.append(r.line())
        made.append(str(out))
    return StepResult("generate", 0.0, made, "; ".join(notes))


def step_replay(ws: Workspace, cfg: PipelineConfig) -> StepResult:

    count = cfg.settings(ws).replay
    made, notes = [], []
    for env_id, paths in ws.sources.items():
        for p in paths:
            out = default_out(ws, p, OBS_MODE, CONTROL_MODE)
            if exists(out) and not cfg.force:
                notes.append(f"{env_id}: up to date")
            else:
                r = replay_file(
                    p,
                    out,
                    ReplayOptions(CONTROL_MODE, OBS_MODE, cfg.workers, count, command=cfg.command),
                    force=True,
                )
                notes.append(f"{env_id}: {r.line()}")
            made.append(str(out))
    return StepResult("replay", 0.0, made, "; ".join(notes) or "no recorded demos to replay")


def _merge_inputs(ws: Workspace, env_id: str) -> list[Path]:

    inputs = [default_out(ws, p, OBS_MODE, CONTROL_MODE) for p in ws.sources.get(env_id, [])]
    inputs.append(ws.demo_dir(env_id, GENERATED))
    return [d / f"{TRAJECTORY_STEM}.h5" for d in inputs if (d / f"{TRAJECTORY_STEM}.h5").is_file()]


def step_merge(ws: Workspace, cfg: PipelineConfig) -> StepResult:

    made, notes = [], []
    for env_id in ws.tasks:
        out = ws.demo_dir(env_id, MERGED)
        if exists(out) and not cfg.force:
            notes.append(f"{env_id}: up to date")
        else:
            r = merge(_merge_inputs(ws, env_id), out, force=True, command=cfg.command)
            notes.append(f"{env_id}: {r.line()}")
        made.append(str(out))
    return StepResult("merge", 0.0, made, "; ".join(notes))


def step_subsample(ws: Workspace, cfg: PipelineConfig) -> StepResult:

    sizes, seeds = list(cfg.settings(ws).sizes), list(cfg.settings(ws).seeds)
    made, notes = [], []
    for env_id in ws.tasks:
        out = ws.split_root(env_id, MERGED)
        if out.is_dir() and any(out.iterdir()) and not cfg.force:
            notes.append(f"{env_id}: up to date")
        else:
            grid = SplitGrid.of(sizes, seeds)
            results = subsample(ws.demo_dir(env_id, MERGED), out, grid, force=True, command=cfg.command)
            notes.append(f"{env_id}: {len(results)} subsets")
        made.append(str(out))
    return StepResult("subsample", 0.0, made, f"sizes {sizes} x seeds {seeds}; " + "; ".join(notes))


def exports(ws: Workspace) -> list[Path]:
    root = ws.dir("exports")
    return sorted(p.parent for p in root.glob("*/*/*/*/manifest.json"))


def step_export(ws: Workspace, cfg: PipelineConfig) -> StepResult:

    existing = exports(ws)
    if existing and not cfg.force:
        return StepResult("export", 0.0, [str(ws.dir("exports"))], f"up to date ({len(existing)} exports)")
    results = export_workspace(ws, formats=["lerobot", "zarr"], force=True, workers=1, command=cfg.command)
    warned = [w for r in results for w in r.warnings]  # episodes shorter than the policy horizon
    more = f"; {len(warned)} warnings, the first: {warned[0]}" if warned else ""
    return StepResult(
        "export", 0.0, [str(ws.dir("exports"))], f"{len(results)} exports (LeRobot + zarr), union stats{more}"
    )
