"""The manifests of the data steps: generation, replay, merge, split, export, and a raw source file."""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

from demokit.manifest_types.base import (
    Rows,
    TypedManifest,
    in_parameters,
    in_results,
    in_seeds,
    ints,
    row_seeds,
)


@dataclasses.dataclass(kw_only=True)
class GenerationManifest(TypedManifest):
    KIND: ClassVar[str] = "generation"
    env_id: str = in_parameters("")
    expert: str = in_parameters("")
    n: int = in_parameters(0)
    seed: int = in_parameters(0)
    control_mode: str | None = in_parameters()
    obs_mode: str | None = in_parameters()
    max_episode_steps: int | None = in_parameters()
    max_episode_steps_is_env_default: bool | None = in_parameters()
    env_max_episode_steps: int | None = in_parameters()
    max_attempts: int | None = in_parameters()
    keep_failed: bool = in_parameters(False)
    sim_backend: str = in_parameters("")
    scene_block: int | None = in_parameters()
    expert_info: dict[str, Any] = in_parameters({})
    policy: str = in_seeds("")
    start: int | None = in_seeds()
    attempted: list[int] = in_seeds([])
    successful: list[int] = in_seeds([])
    failed: list[int] = in_seeds([])
    skipped_reserved: list[int] = in_seeds([])
    complete: bool = in_results(False)
    stopped: str = in_results("")
    attempts: int = in_results(0)
    successes: int = in_results(0)
    failures: int = in_results(0)
    success_rate: float | None = in_results()
    failure_reasons: dict[str, int] = in_results({})
    episode_length: dict[str, Any] = in_results({})
    failed_episode_length: dict[str, Any] = in_results({})
    wall_time_s: float = in_results(0.0)
    successes_per_s: float | None = in_results()
    resumed: bool = in_results(False)
    attempt_log: Rows = in_results([])

    def reserved_seeds(self) -> set[int]:
        seeds = [self.start, self.attempted, self.successful, self.failed, self.skipped_reserved]
        return set(ints(seeds))


@dataclasses.dataclass(kw_only=True)
class ReplayManifest(TypedManifest):
    KIND: ClassVar[str] = "replay"
    env_id: str = in_parameters("")
    source_control_mode: str | None = in_parameters()
    source_obs_mode: str | None = in_parameters()
    control_mode: str | None = in_parameters()
    obs_mode: str | None = in_parameters()
    count: int | None = in_parameters()
    keep_failed: bool = in_parameters(False)
    workers: int = in_parameters(1)
    shard_sizes: list[int] = in_parameters([])
    maniskill_replay: dict[str, Any] = in_parameters({})
    retry: str | None = in_parameters()  # the ManiSkill switch failed episodes were retried with
    episode_seeds: list[Any] = in_seeds([])
    episodes_in: int | None = in_results()
    converted: int | None = in_results()
    dropped: Rows = in_results([])
    id_map: dict[str, Any] = in_results({})
    lengths_before: dict[str, Any] = in_results({})
    lengths_after: dict[str, Any] = in_results({})
    lengthened: int | None = in_results()
    shortened: int | None = in_results()
    ledger: dict[str, Any] = in_results({})  # replay_ledger.json's counts (replay/ledger.py: Ledger.summary)

    def reserved_seeds(self) -> set[int]:
        mapped = self.id_map.get("episode_seed", []) if isinstance(self.id_map, dict) else []
        return set(ints(self.episode_seeds)) | set(row_seeds(self.dropped)) | set(ints(mapped))


@dataclasses.dataclass(kw_only=True)
class MergeManifest(TypedManifest):
    KIND: ClassVar[str] = "merge"
    input_paths: list[str] = in_parameters([], key="inputs")
    renumbered: str = in_parameters("")
    must_match: list[str] = in_parameters([])
    env_kwargs_differences: dict[str, Any] = in_parameters({})
    episode_seeds: list[Any] = in_seeds([])
    episodes: int = in_results(0)
    per_input: Rows = in_results([])
    origins: dict[str, Any] = in_results({})
    duplicate_seeds: dict[str, list[int]] = in_results({})
    duplicate_seeds_across_inputs: dict[str, list[int]] = in_results({})
    # the inputs' demonstrators compared (demokit.audit.demonstrators.Comparison.to_dict); two inputs or more
    demonstrators: dict[str, Any] | None = in_results(omit_none=True)

    def reserved_seeds(self) -> set[int]:
        kept = self.origins.get("episode_seed", []) if isinstance(self.origins, dict) else []
        return set(ints(self.episode_seeds)) | set(ints(kept))


