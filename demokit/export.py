"""Export ManiSkill trajectories to LeRobot v3.0 or Diffusion Policy zarr, padded to a shared Layout.

``export_dataset`` is the one library call (the CLI and tests call it): it plans the episodes (mixture
repeats included), packs each into T frames (see ``demokit.converters.frames`` for the time-padding rule),
writes them with the format's writer inside an atomic temporary sibling of ``out`` (optionally as shards in
worker processes joined by LeRobot's ``aggregate_datasets``), writes the statistics, ``manifest.json`` and
``layout.json``, and renames the folder into place.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import os
import shutil
from collections.abc import Iterator, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from demokit.atomic import atomic_dir, check_writable
from demokit.converters.frames import (
    TIME_PADDING,
    Frames,
    camera_names,
    episode_frames,
    is_depth,
    task_text,
)
from demokit.converters.stats import STATS_CHOICES, StatsAccumulator, stats_to_json
from demokit.errors import BadInput
from demokit.layout import ALIGNMENTS, Layout, layout_for
from demokit.layout import ENV_STATE as ENV_STATE_KEY
from demokit.layout import STATE as STATE_KEY
from demokit.manifest import Manifest, manifest_beside
from demokit.outguard import releases_claims
from demokit.workspace import LAYOUT_FILE, MANIFEST_FILE

FORMATS = ("lerobot", "zarr")
DEFAULT_REPO_PREFIX = "demokit"
STATS_FILE = "stats.json"  # zarr exports: the normalization stats beside the store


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
    length: int = 0


@dataclasses.dataclass
class ExportResult:
    out: Path
    format: str
    episodes: int
    frames: int
    env_ids: list[str]
    fps: int
    stats: str
    layout: Layout
    manifest: Manifest
    target_share: float | None = None
    card: Path | None = None


# --- inputs -------------------------------------------------------------------------------------------
def _open_sources(paths: Sequence[Path | str]):
    from demokit.sources.maniskill import ManiSkillSource
    from demokit.validation import open_checked

    out = []
    for p in paths:
        # the env id and control mode are ManiSkill's (remembered per version, no ManiSkill import)
        src = open_checked(p)
        if not isinstance(src, ManiSkillSource):
            raise BadInput(f"{p}: export reads ManiSkill trajectory files (.h5 + .json)")
        if src.obs_mode in ("none", "", None):
            raise BadInput(
                f"{src.h5_path}: has no observations (obs_mode none); "
                "run `demokit replay --obs-mode state` first"
            )
        out.append(src)
    return out


@lru_cache(maxsize=32)
def env_facts(env_id: str, control_mode: str) -> tuple[int, int]:
    """(action size, control frequency in Hz) of ``env_id`` under ``control_mode`` (demokit.envfacts)."""
    from demokit.envfacts import env_facts as facts_of

    facts = facts_of(env_id, control_mode)
    hz = facts.control_freq
    if abs(hz - round(hz)) > 1e-6:
        raise BadInput(f"{env_id}: control frequency {hz} Hz is not a whole number of frames per second")
    return facts.action_dim, int(round(hz))


def resolve_layout(
    env_ids: list[str],
    control_mode: str,
    pad_to: Sequence[str] | str | None = None,
    layout: Layout | Path | str | None = None,
    align: str = "fields",
    own: dict | None = None,
) -> Layout:
    """The export's layout: a layout file, the union of ``pad_to``, or the sources' own tasks (``own``:
    the fields each input env's files hold, ``sources.obs_fields.file_task_fields``)."""
    if align not in ALIGNMENTS:
        raise BadInput(f"unknown alignment {align!r}: choose one of {', '.join(ALIGNMENTS)}")
    if layout is not None and pad_to:
        raise BadInput("give --pad-to or --layout, not both")
    if layout is not None:
        lay = layout if isinstance(layout, Layout) else Layout.read(layout)
    else:
        tasks = _split_envs(pad_to) if pad_to else list(env_ids)
        for e in env_ids:
            if e not in tasks:
                raise BadInput(f"--pad-to {','.join(tasks)} does not include {e}, the env of an input")
        action_dims = {e: env_facts(e, control_mode)[0] for e in tasks}
        lay = layout_for(tasks, align, action_dims, own)
    missing = [e for e in env_ids if e not in lay.tasks]
    if missing:
        raise BadInput(
            f"the layout covers {', '.join(lay.env_ids)}, not {', '.join(missing)} (mismatched layout)"
        )
    if not lay.action_dims:
        lay = Layout.build(
            list(lay.tasks.values()), lay.align, {e: env_facts(e, control_mode)[0] for e in lay.tasks}
        )
    return lay


def _own_fields(sources: list) -> dict:
    """{env id: the state fields its input files hold} (any obs mode, exported as it is)."""
    from demokit.layout import task_fields
    from demokit.sources.obs_fields import file_task_fields

    return file_task_fields(sources, task_fields)


def _split_envs(pad_to: Sequence[str] | str) -> list[str]:
    items = [pad_to] if isinstance(pad_to, str) else list(pad_to)
    return list(dict.fromkeys(e.strip() for s in items for e in s.split(",") if e.strip()))


def export_action_names(layout: Layout, control_mode: str) -> list[str]:
    """What each action dimension of the layout commands (``ee.dx`` ... ``gripper``; ``pad`` past every
    task's own size), from the controller of the layout's widest task (demokit.audit.spec)."""
    from demokit.audit.spec import action_spec
    from demokit.converters.lerobot import action_names

    if not layout.action_dims:
        return []
    widest = max(layout.action_dims, key=lambda e: layout.action_dims[e])
    return action_names(layout, action_spec(widest, control_mode).names)


# --- mixtures -------------------------------------------------------------------------------------------
def mixture_repeats(base_frames: int, target_lengths: list[int], share: float, seed: int) -> list[int]:
    """Copies of each target episode so target frames make up ``share`` of all frames (as near as whole
    episodes allow). Every target episode appears at least once; base data is never cut."""
    if not 0.0 < share < 1.0:
        raise BadInput(f"--mix {share}: the target share must be between 0 and 1 (exclusive)")
    if not target_lengths:
        raise BadInput("--mix needs target episodes")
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
    sources: list, tasks: dict[str, str], mix: float | None, seed: int
) -> tuple[list[PlannedEpisode], float | None]:
    """Episodes in write order: all inputs, or with ``mix`` the base inputs then the repeated target."""
    plan: list[PlannedEpisode] = []
    for i, src in enumerate(sources):
        role = "data" if mix is None else ("target" if i == len(sources) - 1 else "base")
        for r, n in zip(src.records, src.lengths(), strict=True):
            plan.append(PlannedEpisode(i, r.episode_id, src.env_id, tasks[src.env_id], role, length=int(n)))
    if mix is None:
        return plan, None
    if len(sources) < 2:
        raise BadInput("--mix needs at least two inputs: BASE [BASE ...] TARGET")
    base = [p for p in plan if p.role == "base"]
    target = [p for p in plan if p.role == "target"]
    base_frames = sum(p.length for p in base)
    reps = mixture_repeats(base_frames, [p.length for p in target], mix, seed)
    out = list(base)
    for p, n in zip(target, reps, strict=True):
        out.extend(dataclasses.replace(p, copy=c, copies=n) for c in range(n))
    tf = sum(p.length for p in out if p.role == "target")
    return out, tf / (tf + base_frames)


