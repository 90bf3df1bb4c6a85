"""What an export reads: its ManiSkill inputs, the env facts it needs, its layout, cameras and union stats."""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path

from demokit.action_spec import action_spec
from demokit.envfacts import env_facts as facts_of
from demokit.errors import BadInput
from demokit.export.norm_stats import StatsAccumulator
from demokit.formats.export_frames import camera_names, episode_frames
from demokit.formats.lerobot.write import padded_action_names
from demokit.formats.maniskill.obs_fields import file_task_fields, source_contents
from demokit.formats.maniskill.read import ManiSkillSource
from demokit.formats.maniskill.validate import open_checked
from demokit.layout import ALIGNMENTS, Layout, layout_for, task_fields


def open_sources(paths: Sequence[Path | str]) -> list:
    """The inputs as checked ManiSkill sources with observations (BadInput otherwise)."""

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
    the fields each input env's files hold, ``formats.maniskill.obs_fields.file_task_fields``)."""
    if align not in ALIGNMENTS:
        raise BadInput(f"unknown alignment {align!r}: choose one of {', '.join(ALIGNMENTS)}")
    if layout is not None and pad_to:
        raise BadInput("give `pad_to` or `layout_file`, not both")
    if layout is not None:
        lay = layout if isinstance(layout, Layout) else Layout.read(layout)
    else:
        tasks = _split_envs(pad_to) if pad_to else list(env_ids)
        for e in env_ids:
            if e not in tasks:
                raise BadInput(f"`pad_to` {','.join(tasks)} does not include {e}, the env of an input")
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


def _split_envs(pad_to: Sequence[str] | str) -> list[str]:
    items = [pad_to] if isinstance(pad_to, str) else list(pad_to)
    return list(dict.fromkeys(e.strip() for s in items for e in s.split(",") if e.strip()))


def export_action_names(layout: Layout, control_mode: str) -> list[str]:
    """What each action dimension of the layout commands (``ee.dx`` ... ``gripper``; ``pad`` past every
    task's own size), from the controller of the layout's widest task (demokit.action_spec)."""

    if not layout.action_dims:
        return []
    widest = max(layout.action_dims, key=lambda e: layout.action_dims[e])
    return padded_action_names(layout, action_spec(widest, control_mode).names)


def own_fields(sources: list) -> dict:
    """{env id: the state fields its input files hold} (any obs mode, exported as it is)."""

    return file_task_fields(sources, task_fields)


def camera_shapes(sources: list) -> dict[str, tuple[int, ...]]:
    """Camera streams (``formats.export_frames.camera_names``: rgb, and ``<cam>_depth``) and per-step shapes,
    which every input must share (read from the first episode's headers)."""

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
