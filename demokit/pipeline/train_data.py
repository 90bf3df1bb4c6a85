"""What each task's policy learns from in the main job: one demonstrator's demos, with their own statistics.

Not the merged set. The fast scripted experts (``scripted:fast``, the default until the smooth profile)
finish a task in 8-20 steps with saturated actions; the recorded (motion-planning) demos take about 70 steps
with actions within +-0.35. Mixed, the min-max action range widens to +-1 and the policy sees two speeds
(the smooth default moves at the planner's pace, but is still another demonstrator): measured on 100 + 10
fast demos at 2,000 steps, PushCube fell from
84% to 62% and PickCube from 65% to 36% success (BENCHMARKS.md, "Main job"). So a task learns from its
replayed recorded demos when it has any, else from its generated ones, as its largest split, exported with
union statistics over the same kind of demos of every task.

    runs/train-data/<env>/n<size>-seed<seed>/          the split (demokit subsample)
    runs/train-data/<env>/lerobot-n<size>-seed<seed>/  its LeRobot export (what `train` reads)
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from demokit.export.run import export_dataset
from demokit.names import TRAJECTORY_STEM, split_dirname
from demokit.pipeline.settings import CONTROL_MODE, GENERATED, OBS_MODE, PipelineConfig, StepResult
from demokit.resolve.replay import default_out
from demokit.splits.subsample import SplitGrid, eligible_episodes, subsample
from demokit.workspace import Workspace

TRAIN_DATA = "train-data"


def train_source(ws: Workspace, env_id: str) -> Path:
    """The trajectory file a task's policy learns from: its first replayed recorded file, else its
    generated demos."""

    recorded = [default_out(ws, p, OBS_MODE, CONTROL_MODE) for p in ws.sources.get(env_id, [])]
    folder = recorded[0] if recorded else ws.demo_dir(env_id, GENERATED)
    return folder / f"{TRAJECTORY_STEM}.h5"


def source_kind(ws: Workspace, env_id: str) -> str:
    return "recorded demos" if ws.sources.get(env_id) else "scripted demos"


def task_hold(value: Any, env_id: str) -> int:
    """Held frames of one task's training episodes: ``value`` is a count for every task or a table by task
    (a task it does not name holds none)."""
    if isinstance(value, dict):
        value = value.get(env_id, 0)
    return int(value or 0)


def train_size(sizes: list[int], available: int) -> int:
    """The profile's largest split size, or all the source's eligible episodes when it has fewer."""
    return min(max(sizes), available)


def train_split(ws: Workspace, cfg: PipelineConfig, env_id: str) -> tuple[int, int]:
    """(size, seed) of the split a task trains on: the profile's largest size, or fewer when the demos have
    fewer eligible episodes (e.g. ``--replay-count 100`` of demos with two repeated seeds trains on n98)."""

    settings = cfg.settings(ws)
    return train_size(list(settings.sizes), eligible_episodes(train_source(ws, env_id))), settings.seeds[0]


def train_export(ws: Workspace, cfg: PipelineConfig, env_id: str) -> Path:
    """Where the LeRobot export a task trains on goes (``train_split``)."""
    return ws.dir("runs") / TRAIN_DATA / env_id / f"lerobot-{split_dirname(*train_split(ws, cfg, env_id))}"


def train_exports(ws: Workspace) -> list[Path]:
    """The training exports written so far (what the audit, the cards and the recordings cover too)."""
    return sorted(p.parent for p in (ws.dir("runs") / TRAIN_DATA).glob("*/lerobot-*/manifest.json"))


def make_train_dataset(ws: Workspace, cfg: PipelineConfig, env_id: str) -> Path:
    """The task's training split and its LeRobot export (``train_export``), made when missing or with
    ``force``: union statistics over the same kind of demos of every task, the task's held frames."""

    export = train_export(ws, cfg, env_id)
    if (export / "manifest.json").is_file() and not cfg.force:
        return export
    size, seed = train_split(ws, cfg, env_id)
    name = split_dirname(size, seed)
    grid = SplitGrid.of([size], [seed])
    subsample(train_source(ws, env_id), export.parent, grid, force=True, command=cfg.command)
    export_dataset(
        [export.parent / name / f"{TRAJECTORY_STEM}.h5"],
        "lerobot",
        export,
        pad_to=ws.pad_to(),
        align=ws.align(),
        stats="union",
        stats_from=[train_source(ws, e) for e in ws.tasks if e != env_id],
        repo_id=f"demokit/train-{env_id}-{name}",
        hold=task_hold(cfg.settings(ws).hold, env_id),
        force=True,
        command=cfg.command,
    )
    return export


def step_train_data(ws: Workspace, cfg: PipelineConfig) -> StepResult:
    """What each task's policy learns from, as a data step of its own: audited, carded and recorded with the
    other datasets, and read as it is by ``train``."""
    made = [str(make_train_dataset(ws, cfg, env_id)) for env_id in ws.tasks]
    kinds = ", ".join(f"{env_id} on its {source_kind(ws, env_id)}" for env_id in ws.tasks)
    return StepResult("train-data", 0.0, made, f"{len(made)} training exports ({kinds})")