# --- frames -------------------------------------------------------------------------------------------
def _iter_frames(
    sources: list, plan: list[PlannedEpisode], layout: Layout
) -> Iterator[tuple[PlannedEpisode, Frames]]:
    cache: dict[tuple[int, int], Frames] = {}
    for p in plan:
        key = (p.source, p.episode_id)
        fr = cache.get(key)
        if fr is None:
            src = sources[p.source]
            ep = next(src.episodes([p.episode_id], with_states=False))
            fr = episode_frames(ep, p.env_id, layout, p.task, str(src.h5_path))
            if p.copies > 1:
                cache[key] = fr
        if p.copy == p.copies - 1:
            cache.pop(key, None)
        yield p, fr


def _cameras(sources: list) -> dict[str, tuple[int, ...]]:
    """Camera streams (``converters.frames.camera_names``: rgb, and ``<cam>_depth``) and per-step shapes,
    which every input must share (read from the first episode's headers)."""
    from demokit.sources.obs_fields import source_contents

    shapes: dict[str, tuple[int, ...]] | None = None
    for src in sources:
        if not src.records:
            continue
        cams = camera_names(source_contents(src))
        if shapes is not None and cams != shapes:
            raise BadInput(f"{src.h5_path}: cameras {cams} differ from the other inputs' {shapes}")
        shapes = cams
    return shapes or {}


