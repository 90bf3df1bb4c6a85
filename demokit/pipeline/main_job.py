"""The main job's steps in order, and running them (``run_pipeline``): each step is one library call, skipped when its outputs are up to date."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path

from demokit.envmodes import check_modes
from demokit.pipeline.data_steps import (
    step_export,
    step_generate,
    step_inspect,
    step_layout,
    step_merge,
    step_replay,
    step_subsample,
)
from demokit.pipeline.demos import DemoSource, open_workspace
from demokit.pipeline.report_steps import (
    step_audit,
    step_cards,
    step_eval,
    step_train,
    step_viz,
)
from demokit.pipeline.settings import (
    CONTROL_MODE,
    OBS_MODE,
    PipelineConfig,
    StepResult,
)
from demokit.pipeline.train_data import step_train_data
from demokit.workspace import Workspace

STEPS: list[tuple[str, Callable[[Workspace, PipelineConfig], StepResult]]] = [
    ("inspect", step_inspect),
    ("layout", step_layout),
    ("generate", step_generate),
    ("replay", step_replay),
    ("merge", step_merge),
    ("subsample", step_subsample),
    ("export", step_export),
    ("train-data", step_train_data),
    ("audit", step_audit),
    ("cards", step_cards),
    ("viz", step_viz),
    ("train", step_train),
    ("eval", step_eval),
]


@dataclasses.dataclass
class PipelineRun:
    """What a run did: its workspace, where its demos came from, and each step's result."""

    workspace: Path
    demos: DemoSource
    steps: list[StepResult]


def run_pipeline(cfg: PipelineConfig, only: list[str] | None = None) -> PipelineRun:
    cfg.settings()  # an unknown profile or a wrong flag value: refused before the workspace is touched
    ws, demos = open_workspace(cfg)
    cfg.settings(ws)  # and a wrong [defaults.pipeline] of its demokit.toml, before any step runs
    for env_id in ws.tasks:  # every task's robot and env take the pipeline's modes, before any step runs
        check_modes(env_id, CONTROL_MODE, OBS_MODE)
    cfg.report.line(demos.line())
    results = []
    for name, fn in STEPS:
        if only and name not in only:
            continue
        cfg.report.heading(f"== {name}")
        t0 = time.perf_counter()
        r = fn(ws, cfg)
        r.seconds = time.perf_counter() - t0
        results.append(r)
    return PipelineRun(ws.root, demos, results)
