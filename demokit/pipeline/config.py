"""The main job's fixed choices (tasks, modes, demo folders), its size profiles, and its configuration."""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from demokit.names import TRAJECTORY_STEM
from demokit.workspace import Workspace

TASKS = ("PickCube-v1", "PushCube-v1")
CONTROL_MODE = "pd_ee_delta_pos"
OBS_MODE = "state"
GENERATED = "scripted"  # demos/<env>/scripted
MERGED = "merged"  # demos/<env>/merged: replayed recorded demos + generated demos

PROFILES: dict[str, dict[str, Any]] = {
    # replay: recorded episodes replayed per task (None: all); generate: scripted demos per task
    # train_steps: a count, a count per task, or None (the preset's own; cpu: 2,000). PickCube needs about
    # 4,000 (65% at 2,000, 85% at 4,000: BENCHMARKS.md); eval_max_steps: the peer baselines' 100-step limit;
    # hold: frames of the final state appended to each training episode (export --hold), a count or a count per
    # task: on 100 recorded PickCube demos 20 took success_at_end from 39% to 82% (BENCHMARKS.md, "export
    # --hold"); PushCube, already 88% at the end without, scored 78% with it in one main job: not held
    "tiny": {
        "replay": 4,
        "generate": 2,
        "sizes": [3],
        "seeds": [0],
        "preset": "small",
        "train_steps": 2,
        "hold": 0,
        "eval_episodes": 1,
        "eval_max_steps": None,
    },
    "small": {
        "replay": None,
        "generate": 10,
        "sizes": [25, 100],
        "seeds": [0],
        "preset": "cpu",
        "train_steps": {"PickCube-v1": 4000, "PushCube-v1": 2000},
        "hold": {"PickCube-v1": 20},
        "eval_episodes": 50,
        "eval_max_steps": 100,
    },
    "full": {
        "replay": None,
        "generate": 40,
        "sizes": [25, 50, 100],
        "seeds": [0, 1, 2, 3, 4],
        "preset": "cpu",
        "train_steps": {"PickCube-v1": 4000, "PushCube-v1": 2000},
        "hold": {"PickCube-v1": 20},
        "eval_episodes": 100,
        "eval_max_steps": 100,
    },
}


SOURCE_CHOICES = (
    "auto",
    "embedded",
    "fixtures",
    "maniskill",
    "scripted",
)  # --source: where recorded demos come from


def _stderr(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _plain_table(rows: Sequence[Sequence[Any]], headers: Sequence[str], title: str) -> None:
    _stderr(title)
    for r in [headers, *rows]:
        _stderr("  ".join(str(c) for c in r))


@dataclasses.dataclass
class Reporter:
    """How the pipeline speaks while it runs: plain stderr by default; the CLI passes its own printers."""

    heading: Callable[[str], None] = _stderr
    line: Callable[[str], None] = _stderr
    table: Callable[[Sequence[Sequence[Any]], Sequence[str], str], None] = _plain_table


@dataclasses.dataclass
class PipelineConfig:
    workspace: Path
    fixtures: Path | None = None
    profile: str = "small"
    force: bool = False
    workers: int = 2
    overrides: dict[str, Any] = dataclasses.field(default_factory=dict)
    source: str = "auto"  # one of SOURCE_CHOICES
    report: Reporter = dataclasses.field(default_factory=Reporter)

    def value(self, key: str, ws: Workspace | None = None) -> Any:
        if key in self.overrides and self.overrides[key] is not None:
            return self.overrides[key]
        if ws is not None and key in ws.defaults.pipeline:
            return ws.defaults.pipeline[key]
        return PROFILES[self.profile][key]


@dataclasses.dataclass
class StepResult:
    name: str
    seconds: float
    made: list[str]
    note: str = ""


def exists(folder: Path) -> bool:
    return (folder / f"{TRAJECTORY_STEM}.h5").is_file() or (folder / "manifest.json").is_file()
