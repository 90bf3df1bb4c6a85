"""Split planning: pure functions over episode records (no files written).

One seeded permutation of the eligible episodes per split seed; a training subset of size n is its first n
entries, so for one seed n=25 is inside n=50 is inside n=100. A validation set is the permutation's tail, so
it is disjoint from every training subset of that seed.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from demokit.episode import EpisodeRecord
from demokit.errors import BadInput

METHOD = (
    "prefix of numpy.random.default_rng(seed).permutation(eligible episodes in file order); "
    "validation = the permutation's tail"
)


@dataclasses.dataclass
class Eligibility:
    """Which episodes a split may draw from, and why the others were left out."""

    ids: list[int]  # eligible episode ids, in file order
    excluded: dict[str, list[int]]  # reason -> episode ids
    include_failed: bool
    keep_duplicate_seeds: bool

    def rules(self) -> dict[str, Any]:
        return {
            "successful_only": not self.include_failed,
            "first_occurrence_of_each_reset_seed": not self.keep_duplicate_seeds,
            "order": "file order, then permuted",
        }

    def describe(self, total: int) -> str:
        labels = {
            "failed": "failed",
            "success_unknown": "with unknown success",
            "duplicate_seed": "repeating an earlier reset seed",
        }
        parts = [f"{len(v)} {labels.get(k, k)}" for k, v in self.excluded.items() if v]
        return f"{len(self.ids)} eligible of {total}" + (f" ({', '.join(parts)} excluded)" if parts else "")


def eligible(
    records: Sequence[EpisodeRecord],
    include_failed: bool = False,
    keep_duplicate_seeds: bool = False,
    success: Sequence[bool | None] | None = None,
) -> Eligibility:
    """Successful episodes, first occurrence of each reset seed (among the successful ones), in file order.

    ``success`` overrides ``record.success`` per record (e.g. read from the ``.h5`` when the ``.json`` lacks it).
    """
    excluded: dict[str, list[int]] = {"failed": [], "success_unknown": [], "duplicate_seed": []}
    seen: set[Any] = set()
    ids: list[int] = []
    for i, rec in enumerate(records):
        ok = rec.success if success is None else success[i]
        if not include_failed and ok is not True:
            excluded["failed" if ok is False else "success_unknown"].append(rec.episode_id)
            continue
        seed = rec.episode_seed
        key = tuple(seed) if isinstance(seed, list) else seed
        if seed is not None and not keep_duplicate_seeds:
            if key in seen:
                excluded["duplicate_seed"].append(rec.episode_id)
                continue
            seen.add(key)
        ids.append(rec.episode_id)
    return Eligibility(ids, excluded, include_failed, keep_duplicate_seeds)


def permutation(ids: Sequence[int], seed: int) -> list[int]:
    """The eligible ids in the order of ``numpy.random.default_rng(seed).permutation``."""
    order = np.random.default_rng(seed).permutation(len(ids))
    return [int(ids[i]) for i in order]


def val_count(val: int | float | None, n_eligible: int) -> int:
    """Validation episodes for ``--val N`` (a count) or ``--val 0.1`` (a fraction of the eligible)."""
    if val is None:
        return 0
    bad = BadInput(f"`val` {val}: give a count (>= 1) or a fraction between 0 and 1")
    if isinstance(val, float):
        if not 0 < val < 1:
            raise bad
        return max(1, int(round(val * n_eligible)))
    if int(val) < 1:
        raise bad
    return int(val)


@dataclasses.dataclass
class SeedPlan:
    """Everything one split seed produces: training subsets (prefixes) and the validation tail."""

    seed: int
    order: list[int]  # the full permutation of eligible ids
    n_val: int
    subsets: dict[int, list[int]]  # size -> ids, in permutation order

    @property
    def val_ids(self) -> list[int]:
        return self.order[len(self.order) - self.n_val :] if self.n_val else []

    @property
    def train_pool(self) -> list[int]:
        return self.order[: len(self.order) - self.n_val]


def plan_seed(
    elig: Eligibility, sizes: Sequence[int], seed: int, val: int | float | None, total: int
) -> SeedPlan:
    """Check the sizes against the eligible episodes and cut the prefixes; raises BadInput when impossible."""
    if seed < 0:
        raise BadInput(f"`seed` {seed}: split seeds must be >= 0")
    if not elig.ids:
        raise BadInput(f"no eligible episodes ({elig.describe(total)}); nothing written")
    n_val = val_count(val, len(elig.ids))
    pool = len(elig.ids) - n_val
    if n_val and pool < 1:
        raise BadInput(f"`val` {val} leaves no training episodes ({elig.describe(total)}); nothing written")
    for n in sizes:
        if n < 1:
            raise BadInput(f"`n` {n}: a subset needs at least 1 episode; nothing written")
        if n > pool:
            what = f"{pool} eligible episodes left after `val` {n_val}" if n_val else elig.describe(total)
            raise BadInput(f"`n` {n} is larger than the {what}; nothing written")
    order = permutation(elig.ids, seed)
    return SeedPlan(seed, order, n_val, {n: order[:n] for n in sorted(set(sizes))})


_RANGE = re.compile(r"^\s*(-?\d+)\s*(?:-\s*(-?\d+)\s*)?$")


def parse_int_list(text: str, what: str) -> list[int]:
    """``"25,50,100"`` -> [25, 50, 100]; ``"0-4"`` -> [0, 1, 2, 3, 4]; mixes like ``"0-2,7"``; order kept."""
    out: list[int] = []
    for part in str(text).split(","):
        if not part.strip():
            continue
        m = _RANGE.match(part)
        if m is None:
            raise BadInput(f"`{what}` {text!r}: expected numbers and ranges like 25,50,100 or 0-4")
        a = int(m.group(1))
        b = int(m.group(2)) if m.group(2) is not None else a
        if b < a:
            raise BadInput(f"`{what}` {text!r}: range {a}-{b} runs backwards")
        out.extend(x for x in range(a, b + 1) if x not in out)
    if not out:
        raise BadInput(f"`{what}` {text!r}: no values")
    return out


def parse_val(text: str | None) -> int | float | None:
    """``--val 20`` (a count) or ``--val 0.1`` (a fraction)."""
    if text is None:
        return None
    try:
        v = float(text)
    except ValueError as e:
        raise BadInput(f"`val` {text!r}: give a count (>= 1) or a fraction between 0 and 1") from e
    if "." not in str(text) and v.is_integer():
        return int(v)
    return v
