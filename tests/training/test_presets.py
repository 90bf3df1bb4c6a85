"""Training presets, typed: what a manifest records of one (``preset_values``: the same keys, order and
values as before they were typed), the warm-up and EMA they give, and that nobody can change one in place."""

from __future__ import annotations

import json

import pytest

from demokit.errors import BadInput
from demokit.training.presets import PRESETS, policy_horizon, preset

CPU_VALUES = (
    '{"policy": {"down_dims": [64, 128, 256], "horizon": 16, "n_obs_steps": 2, "n_action_steps": 4, '
    '"kernel_size": 5, "n_groups": 8, "diffusion_step_embed_dim": 64, "noise_scheduler_type": "DDPM", '
    '"num_train_timesteps": 100, "num_inference_steps": 100, "optimizer_lr": 0.0003, "scheduler_name": '
    '"cosine"}, "warmup_fraction": 0.1, "ema_power": 0.75, "batch_size": 64, "num_workers": 0, "steps": 2000}'
)


def test_recorded_values_are_what_manifests_have_always_held():
    assert json.dumps(preset("cpu").values()) == CPU_VALUES  # study stages compare these (check_stage_options)
    paper = preset("paper").values()
    assert list(paper) == ["policy", "batch_size", "num_workers", "steps"]  # demokit's keys only where set
    assert paper["policy"]["scheduler_warmup_steps"] == 500 and paper["steps"] == 30_000


def test_warm_up_and_ema_follow_the_run():
    cpu, paper = preset("cpu"), preset("paper")
    assert cpu.warmup_steps(2000) == 200 and cpu.warmup_steps(4001) == 400 and cpu.ema == 0.75
    assert paper.warmup_steps(2000) is None and paper.ema == 0.0  # its own fixed warm-up, no EMA
    assert policy_horizon() == 16 == PRESETS["small"].horizon


def test_a_preset_cannot_be_changed_in_place():
    cpu = preset("cpu")
    with pytest.raises(TypeError):
        cpu.policy["optimizer_lr"] = 1.0  # type: ignore[index]
    copy = cpu.values()
    copy["policy"]["down_dims"].append(512)
    assert cpu.values()["policy"]["down_dims"] == [64, 128, 256]


def test_an_unknown_preset_is_refused():
    with pytest.raises(BadInput, match="unknown preset 'huge': choose one of cpu, paper, small"):
        preset("huge")
