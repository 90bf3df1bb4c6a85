"""The main job's fixed choices (tasks, modes, demo folders), its size profiles, and its configuration."""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from demokit.errors import BadInput
from demokit.manifest import process_command
from demokit.names import TRAJECTORY_STEM, WORKSPACE_FILE
from demokit.table_check import COUNT0, COUNTS0, PER_TASK, TEXT, check_table
from demokit.workspace import Workspace

TASKS = ("PickCube-v1", "PushCube-v1")
CONTROL_MODE = "pd_ee_delta_pos"
OBS_MODE = "state"
GENERATED = "scripted"  # demos/<env>/scripted
MERGED = "merged"  # demos/<env>/merged: replayed recorded demos + generated demos


@dataclasses.dataclass(frozen=True)
class Profile:
    """The main job's sizes and choices: one of ``PROFILES``, with ``[defaults.pipeline]`` of demokit.toml and
    then the command's flags over it (``PipelineConfig.settings``), each value checked once.

    replay: recorded episodes replayed per task (None: all); generate: scripted demos per task; train_steps:
    a count, a count per task, or None (the preset's own; cpu: 2,000). PickCube needs about 4,000 (65% at
    2,000, 85% at 4,000: BENCHMARKS.md); eval_max_steps: the peer baselines' 100-step limit; hold: frames of
    the final state appended to each training episode (export --hold), a count or a count per task: on 100
    recorded PickCube demos 20 took success_at_end from 39% to 82% (BENCHMARKS.md, "export --hold");
    PushCube, already 88% at the end without, scored 78% with it in one main job: not held."""

    replay: int | None
    generate: int
    sizes: tuple[int, ...]
    seeds: tuple[int, ...]
    preset: str
    train_steps: int | dict[str, int] | None
    hold: int | dict[str, int]
    eval_episodes: int
    eval_max_steps: int | None

    def over(self, values: Mapping[str, Any], where: str) -> Profile:
        """This profile with ``values`` (None: not given) in place of its own, each checked
        (``table_check``: BadInput naming ``where`` and the key); lists become tuples."""
        given = {k: v for k, v in values.items() if v is not None}
        check_table(given, PROFILE_KEYS, where)
        given = {k: tuple(v) if isinstance(v, list) else v for k, v in given.items()}
        return dataclasses.replace(self, **given)


PROFILE_KEYS = {  # each Profile field's kind (demokit.table_check), as [defaults.pipeline] and the flags give it
    "replay": COUNT0,
    "generate": COUNT0,
    "sizes": COUNTS0,
    "seeds": COUNTS0,
    "preset": TEXT,
    "train_steps": PER_TASK,
    "hold": PER_TASK,
    "eval_episodes": COUNT0,
    "eval_max_steps": COUNT0,
}


PROFILES: dict[str, Profile] = {
    "tiny": Profile(
        replay=4,
        generate=2,
        sizes=(3,),
        seeds=(0,),
        preset="small",
        train_steps=2,
        hold=0,
        eval_episodes=1,
        eval_max_steps=None,
    ),
    "small": Profile(
        replay=None,
        generate=10,
        sizes=(25, 100),
        seeds=(0,),
        preset="cpu",
        train_steps={"PickCube-v1": 4000, "PushCube-v1": 2000},
        hold={"PickCube-v1": 20},
        eval_episodes=50,
        eval_max_steps=100,
    ),
    "full": Profile(
        replay=None,
        generate=40,
        sizes=(25, 50, 100),
        seeds=(0, 1, 2, 3, 4),
        preset="cpu",
        train_steps={"PickCube-v1": 4000, "PushCube-v1": 2000},
        hold={"PickCube-v1": 20},
        eval_episodes=100,
        eval_max_steps=100,
    ),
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
    command: str = dataclasses.field(default_factory=process_command)  # what every step's manifests record
    _settings: dict[str, Profile] = dataclasses.field(default_factory=dict, repr=False, compare=False)

    def settings(self, ws: Workspace | None = None) -> Profile:
        """The profile's values, with the workspace's ``[defaults.pipeline]`` and then the flags
        (``overrides``) over them: checked once (a wrong key or value: BadInput naming demokit.toml and the
        key), the same object after that."""
        key = str(ws.root) if ws is not None else ""
        if key not in self._settings:
            if self.profile not in PROFILES:
                raise BadInput(f"unknown profile {self.profile!r}: choose one of {', '.join(PROFILES)}")
            values = PROFILES[self.profile]
            if ws is not None and ws.defaults.pipeline:
                values = values.over(ws.defaults.pipeline, f"{ws.root / WORKSPACE_FILE}: [defaults.pipeline]")
            self._settings[key] = values.over(self.overrides, "the main job's option")
        return self._settings[key]


@dataclasses.dataclass
class StepResult:
    name: str
    seconds: float
    made: list[str]
    note: str = ""


def exists(folder: Path) -> bool:
    return (folder / f"{TRAJECTORY_STEM}.h5").is_file() or (folder / "manifest.json").is_file()