def union_stats(stat_sources: list, layout: Layout, tasks: dict[str, str]) -> StatsAccumulator:
    """Statistics over every distinct episode of ``stat_sources`` (ManiSkill files with observations)."""
    acc = StatsAccumulator()
    for src in stat_sources:
        if src.env_id not in layout.tasks:
            raise BadInput(f"{src.h5_path}: {src.env_id} is not in the layout ({', '.join(layout.env_ids)})")
        for ep in src.episodes(with_states=False):
            acc.add(
                episode_frames(ep, src.env_id, layout, tasks.get(src.env_id, ""), str(src.h5_path), False)
            )
    return acc


# --- writing ------------------------------------------------------------------------------------------
@dataclasses.dataclass
class _ShardJob:
    paths: list[str]
    plan: list[PlannedEpisode]
    layout: dict[str, Any]
    root: str
    repo_id: str
    fps: int
    cameras: dict[str, tuple[int, ...]]
    action_names: list[str] = dataclasses.field(default_factory=list)


def _write_lerobot_shard(job: _ShardJob) -> int:
    """Worker: write one LeRobot dataset from a slice of the plan (also used in-process)."""
    from demokit.converters.lerobot import LeRobotWriter
    from demokit.sources.maniskill import ManiSkillSource

    _quiet()
    layout = Layout.from_dict(job.layout)
    sources = [ManiSkillSource(p) for p in job.paths]
    try:
        writer = LeRobotWriter(job.root, job.repo_id, job.fps, layout, job.cameras, job.action_names)
        try:
            for _, fr in _iter_frames(sources, job.plan, layout):
                writer.write(fr)
        finally:
            writer.close()
        return writer.frames
    finally:
        for s in sources:
            s.close()


def _quiet() -> None:
    import logging

    try:
        import datasets

        datasets.disable_progress_bars()
    except ImportError:  # pragma: no cover
        pass
    logging.getLogger("lerobot").setLevel(logging.WARNING)
    try:  # libav's informational lines ("Starting second pass: moving the moov atom ...") are not actionable
        import av

        av.logging.set_libav_level(av.logging.ERROR)  # LeRobot hands logging back to libav's own printer
    except ImportError:  # pragma: no cover
        pass


def _shards(plan: list[PlannedEpisode], n: int) -> list[list[PlannedEpisode]]:
    """Contiguous slices with about equal frame counts (order kept, so ids match a 1-worker export)."""
    total = sum(p.length for p in plan)
    out, cur, acc = [], [], 0
    for p in plan:
        cur.append(p)
        acc += p.length
        if acc >= total * (len(out) + 1) / n and len(out) < n - 1:
            out.append(cur)
            cur = []
    if cur:
        out.append(cur)
    return out