@dataclasses.dataclass(kw_only=True)
class SplitManifest(TypedManifest):
    KIND: ClassVar[str] = "split"
    role: str = in_parameters("train")
    size: int = in_parameters(0)
    seed: int = in_parameters(0)
    method: str = in_parameters("")
    sizes: list[int] = in_parameters([])
    val: int | float | str | None = in_parameters()
    val_size: int = in_parameters(0)
    eligibility: dict[str, Any] = in_parameters({})
    split_seed: int | None = in_seeds()
    episode_seeds: list[Any] = in_seeds([])
    ids: list[int] = in_results([])
    episodes: int = in_results(0)
    source_episodes: int = in_results(0)
    eligible: int = in_results(0)
    excluded: dict[str, list[int]] = in_results({})
    prefix_of: list[str] | None = in_results(omit_none=True)
    validation_ids: list[int] | None = in_results(omit_none=True)
    validation_dir: str | None = in_results(omit_none=True)
    disjoint_from: list[str] | None = in_results(omit_none=True)

    def reserved_seeds(self) -> set[int]:
        return set(ints([self.split_seed, self.episode_seeds]))


@dataclasses.dataclass(kw_only=True)
class ExportManifest(TypedManifest):
    KIND: ClassVar[str] = "export"
    format: str = in_parameters("lerobot")
    out: str = in_parameters("")
    repo_id: str = in_parameters("")
    pad_to: list[str] = in_parameters([])
    align: str = in_parameters("fields")
    stats: str | None = in_parameters()
    stats_over: dict[str, Any] | str = in_parameters({})
    stats_inputs: list[str] = in_parameters([])
    mix: float | None = in_parameters()
    workers: int = in_parameters(1)
    mix_seed: int | None = in_seeds(omit_none=True)
    hold: int | None = in_parameters(
        omit_none=True
    )  # frames of the final state appended to each episode (--hold)
    hold_rule: str | None = in_results(
        omit_none=True
    )  # what the held frames hold (demokit.export.hold.HOLD_RULE)
    episodes: int = in_results(0)
    frames: int = in_results(0)
    distinct_episodes: int | None = in_results()
    fps: int | float | None = in_results()
    fps_source: str = in_results("")
    control_mode: str | None = in_results()
    obs_modes: list[str] = in_results([])
    cameras: dict[str, list[int]] = in_results({})
    camera_storage: str | None = in_results(
        omit_none=True
    )  # how rgb and depth are stored (exports with cameras)
    camera_stats: str | None = in_results(omit_none=True)  # how LeRobot camera statistics were computed
    tasks: dict[str, str] = in_results({})
    time_padding: dict[str, Any] | str = in_results("")
    layout: dict[str, Any] | None = in_results()
    target_share: float | None = in_results()
    episode_table: Rows = in_results([])
    reward: str = in_results("")
    store: str = in_results("")
    # the inputs' demonstrators compared (demokit.audit.demonstrators.Comparison.to_dict); two inputs or more
    demonstrators: dict[str, Any] | None = in_results(omit_none=True)

    def reserved_seeds(self) -> set[int]:
        return set(ints(self.mix_seed)) | set(row_seeds(self.episode_table))


@dataclasses.dataclass(kw_only=True)
class SourceManifest(TypedManifest):
    """A ManiSkill file no demokit command wrote, described from the file alone (demokit.cards.raw)."""

    KIND: ClassVar[str] = "source"
    env_id: str = in_parameters("")
    control_mode: str | None = in_parameters()
    obs_mode: str | None = in_parameters()
    episodes: int = in_results(0)
    frames: int = in_results(0)
    file_control_mode: str | None = in_results(key="control_mode")
    obs_modes: list[str] = in_results([])
    source_type: str = in_results("unknown")
    sim_backend: str = in_results("unknown")
    duplicate_seeds: dict[str, list[int]] = in_results({})
    provenance: str = in_results("")
    episode_table: Rows = in_results([])

    def reserved_seeds(self) -> set[int]:
        return set(row_seeds(self.episode_table))
