"""From an envelope to its typed view, and reading a whole chain of them (the seeds it reserved)."""

from __future__ import annotations

from demokit.manifest_types.base import Envelope, T, TypedManifest
from demokit.manifest_types.data_kinds import (
    ExportManifest,
    GenerationManifest,
    MergeManifest,
    ReplayManifest,
    SourceManifest,
    SplitManifest,
)
from demokit.manifest_types.run_kinds import (
    EvaluationManifest,
    ExpertManifest,
    OtherManifest,
    TrainingManifest,
)

# The one registry of manifest kinds: kind -> its typed view. ``demokit.manifest.Manifest`` accepts these kinds.
KINDS: dict[str, type[TypedManifest]] = {
    c.KIND: c
    for c in (
        GenerationManifest,
        ReplayManifest,
        MergeManifest,
        SplitManifest,
        ExportManifest,
        TrainingManifest,
        EvaluationManifest,
        ExpertManifest,
        OtherManifest,  # audit, and the typed view of any kind with no fields of its own
        SourceManifest,  # a ManiSkill file no demokit command wrote, described from the file alone (cards.raw)
    )
}

# the kinds whose step ran on one task (their ``env_id``)
ONE_TASK = (GenerationManifest, ReplayManifest, EvaluationManifest, ExpertManifest, SourceManifest)


def typed(m: Envelope) -> TypedManifest:
    """The typed view of one manifest (its ancestors stay envelopes: see ``typed_chain``)."""
    return KINDS.get(m.kind, OtherManifest).from_manifest(m)


def typed_chain(m: Envelope | None) -> list[TypedManifest]:
    """The manifest and its ancestors, nearest first, typed."""
    return [] if m is None else [typed(x) for x in (m, *m.ancestors())]


def reserved_seeds(m: Envelope | None) -> set[int]:
    """Every seed a step of the chain reserved (episode, split, training and PPO seeds)."""
    out: set[int] = set()
    for t in typed_chain(m):
        out |= t.reserved_seeds()
    return out


def nearest(chain: list[TypedManifest], kind: type[T]) -> T | None:
    """The nearest manifest of one kind in a typed chain."""
    return next((t for t in chain if isinstance(t, kind)), None)
