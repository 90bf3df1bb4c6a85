"""An export's plan: the request as given, resolved once into layout, fps, tasks, statistics and episodes.

``resolve(request, sources)`` checks what the inputs and options say against each other and returns the
``ExportPlan`` every writer (``demokit.export.writers.WRITERS``) and the manifest read.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from demokit.audit.demonstrators import Comparison, compare_sources
from demokit.envmodes import robot_of
from demokit.errors import BadInput
from demokit.execution import LOCAL, ExecutorSpec
from demokit.export.hold import check_hold, with_hold
from demokit.export.inputs import (
    camera_shapes,
    env_facts,
    export_action_names,
    open_sources,
    own_fields,
    resolve_layout,
    union_stats,
)
from demokit.export.norm_stats import STATS_CHOICES, StatsAccumulator
from demokit.formats.export_frames import Frames, episode_frames, parse_task_option, task_text
from demokit.layout import Layout
from demokit.manifest import process_command

DEFAULT_REPO_PREFIX = "demokit"


@dataclasses.dataclass
class PlannedEpisode:
    """One episode to write: which source episode, and which copy of it (mixtures repeat target data)."""

    source: int  # index into the export's sources
    episode_id: int
    env_id: str
    task: str
    role: str  # "data", "base" or "target"
    copy: int = 0  # 0-based copy number
    copies: int = 1
    length: int = 0  # frames written: the episode's steps plus its held frames
    hold: int = 0  # frames of the final state appended (demokit.export.hold)


def mixture_repeats(base_frames: int, target_lengths: list[int], share: float, seed: int) -> list[int]:
    """Copies of each target episode so target frames make up ``share`` of all frames (as near as whole
    episodes allow). Every target episode appears at least once; base data is never cut."""
    if not 0.0 < share < 1.0:
        raise BadInput(f"`mix` {share}: the target share must be between 0 and 1 (exclusive)")
    if not target_lengths:
        raise BadInput("`mix` needs target episodes")
    want = share * base_frames / (1.0 - share)
    total = float(sum(target_lengths))
    k = max(1, int(math.floor(want / total)))
    reps = [k] * len(target_lengths)
    have = k * total
    order = np.random.default_rng(seed).permutation(len(target_lengths))
    for i in order:
        add = target_lengths[i]
        if abs(have + add - want) < abs(have - want):
            reps[i] += 1
            have += add
    return reps


def plan_episodes(
    sources: list, tasks: dict[str, str], mix: float | None, seed: int, hold: int = 0
) -> tuple[list[PlannedEpisode], float | None]:
    """Episodes in write order: all inputs, or with ``mix`` the base inputs then the repeated target."""
    plan: list[PlannedEpisode] = []
    for i, src in enumerate(sources):
        role = "data" if mix is None else ("target" if i == len(sources) - 1 else "base")
        for r, n in zip(src.records, src.lengths(), strict=True):
            task = tasks[src.env_id]
            plan.append(
                PlannedEpisode(i, r.episode_id, src.env_id, task, role, length=int(n) + hold, hold=hold)
            )
    if mix is None:
        return plan, None
    if len(sources) < 2:
        raise BadInput("`mix` needs at least two inputs: BASE [BASE ...] TARGET")
    base = [p for p in plan if p.role == "base"]
    target = [p for p in plan if p.role == "target"]
    base_frames = sum(p.length for p in base)
    reps = mixture_repeats(base_frames, [p.length for p in target], mix, seed)
    out = list(base)
    for p, n in zip(target, reps, strict=True):
        out.extend(dataclasses.replace(p, copy=c, copies=n) for c in range(n))
    tf = sum(p.length for p in out if p.role == "target")
    return out, tf / (tf + base_frames)


def iter_frames(
    sources: list, plan: list[PlannedEpisode], layout: Layout
) -> Iterator[tuple[PlannedEpisode, Frames]]:
    """Each planned episode packed into frames (a repeated episode is read once)."""
    cache: dict[tuple[int, int], Frames] = {}
    for p in plan:
        key = (p.source, p.episode_id)
        fr = cache.get(key)
        if fr is None:
            src = sources[p.source]
            ep = next(src.episodes([p.episode_id], with_states=False))
            fr = episode_frames(ep, p.env_id, layout, p.task, str(src.h5_path))
            fr = with_hold(fr, ep, layout, src.control_mode, p.hold, f"{src.h5_path} episode {p.episode_id}")
            if p.copies > 1:
                cache[key] = fr
        if p.copy == p.copies - 1:
            cache.pop(key, None)
        yield p, fr


@dataclasses.dataclass
class ExportRequest:
    """What ``demokit export`` was asked for (see ``export_dataset``)."""

    paths: Sequence[Path | str]
    fmt: str
    out: Path | str
    pad_to: Sequence[str] | str | None = None
    layout: Layout | Path | str | None = None
    align: str = "fields"
    stats: str | None = None
    repo_id: str | None = None
    task: dict[str, str] | str | None = None
    mix: float | None = None
    seed: int = 0
    force: bool = False
    workers: int = 1
    stats_from: Sequence[Path | str] | None = None
    union: StatsAccumulator | None = None  # union statistics shared by several exports of one layout
    card: bool = True
    card_audit: Path | None = None  # the audit report the card summarizes (default: its workspace's)
    hold: int = 0  # frames of each episode's final state appended, holding still (demokit.export.hold)
    executor: ExecutorSpec = LOCAL  # where `workers` shards run (demokit.execution); the bytes are the same
    allow_mixed_demonstrators: bool = False  # inputs of one env from different demonstrators: no warning
    command: str = dataclasses.field(default_factory=process_command)  # recorded in its manifest


@dataclasses.dataclass
class Common:
    """What every export of one set of inputs shares: layout, tasks and the statistics choice."""

    layout: Layout
    control_mode: str
    tasks: dict[str, str]
    stats: str


@dataclasses.dataclass
class ExportPlan:
    """The resolved export: what each writer writes and what the manifest records."""

    fmt: str
    out: Path
    repo_id: str
    sources: list  # open ManiSkillSources, in input order
    common: Common
    fps: int
    obs_modes: list[str]
    cameras: dict[str, tuple[int, ...]]
    action_names: list[str]
    episodes: list[PlannedEpisode]
    union: StatsAccumulator | None  # the union statistics, None for --stats own
    stat_paths: list[str]
    request: ExportRequest
    share: float | None = None
    robot_type: str = ""  # LeRobot's info.json robot_type (``panda``)
    demonstrators: Comparison | None = None  # the inputs' demonstrators compared (two inputs or more)

    @property
    def layout(self) -> Layout:
        return self.common.layout

    @property
    def tasks(self) -> dict[str, str]:
        return self.common.tasks

    @property
    def frames(self) -> int:
        return sum(p.length for p in self.episodes)


def resolve_common(sources: list, request: ExportRequest) -> tuple[Common, dict[str, str]]:
    """The layout, control mode, task texts and statistics choice of ``sources`` under ``request`` (and the
    ``--task`` overrides as parsed)."""

    env_ids = list(dict.fromkeys(s.env_id for s in sources))
    modes = {s.control_mode for s in sources}
    if len(modes) != 1:
        raise BadInput(
            f"inputs have different control modes ({', '.join(sorted(modes))}); replay them to one"
        )
    control_mode = modes.pop()
    lay = resolve_layout(
        env_ids, control_mode, request.pad_to, request.layout, request.align, own_fields(sources)
    )
    task = request.task
    overrides = dict(task) if isinstance(task, dict) else parse_task_option(task)
    tasks = {e: task_text(e, overrides) for e in lay.env_ids}
    stats = request.stats or ("union" if len(lay.env_ids) > 1 else "own")
    return Common(lay, control_mode, tasks, stats), overrides


def _check_common(sources: list, common: Common, overrides: dict[str, str]) -> int:
    """Action sizes, one control frequency, known --task envs, a known --stats; returns the fps."""
    lay, control_mode = common.layout, common.control_mode
    for src in sources:  # the env's own action size: the schema check's reference (EnvFacts)
        if src.env_id in lay.action_dims:
            src.expect_action_dim(lay.action_dims[src.env_id], f"{src.env_id} under {control_mode}")
    fps_by_env = {e: env_facts(e, control_mode)[1] for e in dict.fromkeys(s.env_id for s in sources)}
    if len(set(fps_by_env.values())) != 1:
        raise BadInput(f"inputs run at different control frequencies {fps_by_env}; export them separately")
    unknown = [e for e in overrides if e != "*" and e not in lay.env_ids]
    if unknown:
        raise BadInput(
            f"`task` {unknown[0]}=...: {unknown[0]} is not a task of this export ({', '.join(lay.env_ids)})"
        )
    if common.stats not in STATS_CHOICES:
        raise BadInput(f"unknown `stats` {common.stats!r}: choose one of {', '.join(STATS_CHOICES)}")
    return next(iter(fps_by_env.values()))


def resolve(request: ExportRequest, sources: list) -> ExportPlan:
    """Check ``request`` against its open ``sources`` and plan the export."""
    common, overrides = resolve_common(sources, request)
    fps = _check_common(sources, common, overrides)
    hold = check_hold(request.hold)
    episodes, share = plan_episodes(sources, common.tasks, request.mix, request.seed, hold)
    if not episodes:
        raise BadInput("the inputs hold no episodes")
    cameras = camera_shapes(sources)
    names = export_action_names(common.layout, common.control_mode)
    union, stat_paths = _union(request, sources, common)
    out = Path(request.out)
    return ExportPlan(
        fmt=request.fmt,
        out=out,
        repo_id=request.repo_id or f"{DEFAULT_REPO_PREFIX}/{out.name}",
        sources=sources,
        common=common,
        fps=fps,
        obs_modes=sorted({s.obs_mode for s in sources}),
        cameras=cameras,
        action_names=names,
        episodes=episodes,
        union=union,
        stat_paths=stat_paths,
        request=request,
        share=share,
        robot_type=robot_type(sources),
        demonstrators=compare_sources(sources, request.allow_mixed_demonstrators),
    )


def robot_type(sources: list) -> str:
    """The robot of the inputs' episodes: each file's ``robot_uids``, else its env's default robot
    (``demokit.envmodes``); several robots joined by ``,``."""

    robots = []
    for s in sources:
        given = s.env_kwargs.get("robot_uids")
        robots.append(given if isinstance(given, str) and given else robot_of(s.env_id))
    return ",".join(dict.fromkeys(r for r in robots if r))


def _union(
    request: ExportRequest, sources: list, common: Common
) -> tuple[StatsAccumulator | None, list[str]]:
    """The union statistics (given, or over the inputs plus ``stats_from``) and the files they cover."""
    if common.stats != "union":
        return None, []
    acc, paths = request.union, []
    if acc is None:
        extra = open_sources(request.stats_from or [])
        try:
            acc = union_stats(sources + extra, common.layout, common.tasks)
        finally:
            for s in extra:
                s.close()
        paths = [str(s.h5_path) for s in sources + extra]
    lacking = [e for e in common.layout.env_ids if e not in acc.env_ids]
    if lacking:
        raise BadInput(
            f"`stats` union needs data of every task in the layout; none for {', '.join(lacking)}: "
            "export all tasks' inputs together, pass `stats_from` PATH, or use `stats` own"
        )
    return acc, paths