def _write_lerobot(
    tmp: Path,
    sources: list,
    plan: list[PlannedEpisode],
    layout: Layout,
    repo_id: str,
    fps: int,
    cameras: dict[str, tuple[int, ...]],
    workers: int,
    names: list[str],
) -> None:
    from demokit.pool import fork_is_safe, ordered_map

    paths = [str(s.h5_path) for s in sources]
    tmp.rmdir()  # LeRobotDataset.create makes the root itself
    if workers <= 1 or len(plan) < 2:
        _write_lerobot_shard(_ShardJob(paths, plan, layout.to_dict(), str(tmp), repo_id, fps, cameras, names))
        return
    from lerobot.datasets.aggregate import aggregate_datasets

    shard_dir = tmp.parent / f"{tmp.name}.shards"
    if shard_dir.exists():
        shutil.rmtree(shard_dir)
    shard_dir.mkdir()
    try:
        parts = _shards(plan, workers)
        jobs = [
            _ShardJob(
                paths, part, layout.to_dict(), str(shard_dir / f"shard-{i:03d}"), repo_id, fps, cameras, names
            )
            for i, part in enumerate(parts)
        ]
        # this process imported LeRobot and built no simulator: forked shard writers skip the imports
        start = "fork" if fork_is_safe() else "spawn"
        list(ordered_map(_write_lerobot_shard, jobs, min(workers, len(jobs)), start_method=start))
        _quiet()
        with contextlib.redirect_stderr(io.StringIO()):  # aggregate_datasets' own progress bars
            aggregate_datasets(
                [f"{repo_id}-shard{i}" for i in range(len(jobs))],
                repo_id,
                roots=[Path(j.root) for j in jobs],
                aggr_root=tmp,
            )
        from demokit.converters.lerobot import fix_index_stats

        fix_index_stats(tmp)  # the shards' own numbering, as one writer would have written it
    finally:
        shutil.rmtree(shard_dir, ignore_errors=True)


def _write_zarr(
    tmp: Path, sources: list, plan: list[PlannedEpisode], layout: Layout, about: dict[str, Any]
) -> StatsAccumulator:
    """Write the store (``about``: what its attributes say, see ``_zarr_attrs``); returns the statistics
    of its distinct episodes (for ``--stats own``)."""
    from demokit.converters.zarr_store import ZarrWriter

    writer, own = ZarrWriter(tmp), StatsAccumulator()
    for p, fr in _iter_frames(sources, plan, layout):
        writer.write(fr)
        if p.copy == 0:
            own.add(fr)
    writer.close()
    writer.describe(about, _zarr_array_attrs(layout, about["action_names"], about["cameras"]))
    return own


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
        out[f"data/{cam}"] = {"names": ["height", "width", "channels"], "description": f"camera {cam}, {what}"}
    return out


