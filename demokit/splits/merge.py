"""``merge``: one trajectory file from several of the same env, control mode and obs mode.

Episodes are renumbered 0..N-1 in input order; each record's ``origin`` says where it came from (file,
SHA-256, original id, seed). Reset seeds used by more than one episode are reported, not dropped (``subsample``
excludes repeats by default).
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from demokit.atomic import atomic_dir, check_writable
from demokit.audit.demonstrators import Comparison, compare_sources
from demokit.errors import BadInput
from demokit.formats.maniskill.episode_copy import (
    check_selected,
    copy_episodes,
    copy_size,
    open_for_copy,
    output_entries,
)
from demokit.formats.maniskill.read import ManiSkillSource
from demokit.hashing import sha256_file
from demokit.ioerrors import check_space
from demokit.manifest import Manifest, manifest_beside, process_command
from demokit.manifest_types import MergeManifest
from demokit.names import MANIFEST_FILE, trajectory_paths
from demokit.outguard import releases_claims
from demokit.portable import write_manifest
from demokit.progress import progress
from demokit.seeds import duplicate_seeds

MUST_MATCH = ("env_id", "control_mode", "obs_mode")


@dataclasses.dataclass
class MergeResult:
    out: Path
    h5: Path
    json: Path
    manifest: Path
    episodes: int
    inputs: list[dict[str, Any]]
    duplicate_seeds: dict[int, list[int]]
    duplicate_seeds_across_inputs: dict[int, list[int]]
    warnings: list[str] = dataclasses.field(default_factory=list)  # one line each (mixed demonstrators)

    def line(self) -> str:
        d = self.duplicate_seeds_across_inputs
        dup = f"; {len(d)} seeds appear in more than one input" if d else ""
        within = len(self.duplicate_seeds) - len(d)
        dup += f"; {within} seeds repeat within an input" if within else ""
        return f"merge: {self.episodes} episodes from {len(self.inputs)} files{dup} -> {self.out}"


def check_compatible(sources: Sequence[ManiSkillSource]) -> None:
    """Refuse to merge files that differ in env id, control mode or obs mode (one line naming the files)."""
    for key in MUST_MATCH:
        values = [getattr(s, key) for s in sources]
        if len(set(values)) > 1:
            listed = ", ".join(f"{s.h5_path}: {v}" for s, v in zip(sources, values, strict=True))
            raise BadInput(f"refusing to merge: the {key.replace('_', ' ')} differs ({listed})")


def _origin(src: ManiSkillSource, rec) -> dict[str, Any]:
    o: dict[str, Any] = {
        "file": str(src.h5_path.resolve()),
        "sha256": src.sha256,
        "episode_id": rec.episode_id,
        "episode_seed": rec.episode_seed,
    }
    if rec.origin is not None:
        o["origin"] = rec.origin  # a merge of merges keeps the whole chain
    return o


def _kwargs_differences(sources: Sequence[ManiSkillSource]) -> dict[str, list[Any]]:
    keys = sorted({k for s in sources for k in s.env_kwargs})
    return {
        k: [s.env_kwargs.get(k) for s in sources]
        for k in keys
        if len({repr(s.env_kwargs.get(k)) for s in sources}) > 1
    }


@dataclasses.dataclass
class _Plan:
    """The merged file's episodes (source h5, record with origin, new id), per-input entries, seed repeats."""

    items: list[tuple[Any, Any, int]]
    origins: dict[str, list[Any]]
    inputs: list[dict[str, Any]]
    dups: dict[int, list[int]]
    across: dict[int, list[int]]


def _plan(sources: Sequence[ManiSkillSource]) -> _Plan:
    items: list[tuple[Any, Any, int]] = []
    origins: dict[str, list[Any]] = {"input": [], "source_id": [], "episode_seed": []}
    inputs = []
    for k, src in enumerate(sources):
        first = len(items)
        for rec in src.records:
            items.append((src.h5, dataclasses.replace(rec, origin=_origin(src, rec)), len(items)))
            origins["input"].append(k)
            origins["source_id"].append(rec.episode_id)
            origins["episode_seed"].append(rec.episode_seed)
        inputs.append(
            {
                "file": str(src.h5_path),
                "sha256": src.sha256,
                "episodes": len(src),
                "new_ids": [first, len(items) - 1] if len(src) else [],
            }
        )
    dups = duplicate_seeds(enumerate(origins["episode_seed"]))
    across = {s: ids for s, ids in dups.items() if len({origins["input"][i] for i in ids}) > 1}
    return _Plan(items, origins, inputs, dups, across)


