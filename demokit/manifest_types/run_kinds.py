"""The manifests of the learning steps: training, evaluation and PPO experts, and kinds with no fields."""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

from demokit.manifest_types.base import Envelope, TypedManifest, in_parameters, in_results, in_seeds, ints


@dataclasses.dataclass(kw_only=True)
class TrainingManifest(TypedManifest):
    KIND: ClassVar[str] = "training"
    policy: str = in_parameters("")
    preset: str = in_parameters("")
    preset_values: dict[str, Any] = in_parameters({})
    steps: int = in_parameters(0)
    batch_size: int | None = in_parameters()
    extra_lerobot_options: list[str] = in_parameters([])
    device: str = in_parameters("")
    torch_cpu_threads: int | None = in_parameters()
    data_path: str = in_parameters("")  # training items asked for: "memory" (demokit.training.frames) or "lerobot"
    save_every: int | None = in_parameters()
    normalization_mapping: dict[str, Any] | None = in_parameters()
    normalization_stats: dict[str, Any] = in_parameters({})
    ema: str = in_parameters("")
    init_from: str | None = in_parameters()
    lerobot_command: str = in_parameters("")
    env_ids: list[str] = in_parameters([])
    control_mode: str | None = in_parameters()
    fps: float | None = in_parameters()
    training_seed: int | None = in_seeds()
    checkpoints: list[int] = in_results([])
    final_loss: float | None = in_results()
    data_path_used: str = in_results("")  # the path the trainer took ("lerobot" where memory cannot hold the data)
    data_path_note: str = in_results("")  # why, or what was held in memory
    seconds: float = in_results(0.0)
    dataset: dict[str, Any] = in_results({})
    max_episode_length: int | None = in_results()

    def reserved_seeds(self) -> set[int]:
        return set(ints(self.training_seed))


@dataclasses.dataclass(kw_only=True)
class EvaluationManifest(TypedManifest):
    KIND: ClassVar[str] = "evaluation"
    env_id: str = in_parameters("")
    control_mode: str | None = in_parameters()
    obs_mode: str = in_parameters("state")
    sim_backend: str = in_parameters("")
    max_episode_steps: int | None = in_parameters()
    max_episode_steps_source: str = in_parameters("")
    episodes: int = in_parameters(0)
    device: str = in_parameters("")
    sampler: Any = in_parameters()
    precision: str = in_parameters("float32")
    envs: int | None = in_parameters()
    policy: str = in_parameters("")
    recorded: str = in_parameters("")
    episode_seeds: list[int] = in_seeds([])
    success_once: dict[str, Any] = in_results({})
    success_at_end: dict[str, Any] = in_results({})
    episode_length: dict[str, Any] = in_results({})

    def reserved_seeds(self) -> set[int]:
        return set(ints(self.episode_seeds))


@dataclasses.dataclass(kw_only=True)
class ExpertManifest(TypedManifest):
    KIND: ClassVar[str] = "expert"
    algorithm: str = in_parameters("")
    env_id: str = in_parameters("")
    control_mode: str | None = in_parameters()
    obs: str = in_parameters("")
    obs_dim: int | None = in_parameters()
    action_dim: int | None = in_parameters()
    layout_env_ids: list[str] = in_parameters([])
    layout: dict[str, Any] | None = in_parameters()
    reward_mode: str = in_parameters("")
    ignore_terminations: bool = in_parameters(True)
    max_episode_steps: int | None = in_parameters()
    sim_backend: str = in_parameters("")
    n_envs: int | None = in_parameters()
    timesteps_requested: int | None = in_parameters()
    init_from: str | None = in_parameters()
    freeze_layers: Any = in_parameters()
    frozen_parameters: Any = in_parameters()
    transferred_parameters: Any = in_parameters()
    eval_every: int | None = in_parameters()
    keep: str | None = in_parameters()
    ppo: dict[str, Any] = in_parameters({})
    train: int | None = in_seeds()
    train_reset_seeds: list[int] = in_seeds([])
    curve_eval: list[int] = in_seeds([])
    final_eval: list[int] = in_seeds([])
    # a shipped expert's (scripts/ship_expert.py): seeds disjoint from every seed above, and its scores there
    unseen_eval: list[int] | None = in_seeds(omit_none=True)
    timesteps: int | None = in_results()
    train_wall_s: float | None = in_results()
    wall_s: float | None = in_results()
    env_steps_per_s: float | None = in_results()
    kept: str | None = in_results()
    kept_timesteps: int | None = in_results()
    kept_curve_success: float | None = in_results()
    final_success: float | None = in_results()
    final_success_at_end: float | None = in_results()
    final_return: float | None = in_results()
    final_eval_episodes: int | None = in_results()
    unseen_success: float | None = in_results(omit_none=True)
    unseen_success_ci95: list[float] | None = in_results(omit_none=True)
    unseen_success_at_end: float | None = in_results(omit_none=True)
    unseen_success_at_end_ci95: list[float] | None = in_results(omit_none=True)
    unseen_eval_episodes: int | None = in_results(omit_none=True)

    def reserved_seeds(self) -> set[int]:
        return set(
            ints([self.train, self.train_reset_seeds, self.curve_eval, self.final_eval, self.unseen_eval])
        )


@dataclasses.dataclass(kw_only=True)
class OtherManifest(TypedManifest):
    """A kind with no fields of its own (``audit``): only its seeds, each reserved."""

    KIND: ClassVar[str] = "audit"
    seeds: dict[str, Any] = dataclasses.field(default_factory=dict)

    @classmethod
    def from_manifest(cls, m: Envelope) -> OtherManifest:
        return cls(seeds=dict(m.seeds))

    def reserved_seeds(self) -> set[int]:
        return set(ints(list(self.seeds.values())))