# --- the export -----------------------------------------------------------------------------------------
@releases_claims
def export_dataset(
    paths: Sequence[Path | str],
    fmt: str,
    out: Path | str,
    pad_to: Sequence[str] | str | None = None,
    layout: Layout | Path | str | None = None,
    align: str = "fields",
    stats: str | None = None,
    repo_id: str | None = None,
    task: dict[str, str] | str | None = None,
    mix: float | None = None,
    seed: int = 0,
    force: bool = False,
    workers: int = 1,
    stats_from: Sequence[Path | str] | None = None,
    union: StatsAccumulator | None = None,
    card: bool = True,
) -> ExportResult:
    """Write one export of ``paths`` (ManiSkill files with observations) at ``out``; see the module doc.

    ``stats``: ``own`` or ``union`` (default ``union`` when the layout has several tasks). Union statistics
    are computed over the inputs plus ``stats_from`` (other tasks' files), or taken from ``union`` (an
    accumulator shared by several exports of one layout); every task of the layout must contribute data.
    """
    from demokit.converters.frames import parse_task_option

    if fmt not in FORMATS:
        raise BadInput(f"unknown export format {fmt!r}: choose one of {', '.join(FORMATS)}")
    if not paths:
        raise BadInput("export needs at least one input trajectory")
    out = Path(out)
    check_writable(out, force, [*paths, *(stats_from or [])])
    overrides = parse_task_option(task) if not isinstance(task, dict) else dict(task)
    sources = _open_sources(paths)
    with contextlib.ExitStack() as stack:
        for src in sources:
            stack.callback(src.close)
        env_ids = list(dict.fromkeys(s.env_id for s in sources))
        modes = {s.control_mode for s in sources}
        if len(modes) != 1:
            raise BadInput(
                f"inputs have different control modes ({', '.join(sorted(modes))}); replay them to one"
            )
        control_mode = modes.pop()
        obs_modes = {s.obs_mode for s in sources}
        lay = resolve_layout(env_ids, control_mode, pad_to, layout, align, _own_fields(sources))
        for src in sources:  # the env's own action size: the schema check's reference (EnvFacts)
            if src.env_id in lay.action_dims:
                src.expect_action_dim(lay.action_dims[src.env_id], f"{src.env_id} under {control_mode}")
        fps_by_env = {e: env_facts(e, control_mode)[1] for e in env_ids}
        if len(set(fps_by_env.values())) != 1:
            raise BadInput(
                f"inputs run at different control frequencies {fps_by_env}; export them separately"
            )
        fps = next(iter(fps_by_env.values()))
        tasks = {e: task_text(e, overrides) for e in lay.env_ids}
        unknown = [e for e in overrides if e != "*" and e not in lay.env_ids]
        if unknown:
            raise BadInput(
                f"--task {unknown[0]}=...: {unknown[0]} is not a task of this export ({', '.join(lay.env_ids)})"
            )
        stats = stats or ("union" if len(lay.env_ids) > 1 else "own")
        if stats not in STATS_CHOICES:
            raise BadInput(f"unknown --stats {stats!r}: choose one of {', '.join(STATS_CHOICES)}")

        plan, share = plan_episodes(sources, tasks, mix, seed)
        if not plan:
            raise BadInput("the inputs hold no episodes")
        cameras = _cameras(sources)
        names = export_action_names(lay, control_mode)

        acc = None
        stat_paths: list[str] = []
        if stats == "union":
            if union is not None:
                acc = union
            else:
                extra = _open_sources(stats_from or [])
                try:
                    acc = union_stats(sources + extra, lay, tasks)
                finally:
                    for s in extra:
                        s.close()
                stat_paths = [str(s.h5_path) for s in sources + extra]
            lacking = [e for e in lay.env_ids if e not in acc.env_ids]
            if lacking:
                raise BadInput(
                    f"--stats union needs data of every task in the layout; none for {', '.join(lacking)}: "
                    "export all tasks' inputs together, pass --stats-from PATH, or use --stats own"
                )

        repo_id = repo_id or f"{DEFAULT_REPO_PREFIX}/{out.name}"
        with atomic_dir(out, force=force) as tmp:
            if fmt == "lerobot":
                _write_lerobot(tmp, sources, plan, lay, repo_id, fps, cameras, workers, names)
            else:
                about = _zarr_attrs(lay, fps, control_mode, tasks, names, cameras)
                own = _write_zarr(tmp, sources, plan, lay, about)
            stats_written = None
            if acc is not None:
                numeric = acc.stats()
                stats_written = stats_to_json(numeric)
                if fmt == "lerobot":
                    from demokit.converters.lerobot import write_stats

                    write_stats(tmp, numeric)
            if fmt == "lerobot":
                from demokit.converters.lerobot import sort_stats
                from demokit.converters.train_command import write_train_files

                sort_stats(tmp)
                write_train_files(tmp, repo_id)  # the lerobot-train command that works for it
            if fmt == "zarr":
                (tmp / STATS_FILE).write_text(
                    json.dumps(stats_written or stats_to_json(own.stats()), indent=1) + "\n"
                )
            lay.write(tmp / LAYOUT_FILE)
            spec = _ExportSpec(
                fmt=fmt,
                out=out,
                repo_id=repo_id,
                layout=lay,
                fps=fps,
                tasks=tasks,
                control_mode=control_mode,
                obs_modes=sorted(obs_modes),
                cameras=cameras,
                stats=stats,
                stat_paths=stat_paths,
                mix=mix,
                seed=seed,
                share=share,
                workers=workers,
            )
            manifest = _manifest(spec, sources, plan, acc)
            manifest.write(tmp / MANIFEST_FILE)
            inside = _card_inside(tmp, out) if card else None
        frames = sum(p.length for p in plan)
        result = ExportResult(out, fmt, len(plan), frames, lay.env_ids, fps, stats, lay, manifest, share)
        if card:
            result.card = inside or _write_card(out)
        return result


