"""The manifests of the learning steps: training, evaluation and PPO experts, and kinds with no fields."""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

from demokit.manifest import Manifest
from demokit.manifest_types.base import TypedManifest, _p, _r, _s, ints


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
    data_path: str = _p("")  # training items asked for: "memory" (demokit.training.frames) or "lerobot"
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
    data_path_used: str = _r("")  # the path the trainer took ("lerobot" where memory cannot hold the data)
    data_path_note: str = _r("")  # why, or what was held in memory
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
class OtherManifest(TypedManifest):
    """A kind with no fields of its own (``audit``): only its seeds, each reserved."""

    KIND: ClassVar[str] = "audit"
    seeds: dict[str, Any] = dataclasses.field(default_factory=dict)

    @classmethod
    def from_manifest(cls, m: Manifest) -> OtherManifest:
        return cls(seeds=dict(m.seeds))

    def reserved_seeds(self) -> set[int]:
        return set(ints(list(self.seeds.values())))


RUN_KINDS = (TrainingManifest, EvaluationManifest, ExpertManifest)  # OtherManifest: every other kind
