"""Training presets: the LeRobot diffusion-policy settings behind ``--preset cpu|small|paper``.

Values are LeRobot ``lerobot-train`` options (``--policy.X`` and top-level ones), so a run folder's
command is exactly what a user could retype without demokit; two keys are demokit's own: ``ema_power`` (the
EMA of weights kept around LeRobot's trainer, 0 = none) and ``warmup_fraction`` (learning-rate warm-up as a
share of the run's own step count, replacing ``scheduler_warmup_steps``).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable, Mapping
from types import MappingProxyType
from typing import Any

from demokit.errors import BadInput
from demokit.lengths import horizon_warning, length_summary

# LeRobot 0.4.4's diffusion default maps only VISUAL, STATE and ACTION; observation.environment_state (type
# ENV) would be left unnormalized. Diffusion Policy normalizes every low-dim input to [-1, 1] (min-max).
NORMALIZATION_MAPPING = {"VISUAL": "MEAN_STD", "STATE": "MIN_MAX", "ENV": "MIN_MAX", "ACTION": "MIN_MAX"}

# Checked in lerobot/policies/diffusion/{configuration,modeling}_diffusion.py (0.4.4): no EMA of weights.
EMA_NOTE = (
    "not applied: LeRobot 0.4.4's diffusion policy has no EMA of weights (the reference setup uses one); "
    "checkpoints hold the raw trained weights"
)
EMA_APPLIED = (
    "applied around LeRobot's trainer (demokit.training.lerobot_entry): diffusers' EMAModel with warm-up "
    "power {power}, max decay 0.9999, updated every step; checkpoints hold the EMA weights"
)


@dataclasses.dataclass(frozen=True)
class Preset:
    """One training preset: LeRobot's diffusion-policy options (``policy``, as ``--policy.X`` names them)
    and the run's own: batch size, data workers, steps, and demokit's warm-up share and EMA power."""

    policy: Mapping[str, Any]  # read-only (a MappingProxyType): ``values()`` hands out copies
    batch_size: int
    num_workers: int
    steps: int
    warmup_fraction: float | None = None  # warm-up as a share of the run's steps (None: the policy's own)
    ema_power: float | None = None  # EMA of weights (None or 0: none)

    def __post_init__(self) -> None:
        object.__setattr__(self, "policy", MappingProxyType(dict(self.policy)))

    @property
    def horizon(self) -> int:
        return int(self.policy["horizon"])

    @property
    def ema(self) -> float:
        return float(self.ema_power or 0.0)

    def warmup_steps(self, steps: int) -> int | None:
        """The warm-up fitted to a run of ``steps`` steps (None: the preset's fixed scheduler_warmup_steps)."""
        return None if self.warmup_fraction is None else int(round(float(self.warmup_fraction) * steps))

    def values(self) -> dict[str, Any]:
        """As manifests and study.json record it (``preset_values``): a fresh copy, demokit's own keys only
        where the preset sets them, in the order they have always been written."""
        own = {"warmup_fraction": self.warmup_fraction, "ema_power": self.ema_power}
        return {
            "policy": json.loads(json.dumps(dict(self.policy))),
            **{k: v for k, v in own.items() if v is not None},
            "batch_size": self.batch_size,
            "num_workers": self.num_workers,
            "steps": self.steps,
        }


PRESETS: dict[str, Preset] = {
    # The CPU preset (the default without CUDA): Diffusion Policy's U-Net widths with a smaller step
    # embedding, batch 64, learning rate 3e-4 on a cosine schedule with a warm-up of 10% of the run, EMA of
    # weights, 4 of each chunk's 16 predicted actions executed before the next prediction. Chosen by the
    # sweeps in BENCHMARKS.md ("cpu preset"; commit 4b41c87: lr 3e-4 and 4 actions took PushCube from
    # 84-85% to 92-94% and PickCube from 82% to 89-91% on 100 seeds).
    "cpu": Preset(
        policy={
            "down_dims": (64, 128, 256),
            "horizon": 16,
            "n_obs_steps": 2,
            "n_action_steps": 4,
            "kernel_size": 5,
            "n_groups": 8,
            "diffusion_step_embed_dim": 64,
            "noise_scheduler_type": "DDPM",
            "num_train_timesteps": 100,
            "num_inference_steps": 100,
            "optimizer_lr": 3e-4,
            "scheduler_name": "cosine",
        },
        warmup_fraction=0.1,
        ema_power=0.75,
        batch_size=64,
        num_workers=0,
        steps=2000,
    ),
    # Reference setup: conditional U-Net [64,128,256], horizon 16, 2 obs steps, 8 action steps,
    # DDPM with 100 train steps, AdamW-style Adam (LeRobot's preset: weight decay 1e-6) at 1e-4, cosine.
    "paper": Preset(
        policy={
            "down_dims": (64, 128, 256),
            "horizon": 16,
            "n_obs_steps": 2,
            "n_action_steps": 8,
            "noise_scheduler_type": "DDPM",
            "num_train_timesteps": 100,
            "num_inference_steps": 100,
            "optimizer_lr": 1e-4,
            "scheduler_name": "cosine",
            "scheduler_warmup_steps": 500,
        },
        batch_size=256,
        num_workers=4,
        steps=30_000,
    ),
    # CPU plumbing checks: a tiny U-Net and 4 denoising steps, trains and evaluates in seconds.
    "small": Preset(
        policy={
            "down_dims": (16, 32),
            "horizon": 16,
            "n_obs_steps": 2,
            "n_action_steps": 8,
            "kernel_size": 3,
            "n_groups": 4,
            "diffusion_step_embed_dim": 16,
            "noise_scheduler_type": "DDPM",
            "num_train_timesteps": 100,
            "num_inference_steps": 4,
            "optimizer_lr": 1e-4,
            "scheduler_name": "cosine",
            "scheduler_warmup_steps": 0,
        },
        batch_size=8,
        num_workers=0,
        steps=20,
    ),
}

# Options that describe the network; a fine-tuned run keeps the checkpoint's and sets only training ones.
ARCHITECTURE_KEYS = (
    "down_dims",
    "horizon",
    "n_obs_steps",
    "kernel_size",
    "n_groups",
    "diffusion_step_embed_dim",
    "num_train_timesteps",
    "noise_scheduler_type",
)

HORIZON_PRESET = "cpu"  # the default preset without CUDA: export, audit and cards warn against its horizon


def policy_horizon(preset: str = HORIZON_PRESET) -> int:
    """The action horizon (steps per predicted chunk) of a preset's diffusion policy."""
    return PRESETS[preset].horizon


def horizon_note(lengths: Iterable[int]) -> str | None:
    """The warning line when the median of ``lengths`` is shorter than the cpu preset's horizon, else None."""

    return horizon_warning(
        length_summary(lengths), policy_horizon(), f"the {HORIZON_PRESET} preset's policy horizon"
    )


def preset(name: str) -> Preset:
    if name not in PRESETS:
        raise BadInput(f"unknown preset {name!r}: choose one of {', '.join(PRESETS)}")
    return PRESETS[name]


def default_preset() -> str:
    """``cpu`` on a machine without a CUDA GPU, ``paper`` with one."""
    import torch

    return "paper" if torch.cuda.is_available() else "cpu"


def cli_value(v: Any) -> str:
    """A value as lerobot-train's draccus parser reads it on the command line."""
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, list | tuple | dict):
        return json.dumps(v, separators=(",", ":"))
    return str(v)