def _card_inside(tmp: Path, out: Path) -> Path | None:
    """Outside a workspace the card is the export's ``README.md``, written before the rename."""
    from demokit.cards import card_inside

    return card_inside(tmp, out)


def _write_card(out: Path) -> Path | None:
    """Inside a workspace the data card is ``data_cards/<dataset>.md`` (demokit.cards), a file of its own
    written after the export is in place."""
    from demokit.cards import write_card

    return write_card(out, force=True)


@dataclasses.dataclass(frozen=True)
class _ExportSpec:
    """What an export was asked for and resolved to, as its manifest records it."""

    fmt: str
    out: Path
    repo_id: str
    layout: Layout
    fps: int
    tasks: dict[str, str]
    control_mode: str
    obs_modes: list[str]
    cameras: dict[str, tuple[int, ...]]
    stats: str
    stat_paths: list[str]
    mix: float | None
    seed: int
    share: float | None
    workers: int


def _manifest(
    spec: _ExportSpec, sources: list, plan: list[PlannedEpisode], acc: StatsAccumulator | None
) -> Manifest:
    lay = spec.layout
    m = Manifest(
        kind="export",
        parameters={
            "format": spec.fmt,
            "out": str(spec.out),
            "repo_id": spec.repo_id,
            "pad_to": lay.env_ids,
            "align": lay.align,
            "stats": spec.stats,
            "stats_over": {"episodes": acc.episodes, "frames": acc.frames, "per_task": acc.env_ids}
            if acc is not None
            else "this export's frames",
            "stats_inputs": spec.stat_paths,
            "mix": spec.mix,
            "workers": spec.workers,
        },
        seeds={"mix_seed": spec.seed} if spec.mix is not None else {},
    )
    for s in sources:
        m.add_input(s.h5_path, "trajectory")
        m.add_input(s.json_path, "trajectory-json")
        m.add_parent(manifest_beside(s.h5_path))
    episodes = []
    by_id = [{r.episode_id: r for r in s.records} for s in sources]
    for i, p in enumerate(plan):
        src = sources[p.source]
        rec = by_id[p.source][p.episode_id]
        episodes.append(
            {
                "index": i,
                "env_id": p.env_id,
                "task": p.task,
                "role": p.role,
                "episode_id": p.episode_id,
                "episode_seed": rec.episode_seed,
                "reset_kwargs": rec.reset_kwargs,
                "control_mode": rec.control_mode or spec.control_mode,
                "elapsed_steps": rec.elapsed_steps,
                "success": rec.success,
                "length": p.length,
                "copy": p.copy,
                "copies": p.copies,
                "origin": rec.origin
                or {"file": str(src.h5_path), "sha256": src.sha256, "episode_id": p.episode_id},
            }
        )
    m.results = {
        "episodes": len(plan),
        "frames": sum(p.length for p in plan),
        "distinct_episodes": sum(1 for p in plan if p.copy == 0),
        "fps": spec.fps,
        "fps_source": "env control frequency (demokit.sim.control_freq)",
        "control_mode": spec.control_mode,
        "obs_modes": spec.obs_modes,
        "cameras": {k: list(v) for k, v in spec.cameras.items()},
        **_camera_notes(spec),
        "tasks": spec.tasks,
        "time_padding": TIME_PADDING,
        "layout": lay.to_dict(),
        "target_share": spec.share,
        "episode_table": episodes,
        "reward": "source rewards"
        if _has_rewards(sources)
        else "sparse: 1.0 where success (source has none)",
        "store": "the export folder is the LeRobot dataset root"
        if spec.fmt == "lerobot"
        else "the export folder is the zarr (format 2) replay buffer",
    }
    return m


