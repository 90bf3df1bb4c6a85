"""From an envelope to its typed view, and reading a whole chain of them (the seeds it reserved)."""

from __future__ import annotations

from demokit.manifest import Manifest
from demokit.manifest_types.base import T, TypedManifest
from demokit.manifest_types.data_kinds import DATA_KINDS, GenerationManifest, ReplayManifest, SourceManifest
from demokit.manifest_types.run_kinds import RUN_KINDS, EvaluationManifest, ExpertManifest, OtherManifest

KINDS: dict[str, type[TypedManifest]] = {c.KIND: c for c in (*DATA_KINDS, *RUN_KINDS)}

# the kinds whose step ran on one task (their ``env_id``)
ONE_TASK = (GenerationManifest, ReplayManifest, EvaluationManifest, ExpertManifest, SourceManifest)


def typed(m: Manifest) -> TypedManifest:
    """The typed view of one manifest (its ancestors stay envelopes: see ``typed_chain``)."""
    return KINDS.get(m.kind, OtherManifest).from_manifest(m)


def typed_chain(m: Manifest | None) -> list[TypedManifest]:
    """The manifest and its ancestors, nearest first, typed."""
    return [] if m is None else [typed(x) for x in (m, *m.ancestors())]


def reserved_seeds(m: Manifest | None) -> set[int]:
    """Every seed a step of the chain reserved (episode, split, training and PPO seeds)."""
    out: set[int] = set()
    for t in typed_chain(m):
        out |= t.reserved_seeds()
    return out


def nearest(chain: list[TypedManifest], kind: type[T]) -> T | None:
    """The nearest manifest of one kind in a typed chain."""
    return next((t for t in chain if isinstance(t, kind)), None)
