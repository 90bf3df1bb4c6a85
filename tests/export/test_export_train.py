"""LeRobot's diffusion policy trains on a PickCube export and fine-tunes from that checkpoint on the
PushCube export of the same layout (lerobot-train itself, CPU, a tiny U-Net, 2 steps each)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from exports_helpers import UNION, base, union_export

from demokit.manifest import Manifest

SMALL = [
    "--policy.down_dims=[16,32]", "--policy.kernel_size=3", "--policy.n_groups=4",
    "--policy.diffusion_step_embed_dim=16", "--policy.num_train_timesteps=100",
    "--policy.num_inference_steps=4", "--policy.horizon=16", "--policy.n_obs_steps=2",
    "--policy.n_action_steps=8",
]  # fmt: skip


def _train(root: Path, out: Path, policy: list[str]) -> subprocess.CompletedProcess:
    repo = Manifest.read(root / "manifest.json").parameters["repo_id"]
    cmd = [
        sys.executable, "-m", "lerobot.scripts.lerobot_train", f"--dataset.repo_id={repo}",
        f"--dataset.root={root}", "--dataset.video_backend=pyav", *policy, "--policy.device=cpu",
        "--policy.push_to_hub=false", "--steps=2", "--batch_size=2", "--num_workers=0", "--save_freq=2",
        "--log_freq=1", "--eval_freq=0", "--wandb.enable=false", f"--output_dir={out}", "--seed=0",
    ]  # fmt: skip
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}
    r = subprocess.run(cmd, capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    return r


def _weights(path: Path) -> dict:
    from safetensors.torch import load_file

    return load_file(str(path / "model.safetensors"))


@pytest.mark.slow
def test_train_on_pick_then_finetune_on_push(tmp_path_factory):
    import torch
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy

    pick, push = (union_export(tmp_path_factory, e) for e in UNION)
    run1 = base(tmp_path_factory) / "train-pick"
    _train(pick, run1, ["--policy.type=diffusion", *SMALL])
    ckpt = run1 / "checkpoints" / "last" / "pretrained_model"
    assert (ckpt / "model.safetensors").is_file()
    source = _weights(ckpt)

    # the policy lerobot-train builds for fine-tuning (make_policy with the checkpoint as pretrained_path,
    # the PushCube export's metadata) starts from the checkpoint's weights, not a fresh initialization
    cfg = PreTrainedConfig.from_pretrained(str(ckpt))
    cfg.pretrained_path = str(ckpt)
    cfg.device = "cpu"
    repo = Manifest.read(push / "manifest.json").parameters["repo_id"]
    policy = make_policy(cfg, ds_meta=LeRobotDatasetMetadata(repo, root=push))
    state = policy.state_dict()
    assert set(source) <= set(state)
    for k, v in source.items():
        assert torch.equal(state[k].cpu(), v), k

    run2 = base(tmp_path_factory) / "finetune-push"
    r = _train(push, run2, [f"--policy.path={ckpt}"])
    tuned = _weights(run2 / "checkpoints" / "last" / "pretrained_model")
    assert tuned.keys() == source.keys()
    assert any(not torch.equal(tuned[k], source[k]) for k in source)  # the fine-tune updated the weights
    assert "loss" in (r.stdout + r.stderr)