def _camera_notes(spec: _ExportSpec) -> dict[str, str]:
    """How the export stores its cameras and computes their statistics (the card repeats it)."""
    if not spec.cameras:
        return {}
    from demokit.converters.video import STATS_NOTE

    lerobot = "rgb as h264 video (LeRobot's encoder settings), depth as int16 parquet `observation.depth.<cam>`"
    zarr = "rgb as uint8 `data/<cam>`, depth as int16 `data/<cam>_depth`"
    notes = {"camera_storage": (lerobot if spec.fmt == "lerobot" else zarr) + "; depth in millimetres, lossless"}
    if spec.fmt == "lerobot":
        notes["camera_stats"] = STATS_NOTE
    return notes


def _has_rewards(sources) -> bool:
    for s in sources:
        if s.records:
            g = s.h5.get(s.group_name(s.records[0].episode_id))
            return g is not None and "rewards" in g
    return False


def quiet_env() -> None:
    """Offline, quiet LeRobot/HF (exports never download)."""
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
    _quiet()


# --- workspaces -----------------------------------------------------------------------------------------
def workspace_splits(ws) -> list[tuple[str, str, Path]]:
    """(env_id, split name, trajectory .h5) of every split in a workspace, sorted."""
    from demokit.workspace import TRAJECTORY_STEM

    found = []
    for h5 in sorted(ws.dir("splits").glob(f"*/*/*/{TRAJECTORY_STEM}.h5")):
        split_dir = h5.parent
        found.append((split_dir.parent.parent.name, f"{split_dir.parent.name}/{split_dir.name}", h5))
    return found


@releases_claims
def export_workspace(
    ws, formats: Sequence[str] | None = None, force: bool = False, workers: int = 1, **kw: Any
) -> list[ExportResult]:
    """One export per split and format at ``ws.export_dir(fmt, env, split)``, padded to the workspace
    layout, with union statistics computed once over every split of every task."""
    splits = workspace_splits(ws)
    if not splits:
        raise BadInput(f"{ws.dir('splits')}: no splits yet; run `demokit subsample` first")
    formats = list(formats or ws.defaults.get("formats", FORMATS))
    pad_to = kw.pop("pad_to", None) or ws.layout.get("pad_to", ws.tasks)
    align = kw.pop("align", None) or ws.layout.get("align", "fields")
    jobs = [
        (fmt, env, name, h5, ws.export_dir(fmt, env, name)) for fmt in formats for env, name, h5 in splits
    ]
    for *_, out in jobs:
        check_writable(out, force, [h5 for _, _, h5 in splits])
    sources = _open_sources([h5 for _, _, h5 in splits])
    try:
        control_mode = sources[0].control_mode
        lay = resolve_layout(
            list(dict.fromkeys(s.env_id for s in sources)),
            control_mode,
            pad_to,
            kw.pop("layout", None),
            align,
            _own_fields(sources),
        )
        overrides = kw.get("task")
        from demokit.converters.frames import parse_task_option

        tasks = {
            e: task_text(e, overrides if isinstance(overrides, dict) else parse_task_option(overrides))
            for e in lay.env_ids
        }
        stats = kw.pop("stats", None) or ("union" if len(lay.env_ids) > 1 else "own")
        acc = union_stats(sources, lay, tasks) if stats == "union" else None
    finally:
        for s in sources:
            s.close()
    results = []
    for fmt, env, name, h5, out in jobs:
        repo_id = f"{DEFAULT_REPO_PREFIX}/{env}-{name.replace('/', '-')}"
        results.append(
            export_dataset(
                [h5],
                fmt,
                out,
                layout=lay,
                stats=stats,
                union=acc,
                force=force,
                workers=workers,
                repo_id=repo_id,
                **kw,
            )  # fmt: skip
        )
    return results
