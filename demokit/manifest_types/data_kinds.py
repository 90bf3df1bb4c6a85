"""The manifests of the data steps: generation, replay, merge, split, export, and a raw source file."""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

from demokit.manifest_types.base import Rows, TypedManifest, _p, _r, _row_seeds, _s, ints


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
    hold: int | None = _p(omit_none=True)  # frames of the final state appended to each episode (--hold)
    hold_rule: str | None = _r(omit_none=True)  # what the held frames hold (demokit.export.hold.HOLD_RULE)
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


DATA_KINDS = (
    GenerationManifest,
    ReplayManifest,
    MergeManifest,
    SplitManifest,
    ExportManifest,
    SourceManifest,
)
