"""``export_dataset`` and ``export_workspace``: request -> plan -> writer -> manifest, in an atomic folder."""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from demokit.atomic import atomic_dir, check_writable
from demokit.cards import write_card
from demokit.cards.card_file import card_inside
from demokit.errors import BadInput
from demokit.execution import executor_for
from demokit.export.export_manifest import export_envelope
from demokit.export.inputs import open_sources, union_stats
from demokit.export.lerobot_format import quiet_datasets
from demokit.export.plan import DEFAULT_REPO_PREFIX, ExportPlan, ExportRequest, resolve, resolve_common
from demokit.export.writers import FORMATS, writer_for
from demokit.integrity import output_entries
from demokit.ioerrors import check_space
from demokit.layout import GROUPS, Layout
from demokit.manifest import Manifest
from demokit.names import LAYOUT_FILE, MANIFEST_FILE, TRAJECTORY_STEM
from demokit.outguard import releases_claims
from demokit.portable import write_manifest
from demokit.training.presets import horizon_note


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
    warnings: list[str] = dataclasses.field(default_factory=list)  # one line each, for the user to see


@releases_claims
def export_dataset(paths: Sequence[Path | str], fmt: str, out: Path | str, **options: Any) -> ExportResult:
    """Write one export of ``paths`` (ManiSkill files with observations) at ``out``; ``options`` are the
    fields of ``ExportRequest``.

    ``stats``: ``own`` or ``union`` (default ``union`` when the layout has several tasks). Union statistics
    are computed over the inputs plus ``stats_from`` (other tasks' files), or taken from ``union`` (an
    accumulator shared by several exports of one layout); every task of the layout must contribute data.
    """
    return run_export(ExportRequest(paths, fmt, out, **options))


def run_export(req: ExportRequest) -> ExportResult:
    """Plan ``req``, write it with its format's writer into a temporary sibling, rename it into place."""
    if writer_for(req.fmt) is None:
        raise BadInput(f"unknown export format {req.fmt!r}: choose one of {', '.join(FORMATS)}")
    if not req.paths:
        raise BadInput("export needs at least one input trajectory")
    out = Path(req.out)
    check_writable(out, req.force, [*req.paths, *(req.stats_from or [])])
    sources = open_sources(req.paths)
    with contextlib.ExitStack() as stack:
        for src in sources:
            stack.callback(src.close)
        plan = resolve(req, sources)
        if req.workers > 1:  # shards on the executor's workers, who read the inputs: every node sees them
            executor_for(req.executor).check_storage([out.parent], inputs=[s.h5_path for s in sources])
        check_space([(out, estimated_bytes(plan))])
        with atomic_dir(out, force=req.force) as tmp:
            manifest = _write(plan, tmp)
            inside = _card_inside(tmp, out, req.card_audit) if req.card else None
        lay = plan.layout
        result = ExportResult(
            out, plan.fmt, len(plan.episodes), plan.frames, lay.env_ids, plan.fps, plan.common.stats, lay,
            manifest, plan.share, warnings=_warnings(plan),
        )  # fmt: skip
        if req.card:
            result.card = inside or _write_card(out, req.card_audit)
        return result


VIDEO_RATIO = 200  # camera bytes per byte of LeRobot video (a guess on the low side: renders compress well)
ZARR_IMAGE_RATIO = 10  # the same for zarr's lz4-compressed image arrays


def estimated_bytes(plan: ExportPlan) -> int:
    """About what an export writes, on the low side (a disk this refuses is too small): every frame's own
    state, environment state and action dimensions as float32 (padding compresses to nothing), camera
    frames at an assumed compression."""
    lay = plan.layout
    cam = sum(math.prod(shape) for shape in plan.cameras.values())
    cam //= ZARR_IMAGE_RATIO if plan.fmt == "zarr" else VIDEO_RATIO
    total = 0
    for ep in plan.episodes:
        task = lay.tasks[ep.env_id]
        width = sum(task.group_size(g) for g in GROUPS) + lay.action_dims.get(ep.env_id, lay.action_dim or 0)
        total += ep.length * (4 * width + cam)
    return total


def _warnings(plan: ExportPlan) -> list[str]:
    """What a user training on the export should know: episodes mostly shorter than the policy horizon,
    inputs of one env from different demonstrators."""

    note = horizon_note(p.length for p in plan.episodes)
    mixed = plan.demonstrators.warning() if plan.demonstrators is not None else None
    return [f"{plan.out}: {w}" for w in (note, mixed) if w]


def _write(plan: ExportPlan, tmp: Path) -> Manifest:
    """The format's files, then ``layout.json`` and ``manifest.json`` (with the SHA-256 of every file before
    it: ``demokit validate`` checks them, demokit.integrity)."""

    written = writer_for(plan.fmt)(plan, tmp)
    plan.layout.write(tmp / LAYOUT_FILE)
    manifest = export_envelope(plan, written)
    manifest.outputs = output_entries(tmp)
    write_manifest(manifest, tmp / MANIFEST_FILE)
    return manifest


def _card_inside(tmp: Path, out: Path, audit_file: Path | None) -> Path | None:
    """Outside a workspace the card is the export's ``README.md``, written before the rename."""

    return card_inside(tmp, out, audit_file)


def _write_card(out: Path, audit_file: Path | None) -> Path | None:
    """Inside a workspace the data card is ``data_cards/<dataset>.md`` (demokit.cards), a file of its own
    written after the export is in place."""

    return write_card(out, force=True, audit_file=audit_file)


def quiet_env() -> None:
    """Offline, quiet LeRobot/HF (exports never download)."""

    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
    quiet_datasets()


# --- workspaces -----------------------------------------------------------------------------------------
def workspace_splits(ws) -> list[tuple[str, str, Path]]:
    """(env_id, split name, trajectory .h5) of every split in a workspace, sorted."""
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
    formats = list(formats or ws.defaults.formats)
    kw["pad_to"] = kw.pop("pad_to", None) or ws.pad_to()
    kw["align"] = kw.pop("align", None) or ws.align()
    jobs = [
        (fmt, env, name, h5, ws.export_dir(fmt, env, name)) for fmt in formats for env, name, h5 in splits
    ]
    for *_, out in jobs:
        check_writable(out, force, [h5 for _, _, h5 in splits])
    shared = _shared(ExportRequest([h5 for _, _, h5 in splits], formats[0], "", **kw))
    kw.update(layout=shared.layout, pad_to=None, stats=shared.stats, union=shared.union)
    results = []
    for fmt, env, name, h5, out in jobs:
        repo_id = f"{DEFAULT_REPO_PREFIX}/{env}-{name.replace('/', '-')}"
        req = ExportRequest([h5], fmt, out, force=force, workers=workers, repo_id=repo_id, **kw)
        results.append(run_export(req))
    return results


@dataclasses.dataclass
class _Shared:
    layout: Layout
    stats: str
    union: Any  # StatsAccumulator | None


def _shared(req: ExportRequest) -> _Shared:
    """The layout, statistics choice and union statistics every export of a workspace shares."""
    sources = open_sources(req.paths)
    try:
        common, _ = resolve_common(sources, req)
        acc = union_stats(sources, common.layout, common.tasks) if common.stats == "union" else None
        return _Shared(common.layout, common.stats, acc)
    finally:
        for s in sources:
            s.close()
