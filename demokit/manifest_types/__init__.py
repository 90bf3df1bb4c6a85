"""Typed manifests: one dataclass per manifest kind, its parameters, seeds and results as fields.

Writers build one of these and wrap it in the on-disk envelope (``demokit.manifest.Manifest``: inputs,
parents, command, versions) with ``Manifest.of(typed)``; readers get it back with ``typed(manifest)``. ``KINDS``
(``chain.py``) is the one registry of kinds, which the envelope accepts. A field's JSON key and section are in
its metadata (``in_parameters``, ``in_seeds``, ``in_results``), so the files
keep the keys they always had. Every field has a default: a manifest written by an older demokit (schema 1)
loads with what it lacks left at the default. ``reserved_seeds()`` names the seeds a kind keeps out of
evaluation, field by field (no more "every integer under any seeds key").
"""

from demokit.manifest_types.base import Rows, T, TypedManifest, ints, table_env_ids
from demokit.manifest_types.chain import KINDS, ONE_TASK, nearest, reserved_seeds, typed, typed_chain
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
from demokit.manifest_types.study_kind import StudyManifest

__all__ = [
    "KINDS",
    "ONE_TASK",
    "EvaluationManifest",
    "ExpertManifest",
    "ExportManifest",
    "GenerationManifest",
    "MergeManifest",
    "OtherManifest",
    "ReplayManifest",
    "Rows",
    "T",
    "SourceManifest",
    "SplitManifest",
    "StudyManifest",
    "TrainingManifest",
    "TypedManifest",
    "ints",
    "nearest",
    "reserved_seeds",
    "table_env_ids",
    "typed",
    "typed_chain",
]
