"""The main job, end to end, as a workspace: each step is a library call that can be re-run alone.

Steps so far: workspace init, ``info`` + ``validate`` of each source, the union layout. Later steps (generate,
replay, merge, subsample, export, audit, card, viz, train, eval) are added here as they land.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from demokit.layout import layout_for
from demokit.summary import trajectory_info
from demokit.validation import validate
from demokit.workspace import LAYOUT_FILE, WORKSPACE_FILE, Workspace, init_workspace, load_workspace

TASKS = ("PickCube-v1", "PushCube-v1")


@dataclasses.dataclass
class PipelineConfig:
    workspace: Path
    fixtures: Path
    tiny: bool = False
    force: bool = False


@dataclasses.dataclass
class StepResult:
    name: str
    seconds: float
    made: list[str]
    note: str = ""


def _open_workspace(cfg: PipelineConfig) -> Workspace:
    root = Path(cfg.workspace)
    if (root / WORKSPACE_FILE).is_file() and not cfg.force:
        return load_workspace(root)
    sources = [str(cfg.fixtures / env / "motionplanning" / "trajectory.h5") for env in TASKS]
    return init_workspace(root, list(TASKS), sources, force=True)


def step_inspect(ws: Workspace, cfg: PipelineConfig) -> StepResult:
    made, notes = [], []
    for env_id, paths in ws.sources.items():
        for p in paths:
            info = trajectory_info(p)
            problems = validate(p)
            if problems:
                raise click.ClickException(
                    f"{p}: {len(problems)} validation problems; first: {problems[0].line()}"
                )
            notes.append(
                f"{env_id}: {info['episodes']} episodes, {info['steps']['total']} steps, "
                f"{info['episodes_over_step_limit']} over the {info['max_episode_steps']}-step limit, "
                f"duplicate seeds {', '.join(info['duplicate_seeds']) or 'none'}"
            )
            made.append(p)
    return StepResult("info + validate", 0.0, made, "; ".join(notes))


def step_layout(ws: Workspace, cfg: PipelineConfig) -> StepResult:
    from demokit.cli_util import print_table

    layout = layout_for(list(ws.layout.get("pad_to", ws.tasks)), ws.layout.get("align", "fields"))
    path = layout.write(ws.root / LAYOUT_FILE)
    print_table(
        layout.table(),
        ["group", "indices", "field", "tasks"],
        title=f"union layout ({layout.align}): " + ", ".join(f"{g} {n}" for g, n in layout.sizes.items()),
    )
    return StepResult("layout", 0.0, [str(path)])


STEPS: list[tuple[str, Callable[[Workspace, PipelineConfig], StepResult]]] = [
    ("inspect", step_inspect),
    ("layout", step_layout),
]


def run_pipeline(cfg: PipelineConfig, only: list[str] | None = None) -> list[StepResult]:
    ws = _open_workspace(cfg)
    results = []
    for name, fn in STEPS:
        if only and name not in only:
            continue
        click.secho(f"== {name}", bold=True, err=True)
        t0 = time.perf_counter()
        r = fn(ws, cfg)
        r.seconds = time.perf_counter() - t0
        results.append(r)
    return results


def summarize(results: list[StepResult]) -> list[dict[str, Any]]:
    return [dataclasses.asdict(r) for r in results]
