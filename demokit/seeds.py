"""Seed policy, written down once and enforced by every command.

- Episode seeds are ManiSkill reset seeds. Official/shared demos use small seeds (the fixtures: 0-120).
- Generation draws seeds upward from ``--seed`` (default GENERATION_SEED_BASE), skipping every seed already
  present in the workspace's demos (``reserved``), so generated demos never repeat an official initial state.
  A failed attempt consumes its seed; retries take the next free seed. Same ``--seed`` -> same seeds.
- Split seeds (``subsample --seed``) only seed a permutation; they never touch the simulator.
- Evaluation seeds default to EVAL_SEED_BASE upward, skipping every seed found in the training data's
  manifests, so an evaluation never scores a policy on an initial state it was trained on.
- Duplicate reset seeds inside one file are reported (info, audit) and excluded from splits by default.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Iterator
from pathlib import Path

from demokit.errors import BadInput
from demokit.names import TRAJECTORY_STEM

GENERATION_SEED_BASE = 10_000
EVAL_SEED_BASE = 1_000_000
MAX_SEED = 2**32 - 1  # numpy's (and so ManiSkill's) reset seed range


def free_seeds(start: int, reserved: Iterable[int] = ()) -> Iterator[int]:
    """Seeds start, start+1, ... with every reserved seed skipped."""
    taken = set(int(s) for s in reserved)
    s = int(start)
    while True:
        if s not in taken:
            yield s
        s += 1


def take_seeds(start: int, n: int, reserved: Iterable[int] = ()) -> list[int]:
    """``n`` free seeds from ``start`` (BadInput outside the reset-seed range 0 .. MAX_SEED)."""

    if int(start) < 0:
        raise BadInput(f"`seed` {start}: reset seeds must be between 0 and {MAX_SEED}")
    it = free_seeds(start, reserved)
    seeds = [next(it) for _ in range(n)]
    if seeds and seeds[-1] > MAX_SEED:
        raise BadInput(f"`seed` {start}: {n} seeds from it pass {MAX_SEED}, the largest reset seed")
    return seeds


def eval_seeds(n: int, training_seeds: Iterable[int] = (), start: int | None = None) -> list[int]:
    """``n`` evaluation seeds disjoint from the training seeds."""
    return take_seeds(EVAL_SEED_BASE if start is None else start, n, training_seeds)


def duplicate_seeds(pairs: Iterable[tuple[int, int | None]]) -> dict[int, list[int]]:
    """{seed: [episode ids]} for every reset seed used by more than one episode; pairs are (id, seed)."""
    by_seed: dict[int, list[int]] = defaultdict(list)
    for episode_id, seed in pairs:
        if seed is not None:
            by_seed[int(seed)].append(int(episode_id))
    return {s: ids for s, ids in sorted(by_seed.items()) if len(ids) > 1}


def workspace_seeds(ws, exclude: Iterable[Path | str] = ()) -> set[int]:
    """Every episode seed recorded in a workspace's demos and configured sources.

    Files under an ``exclude`` folder are ignored (the output being regenerated or resumed).
    """
    import json

    skip = [Path(e).resolve() for e in exclude]
    seen: set[int] = set()
    jsons = list(ws.dir("demos").rglob(f"{TRAJECTORY_STEM}.json"))
    for paths in ws.sources.values():
        jsons += [p.with_suffix(".json") for p in map(ws.resolve, paths)]
    jsons = [j for j in jsons if not any(j.resolve().is_relative_to(d) for d in skip)]
    for j in jsons:
        try:
            data = json.loads(j.read_text())
        except (OSError, ValueError):
            continue
        for ep in data.get("episodes", []):
            s = ep.get("episode_seed", ep.get("reset_kwargs", {}).get("seed"))
            if isinstance(s, int):
                seen.add(s)
    return seen
