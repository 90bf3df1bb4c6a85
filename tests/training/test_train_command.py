"""Commands that work as written: the lerobot-train command a LeRobot export writes into itself runs for 2
steps as written (and its draccus config with --config_path), offline, and leaves a checkpoint."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from exports_helpers import state_replay

from demokit.export.run import export_dataset
from demokit.training.train_command import TRAIN_CONFIG, TRAIN_SCRIPT, train_command

RUN_FOR_2 = ["--steps=2", "--save_freq=2", "--batch_size=2", "--num_workers=0", "--log_freq=1"]


@pytest.fixture(scope="module")
def export(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("traincmd") / "n2"
    export_dataset([state_replay(tmp_path_factory, "PushCube-v1")], "lerobot", out, card=False)
    return out


def _env() -> dict[str, str]:
    bin_dir = str(Path(sys.executable).parent)  # lerobot-train is installed beside this Python
    return {**os.environ, "PATH": f"{bin_dir}:{os.environ['PATH']}", "HF_HUB_OFFLINE": "1"}


def _trained(run: Path) -> dict:
    cfg = run / "checkpoints" / "000002" / "pretrained_model" / "config.json"
    assert (cfg.parent / "model.safetensors").is_file()
    return json.loads(cfg.read_text())


def test_the_written_script_trains_two_steps(export, tmp_path):
    assert shutil.which("lerobot-train", path=_env()["PATH"])
    script = export / TRAIN_SCRIPT
    assert os.access(script, os.X_OK) and "demokit/n2" in script.read_text()
    run = tmp_path / "run"
    cmd = [str(script), *RUN_FOR_2, f"--output_dir={run}"]
    done = subprocess.run(cmd, cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    cfg = _trained(run)
    assert cfg["normalization_mapping"]["ENV"] == "MIN_MAX"  # observation.environment_state normalized


@pytest.mark.slow  # the same lerobot-train run as the script's, from its config file: -m slow
def test_the_written_config_trains_two_steps(export, tmp_path):
    run = tmp_path / "run"
    cmd = ["lerobot-train", f"--config_path={TRAIN_CONFIG}", *RUN_FOR_2, f"--output_dir={run}"]
    done = subprocess.run(cmd, cwd=export, env=_env(), capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    assert _trained(run)["normalization_mapping"]["ENV"] == "MIN_MAX"


def test_the_one_line_command_names_what_lerobot_needs():
    line = train_command("demokit/n2", "./n2")
    for part in ("--dataset.repo_id=demokit/n2", "--dataset.root=./n2", "--policy.type=diffusion",
                 "--policy.push_to_hub=false", '"ENV":"MIN_MAX"'):  # fmt: skip
        assert part in line
