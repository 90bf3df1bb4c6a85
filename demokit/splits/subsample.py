"""``subsample``: nested, seeded subsets of a trajectory file, written by group copy (no re-simulation).

Every subset is a ManiSkill ``.h5`` + ``.json`` pair ManiSkill's own tools replay, plus a split manifest. The
whole grid is planned (and every impossible size refused) before anything is written.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

from demokit.atomic import atomic_dir
from demokit.errors import BadInput
from demokit.formats.maniskill.episode_copy import (
    check_selected,
    copy_episodes,
    copy_size,
    open_for_copy,
    output_entries,
)
from demokit.formats.maniskill.read import ManiSkillSource, trajectory_pair
from demokit.hashing import sha256_file
from demokit.ioerrors import check_space
from demokit.manifest import Manifest, manifest_beside, process_command, stack_versions
from demokit.manifest_types import SplitManifest
from demokit.names import MANIFEST_FILE, split_dirname, val_dirname
from demokit.outguard import guard_outputs, releases_claims
from demokit.portable import write_manifest
from demokit.progress import progress
from demokit.splits.seed_plan import METHOD, Eligibility, SeedPlan, eligible, plan_seed


@dataclasses.dataclass
class SplitResult:
    """One written subset (``role`` "train") or validation set (``role`` "validation")."""

    dir: Path
    role: str
    size: int
    seed: int
    ids: list[int]
    source: Path


@dataclasses.dataclass(frozen=True)
class SplitGrid:
    """What to cut: every size for every split seed, a validation set per seed (a count or a fraction), and
    which episodes are eligible (successful ones and the first of each reset seed, unless told otherwise)."""

    sizes: tuple[int, ...]
    seeds: tuple[int, ...]
    val: int | float | None = None
    include_failed: bool = False
    keep_duplicate_seeds: bool = False

    @classmethod
    def of(cls, sizes: int | Sequence[int], seeds: int | Sequence[int], **kw: Any) -> SplitGrid:
        """A grid from one size or several, one seed or several (``kw``: the other fields)."""
        return cls(tuple(_as_list(sizes, "size")), tuple(_as_list(seeds, "seed")), **kw)


@dataclasses.dataclass
class _Job:
    src: ManiSkillSource
    out: Path
    elig: Eligibility
    plans: list[SeedPlan]
    h5_sha256: Future[str]  # hashed in a thread while the first subsets are copied
    json_sha256: str
    parent: dict[str, Any] | None  # the source's own manifest, embedded in every split manifest
    versions: dict[str, str]
    command: str  # the command line that asked for the splits

    def targets(self) -> list[tuple[Path, str, int, SeedPlan]]:
        t = []
        for p in self.plans:
            t += [(self.out / split_dirname(n, p.seed), "train", n, p) for n in p.subsets]
            if p.n_val:
                t.append((self.out / val_dirname(p.seed), "validation", p.n_val, p))
        return t


def _sha256_if_file(path: Path) -> str | None:
    """SHA-256 of a file, or None where it cannot be read (``open_for_copy`` then names the problem)."""
    try:
        return sha256_file(path)
    except OSError:
        return None


def _as_list(x: int | Sequence[int], what: str) -> list[int]:
    vals = [x] if isinstance(x, int) else list(x)
    if not vals:
        raise BadInput(f"give at least one {what}")
    return [int(v) for v in vals]


def eligible_episodes(source: Path | str) -> int:
    """How many episodes of ``source`` a split may draw from by default (successful, first of each seed)."""
    with open_for_copy(source) as src:
        return len(eligible(src.records, success=_final_success(src)).ids)


def _final_success(src: ManiSkillSource) -> list[bool | None]:
    """Per record: the ``.json``'s success, else the last step of the ``.h5``'s success array, else None."""
    out: list[bool | None] = []
    for r in src.records:
        if r.success is not None:
            out.append(bool(r.success))
            continue
        g = src.h5.get(src.group_name(r.episode_id))
        s = g.get("success") if g is not None else None
        out.append(bool(s[-1]) if s is not None and s.shape[0] else None)
    return out


def subsample(
    source: Path | str, out: Path | str, grid: SplitGrid, force: bool = False, command: str | None = None
) -> list[SplitResult]:
    """Write ``out/n<size>-seed<seed>/`` for every size and seed (and ``out/val-seed<seed>/`` with ``val``);
    ``command``, the line their manifests record (default: this process's, ``process_command``)."""
    return subsample_many([(source, out)], grid, force, command)


@releases_claims
def subsample_many(
    jobs: Sequence[tuple[Path | str, Path | str]], grid: SplitGrid, force: bool = False, command: str | None = None
) -> list[SplitResult]:
    """``subsample`` for several (source, out) pairs, all planned and checked before any is written."""
    sizes, seeds, val = _as_list(grid.sizes, "size"), _as_list(grid.seeds, "seed"), grid.val
    versions, command = stack_versions(), command or process_command()
    with contextlib.ExitStack() as stack:
        hasher = stack.enter_context(ThreadPoolExecutor(1))
        planned: list[_Job] = []
        for source, out in jobs:
            # the hash (GIL-free in hashlib) runs while the records are parsed and checked
            h5_hash = hasher.submit(_sha256_if_file, trajectory_pair(source)[0])
            src = stack.enter_context(open_for_copy(source))
            elig = eligible(src.records, grid.include_failed, grid.keep_duplicate_seeds, _final_success(src))
            try:
                plans = [plan_seed(elig, sizes, s, val, len(src)) for s in seeds]
            except BadInput as e:
                raise BadInput(f"{src.h5_path}: {e}") from e
            check_selected(src, sorted({i for p in plans for i in p.train_pool[: max(sizes)] + p.val_ids}))
            parent = manifest_beside(src.h5_path)
            job = _Job(
                src,
                Path(out).absolute(),
                elig,
                plans,
                h5_hash,
                sha256_file(src.json_path),
                parent.as_parent() if parent is not None else None,
                versions,
                command,
            )
            planned.append(job)
        targets = [(job, *t) for job in planned for t in job.targets()]
        seen: set[Path] = set()
        for _, folder, *_ in targets:
            if folder.resolve() in seen:
                raise BadInput(f"{folder}: two sources would write the same split; give `out` per source")
            seen.add(folder.resolve())
        roots = [job.out for job in planned]
        check_space((job.out, copy_size(job.src, ids)) for job, _, _, _, _, ids in _with_ids(targets))
        guard_outputs([t[1] for t in targets], [job.src.h5_path for job in planned], force, roots)
        results = []
        for job, folder, role, n, plan, ids in progress(
            _with_ids(targets), total=len(targets), desc="subsample", unit="split"
        ):
            _write_split(job, _Target(folder, role, n, plan, ids), grid, force)
            results.append(SplitResult(folder, role, n, plan.seed, ids, job.src.h5_path))
        return results


def _with_ids(targets: list) -> list:
    """Each (job, folder, role, n, plan) with the ids of the episodes it holds."""
    return [(*t, t[4].subsets[t[3]] if t[2] == "train" else t[4].val_ids) for t in targets]


@dataclasses.dataclass(frozen=True)
class _Target:
    """One folder to write: a subset (``role`` "train") or validation set of ``n`` episodes, ``ids``."""

    folder: Path
    role: str
    n: int
    plan: SeedPlan
    ids: list[int]


def _write_split(job: _Job, t: _Target, grid: SplitGrid, force: bool) -> None:
    folder, role, n, plan, ids = t.folder, t.role, t.n, t.plan, t.ids
    src = job.src
    by_id = {r.episode_id: r for r in src.records}
    what = f"n={n} seed={plan.seed}" if role == "train" else f"validation n={n} seed={plan.seed}"
    desc = f"demokit subsample {what} of {src.h5_path.name}"
    with atomic_dir(folder, force=force) as tmp:
        items = ((src.h5, by_id[i], None) for i in ids)
        copy_episodes(tmp, src.env_info, items, src.header.source_type, desc)
        m = Manifest.of(
            SplitManifest(
                role=role,
                size=n,
                seed=plan.seed,
                method=METHOD,
                sizes=sorted(set(grid.sizes)),
                val=grid.val,
                val_size=plan.n_val,
                eligibility=job.elig.rules(),
                split_seed=plan.seed,
                episode_seeds=[by_id[i].episode_seed for i in ids],
                **_results(job, role, n, plan, ids, folder),
            ),
            inputs=[
                {"path": str(src.h5_path), "sha256": job.h5_sha256.result(), "role": "source"},
                {"path": str(src.json_path), "sha256": job.json_sha256, "role": "source_json"},
            ],
            parents=[job.parent] if job.parent is not None else [],
            versions=job.versions,
            command=job.command,
        )
        m.outputs = output_entries(tmp, folder)
        write_manifest(m, tmp / MANIFEST_FILE)


def _results(job: _Job, role: str, n: int, plan: SeedPlan, ids: list[int], folder: Path) -> dict[str, Any]:
    r: dict[str, Any] = {
        "ids": ids,
        "episodes": len(ids),
        "source_episodes": len(job.src),
        "eligible": len(job.elig.ids),
        "excluded": job.elig.excluded,
    }
    if role == "train":
        r["prefix_of"] = [split_dirname(m, plan.seed) for m in plan.subsets if m > n]
        r["validation_ids"] = plan.val_ids
        if plan.n_val:
            r["validation_dir"] = str(folder.parent / val_dirname(plan.seed))
    else:
        r["disjoint_from"] = [split_dirname(m, plan.seed) for m in plan.subsets]
    return r
