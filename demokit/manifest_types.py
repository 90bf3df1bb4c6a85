"""Typed manifests: one dataclass per manifest kind, its parameters, seeds and results as fields.

Writers build one of these and turn it into the on-disk envelope (``demokit.manifest.Manifest``: inputs,
parents, command, versions) with ``to_manifest()``; readers get it back with ``typed(manifest)``. A field's
JSON key and section are in its metadata (``_p``: parameters, ``_s``: seeds, ``_r``: results), so the files
keep the keys they always had. Every field has a default: a manifest written by an older demokit (schema 1)
loads with what it lacks left at the default. ``reserved_seeds()`` names the seeds a kind keeps out of
evaluation, field by field (no more "every integer under any seeds key").
"""

from __future__ import annotations

import copy
import dataclasses
import functools
from collections.abc import Iterator
from typing import Any, ClassVar, TypeVar

from demokit.errors import BadInput
from demokit.manifest import MANIFEST_SCHEMA, Manifest

Rows = list[dict[str, Any]]
T = TypeVar("T", bound="TypedManifest")


def _field(section: str, default: Any = None, key: str | None = None, omit_none: bool = False) -> Any:
    meta = {"section": section, "key": key, "omit_none": omit_none}
    if isinstance(default, list | dict):
        return dataclasses.field(default_factory=lambda: copy.deepcopy(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


# a field of the parameters, seeds or results section: _p(default, key=JSON key, omit_none=not written if None)
_p = functools.partial(_field, "parameters")
_s = functools.partial(_field, "seeds")
_r = functools.partial(_field, "results")


def ints(obj: Any) -> Iterator[int]:
    """The integers in a seed value (an int, or a list of ints as ManiSkill allows); bools are not seeds."""
    if isinstance(obj, bool):
        return
    if isinstance(obj, int):
        yield obj
    elif isinstance(obj, list | tuple):
        for v in obj:
            yield from ints(v)


def _row_seeds(rows: Any) -> Iterator[int]:
    """``episode_seed`` of each row, and of the origins it came from (a merge keeps the whole chain)."""
    for row in rows if isinstance(rows, list) else []:
        while isinstance(row, dict):
            yield from ints(row.get("episode_seed"))
            row = row.get("origin")


def table_env_ids(rows: Rows) -> list[str]:
    """The tasks of an episode table, in first-seen order."""
    rows = rows if isinstance(rows, list) else []
    return list(dict.fromkeys(str(r["env_id"]) for r in rows if isinstance(r, dict) and r.get("env_id")))


@dataclasses.dataclass(kw_only=True)
class TypedManifest:
    """The common part: how fields map to the sections of the envelope and back."""

    KIND: ClassVar[str] = ""

    def sections(self) -> dict[str, dict[str, Any]]:
        """``parameters``, ``seeds`` and ``results`` as the JSON file holds them."""
        out: dict[str, dict[str, Any]] = {"parameters": {}, "seeds": {}, "results": {}}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.metadata["omit_none"] and value is None:
                continue
            out[f.metadata["section"]][f.metadata["key"] or f.name] = value
        return out

    def to_manifest(self, **envelope: Any) -> Manifest:
        """The envelope to write (``envelope``: inputs, parents, outputs, versions, command ...)."""
        return Manifest(kind=self.KIND, **self.sections(), **envelope)

    @classmethod
    def from_manifest(cls: type[T], m: Manifest) -> T:
        """The typed view of an envelope of this kind (any schema up to ours; missing keys: defaults)."""
        if int(m.schema or 1) > MANIFEST_SCHEMA:
            raise BadInput(f"{m.kind} manifest schema {m.schema}: written by a newer demokit")
        where = {"parameters": m.parameters, "seeds": m.seeds, "results": m.results}
        values = {}
        for f in dataclasses.fields(cls):
            section = where[f.metadata["section"]]
            key = f.metadata["key"] or f.name
            if isinstance(section, dict) and key in section:
                values[f.name] = section[key]
        return cls(**values)

    def reserved_seeds(self) -> set[int]:
        """Seeds this step used that evaluation must not reuse."""
        return set()


@dataclasses.dataclass(kw_only=True)
class GenerationManifest(TypedManifest):
    KIND: ClassVar[str] = "generation"
    env_id: str = _p("")
    expert: str = _p("")
    n: int = _p(0)
    seed: int = _p(0)
    control_mode: str | None = _p()
    obs_mode: str | None = _p()
    max_episode_steps: int | None = _p()
    max_episode_steps_is_env_default: bool | None = _p()
    env_max_episode_steps: int | None = _p()
    max_attempts: int | None = _p()
    keep_failed: bool = _p(False)
    sim_backend: str = _p("")
    scene_block: int | None = _p()
    expert_info: dict[str, Any] = _p({})
    policy: str = _s("")
    start: int | None = _s()
    attempted: list[int] = _s([])
    successful: list[int] = _s([])
    failed: list[int] = _s([])
    skipped_reserved: list[int] = _s([])
    complete: bool = _r(False)
    stopped: str = _r("")
    attempts: int = _r(0)
    successes: int = _r(0)
    failures: int = _r(0)
    success_rate: float | None = _r()
    failure_reasons: dict[str, int] = _r({})
    episode_length: dict[str, Any] = _r({})
    failed_episode_length: dict[str, Any] = _r({})
    wall_time_s: float = _r(0.0)
    successes_per_s: float | None = _r()
    resumed: bool = _r(False)
    attempt_log: Rows = _r([])

    def reserved_seeds(self) -> set[int]:
        seeds = [self.start, self.attempted, self.successful, self.failed, self.skipped_reserved]
        return set(ints(seeds))


@dataclasses.dataclass(kw_only=True)
class ReplayManifest(TypedManifest):
    KIND: ClassVar[str] = "replay"
    env_id: str = _p("")
    source_control_mode: str | None = _p()
    source_obs_mode: str | None = _p()
    control_mode: str | None = _p()
    obs_mode: str | None = _p()
    count: int | None = _p()
    keep_failed: bool = _p(False)
    workers: int = _p(1)
    shard_sizes: list[int] = _p([])
    maniskill_replay: dict[str, Any] = _p({})
    episode_seeds: list[Any] = _s([])
    episodes_in: int | None = _r()
    converted: int | None = _r()
    dropped: Rows = _r([])
    id_map: dict[str, Any] = _r({})
    lengths_before: dict[str, Any] = _r({})
    lengths_after: dict[str, Any] = _r({})
    lengthened: int | None = _r()
    shortened: int | None = _r()

    def reserved_seeds(self) -> set[int]:
        mapped = self.id_map.get("episode_seed", []) if isinstance(self.id_map, dict) else []
        return set(ints(self.episode_seeds)) | set(_row_seeds(self.dropped)) | set(ints(mapped))


@dataclasses.dataclass(kw_only=True)
class MergeManifest(TypedManifest):
    KIND: ClassVar[str] = "merge"
    input_paths: list[str] = _p([], key="inputs")
    renumbered: str = _p("")
    must_match: list[str] = _p([])
    env_kwargs_differences: dict[str, Any] = _p({})
    episode_seeds: list[Any] = _s([])
    episodes: int = _r(0)
    per_input: Rows = _r([])
    origins: dict[str, Any] = _r({})
    duplicate_seeds: dict[str, list[int]] = _r({})
    duplicate_seeds_across_inputs: dict[str, list[int]] = _r({})

    def reserved_seeds(self) -> set[int]:
        kept = self.origins.get("episode_seed", []) if isinstance(self.origins, dict) else []
        return set(ints(self.episode_seeds)) | set(ints(kept))


@dataclasses.dataclass(kw_only=True)
class SplitManifest(TypedManifest):
    KIND: ClassVar[str] = "split"
    role: str = _p("train")
    size: int = _p(0)
    seed: int = _p(0)
    method: str = _p("")
    sizes: list[int] = _p([])
    val: int | float | str | None = _p()
    val_size: int = _p(0)
    eligibility: dict[str, Any] = _p({})
    split_seed: int | None = _s()
    episode_seeds: list[Any] = _s([])
    ids: list[int] = _r([])
    episodes: int = _r(0)
    source_episodes: int = _r(0)
    eligible: int = _r(0)
    excluded: dict[str, list[int]] = _r({})
    prefix_of: list[str] | None = _r(omit_none=True)
    validation_ids: list[int] | None = _r(omit_none=True)
    validation_dir: str | None = _r(omit_none=True)
    disjoint_from: list[str] | None = _r(omit_none=True)

    def reserved_seeds(self) -> set[int]:
        return set(ints([self.split_seed, self.episode_seeds]))


@dataclasses.dataclass(kw_only=True)
class ExportManifest(TypedManifest):
    KIND: ClassVar[str] = "export"
    format: str = _p("lerobot")
    out: str = _p("")
    repo_id: str = _p("")
    pad_to: list[str] = _p([])
    align: str = _p("fields")
    stats: str | None = _p()
    stats_over: dict[str, Any] | str = _p({})
    stats_inputs: list[str] = _p([])
    mix: float | None = _p()
    workers: int = _p(1)
    mix_seed: int | None = _s(omit_none=True)
    episodes: int = _r(0)
    frames: int = _r(0)
    distinct_episodes: int | None = _r()
    fps: int | float | None = _r()
    fps_source: str = _r("")
    control_mode: str | None = _r()
    obs_modes: list[str] = _r([])
    cameras: dict[str, list[int]] = _r({})
    camera_storage: str | None = _r(omit_none=True)  # how rgb and depth are stored (exports with cameras)
    camera_stats: str | None = _r(omit_none=True)  # how LeRobot camera statistics were computed
    tasks: dict[str, str] = _r({})
    time_padding: dict[str, Any] | str = _r("")
    layout: dict[str, Any] | None = _r()
    target_share: float | None = _r()
    episode_table: Rows = _r([])
    reward: str = _r("")
    store: str = _r("")

    def reserved_seeds(self) -> set[int]:
        return set(ints(self.mix_seed)) | set(_row_seeds(self.episode_table))


@dataclasses.dataclass(kw_only=True)
class TrainingManifest(TypedManifest):
    KIND: ClassVar[str] = "training"
    policy: str = _p("")
    preset: str = _p("")
    preset_values: dict[str, Any] = _p({})
    steps: int = _p(0)
    batch_size: int | None = _p()
    extra_lerobot_options: list[str] = _p([])
    device: str = _p("")
    torch_cpu_threads: int | None = _p()
    save_every: int | None = _p()
    normalization_mapping: dict[str, Any] | None = _p()
    normalization_stats: dict[str, Any] = _p({})
    ema: str = _p("")
    init_from: str | None = _p()
    lerobot_command: str = _p("")
    env_ids: list[str] = _p([])
    control_mode: str | None = _p()
    fps: float | None = _p()
    training_seed: int | None = _s()
    checkpoints: list[int] = _r([])
    final_loss: float | None = _r()
    seconds: float = _r(0.0)
    dataset: dict[str, Any] = _r({})
    max_episode_length: int | None = _r()

    def reserved_seeds(self) -> set[int]:
        return set(ints(self.training_seed))


@dataclasses.dataclass(kw_only=True)
class EvaluationManifest(TypedManifest):
    KIND: ClassVar[str] = "evaluation"
    env_id: str = _p("")
    control_mode: str | None = _p()
    obs_mode: str = _p("state")
    sim_backend: str = _p("")
    max_episode_steps: int | None = _p()
    max_episode_steps_source: str = _p("")
    episodes: int = _p(0)
    device: str = _p("")
    sampler: Any = _p()
    precision: str = _p("float32")
    envs: int | None = _p()
    policy: str = _p("")
    recorded: str = _p("")
    episode_seeds: list[int] = _s([])
    success_once: dict[str, Any] = _r({})
    success_at_end: dict[str, Any] = _r({})
    episode_length: dict[str, Any] = _r({})

    def reserved_seeds(self) -> set[int]:
        return set(ints(self.episode_seeds))


@dataclasses.dataclass(kw_only=True)
class ExpertManifest(TypedManifest):
    KIND: ClassVar[str] = "expert"
    algorithm: str = _p("")
    env_id: str = _p("")
    control_mode: str | None = _p()
    obs: str = _p("")
    obs_dim: int | None = _p()
    action_dim: int | None = _p()
    layout_env_ids: list[str] = _p([])
    layout: dict[str, Any] | None = _p()
    reward_mode: str = _p("")
    ignore_terminations: bool = _p(True)
    max_episode_steps: int | None = _p()
    sim_backend: str = _p("")
    n_envs: int | None = _p()
    timesteps_requested: int | None = _p()
    init_from: str | None = _p()
    freeze_layers: Any = _p()
    frozen_parameters: Any = _p()
    transferred_parameters: Any = _p()
    eval_every: int | None = _p()
    keep: str | None = _p()
    ppo: dict[str, Any] = _p({})
    train: int | None = _s()
    train_reset_seeds: list[int] = _s([])
    curve_eval: list[int] = _s([])
    final_eval: list[int] = _s([])
    timesteps: int | None = _r()
    train_wall_s: float | None = _r()
    wall_s: float | None = _r()
    env_steps_per_s: float | None = _r()
    kept: str | None = _r()
    kept_timesteps: int | None = _r()
    kept_curve_success: float | None = _r()
    final_success: float | None = _r()
    final_success_at_end: float | None = _r()
    final_return: float | None = _r()
    final_eval_episodes: int | None = _r()

    def reserved_seeds(self) -> set[int]:
        return set(ints([self.train, self.train_reset_seeds, self.curve_eval, self.final_eval]))


@dataclasses.dataclass(kw_only=True)
class SourceManifest(TypedManifest):
    """A ManiSkill file no demokit command wrote, described from the file alone (demokit.cards.raw)."""

    KIND: ClassVar[str] = "source"
    env_id: str = _p("")
    control_mode: str | None = _p()
    obs_mode: str | None = _p()
    episodes: int = _r(0)
    frames: int = _r(0)
    file_control_mode: str | None = _r(key="control_mode")
    obs_modes: list[str] = _r([])
    source_type: str = _r("unknown")
    sim_backend: str = _r("unknown")
    duplicate_seeds: dict[str, list[int]] = _r({})
    provenance: str = _r("")
    episode_table: Rows = _r([])

    def reserved_seeds(self) -> set[int]:
        return set(_row_seeds(self.episode_table))


@dataclasses.dataclass(kw_only=True)
class OtherManifest(TypedManifest):
    """A kind with no fields of its own (``audit``): only its seeds, each reserved."""

    KIND: ClassVar[str] = "audit"
    seeds: dict[str, Any] = dataclasses.field(default_factory=dict)

    @classmethod
    def from_manifest(cls, m: Manifest) -> OtherManifest:
        return cls(seeds=dict(m.seeds))

    def reserved_seeds(self) -> set[int]:
        return set(ints(list(self.seeds.values())))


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
        SourceManifest,
    )
}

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