def _manifest(
    sources: Sequence[ManiSkillSource], plan: _Plan, demonstrators: Comparison | None, tmp: Path, out: Path
) -> Manifest:
    m = Manifest.of(
        MergeManifest(
            input_paths=[str(s.h5_path) for s in sources],
            renumbered="0..N-1 in input order",
            must_match=list(MUST_MATCH),
            env_kwargs_differences=_kwargs_differences(sources),
            episode_seeds=plan.origins["episode_seed"],
            episodes=len(plan.items),
            per_input=plan.inputs,
            origins={"columns": "indexed by new episode id; input = index in per_input", **plan.origins},
            duplicate_seeds={str(k): v for k, v in plan.dups.items()},
            duplicate_seeds_across_inputs={str(k): v for k, v in plan.across.items()},
            demonstrators=demonstrators.to_dict() if demonstrators is not None else None,
        )
    )
    parents_seen: set[Path] = set()
    for s in sources:
        m.inputs.append({"path": str(s.h5_path), "sha256": s.sha256, "role": "input"})
        m.inputs.append({"path": str(s.json_path), "sha256": sha256_file(s.json_path), "role": "input_json"})
        if s.h5_path.resolve() not in parents_seen:
            parents_seen.add(s.h5_path.resolve())
            m.add_parent(manifest_beside(s.h5_path))
    m.outputs = output_entries(tmp, out)
    return m


@releases_claims
def merge(
    paths: Sequence[Path | str],
    out: Path | str,
    force: bool = False,
    allow_mixed_demonstrators: bool = False,
    command: str | None = None,
) -> MergeResult:
    """Write ``out/trajectory.{h5,json}`` + ``out/manifest.json`` holding every episode of ``paths``.

    One input is allowed here (the main job's ``merged`` demos of a task without recorded demos: its
    generated ones, renumbered with origins); ``demokit merge`` asks for two. Inputs whose demonstrators
    differ (``demokit.audit.demonstrators``) are merged with a warning in the result, unless
    ``allow_mixed_demonstrators``; the manifest records the comparison either way, and ``command`` (default:
    this process's, ``process_command``)."""
    if not paths:
        raise BadInput("merge: give at least one trajectory file")
    out = Path(out).absolute()
    check_writable(out, force, paths)
    with contextlib.ExitStack() as stack:
        sources = [stack.enter_context(open_for_copy(p)) for p in paths]
        check_compatible(sources)
        for s in sources:
            check_selected(s, s.ids)
        plan = _plan(sources)
        demonstrators = compare_sources(sources, allow_mixed_demonstrators)
        types = {s.header.source_type for s in sources}
        source_type = types.pop() if len(types) == 1 else "merged"
        desc = "demokit merge of " + ", ".join(f"{s.h5_path.name} (sha256 {s.sha256[:12]})" for s in sources)
        check_space([(out, sum(copy_size(s, s.ids) for s in sources))])
        with atomic_dir(out, force=force) as tmp:
            items = progress(plan.items, len(plan.items), "merge")
            copy_episodes(tmp, sources[0].env_info, items, source_type, desc)
            m = _manifest(sources, plan, demonstrators, tmp, out)
            m.command = command or process_command()
            write_manifest(m, tmp / MANIFEST_FILE)
    h5, js = trajectory_paths(out)
    warned = demonstrators.warning() if demonstrators is not None else None
    return MergeResult(
        out, h5, js, out / MANIFEST_FILE, len(plan.items), plan.inputs, plan.dups, plan.across,
        [warned] if warned else [],
    )  # fmt: skip
