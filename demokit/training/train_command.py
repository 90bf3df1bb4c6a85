"""The ``lerobot-train`` command that works for one LeRobot export, written into it as it is made.

``lerobot_train.sh`` runs LeRobot's own trainer on the export from any folder (options given after it are
added: ``--steps``, ``--output_dir``, ...); ``lerobot_train.json`` holds the same settings as a draccus
config for ``lerobot-train --config_path=lerobot_train.json``, run from the export's folder (its
``dataset.root`` is ``.``). Both set what LeRobot 0.4.4 needs beyond ``--dataset.root``:

- ``--dataset.repo_id`` (required even for a local root);
- ``--policy.push_to_hub=false`` (the default pushes, and needs ``--policy.repo_id``);
- ``--policy.normalization_mapping`` with ``ENV`` (the diffusion default leaves
  ``observation.environment_state`` unnormalized; demokit.training.presets.NORMALIZATION_MAPPING).
"""

from __future__ import annotations

import json
import shlex
from pathlib import Path
from typing import Any

from demokit.training.presets import NORMALIZATION_MAPPING, cli_value

TRAIN_SCRIPT = "lerobot_train.sh"
TRAIN_CONFIG = "lerobot_train.json"
POLICY = "diffusion"
VIDEO_BACKEND = "pyav"  # torchcodec is not a dependency of demokit


def train_args(repo_id: str, root: str) -> list[str]:
    """lerobot-train's options for the export at ``root`` (as the shell will see it)."""
    return [
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={root}",
        f"--dataset.video_backend={VIDEO_BACKEND}",
        f"--policy.type={POLICY}",
        "--policy.push_to_hub=false",
        f"--policy.normalization_mapping={cli_value(NORMALIZATION_MAPPING)}",
    ]


def train_command(repo_id: str, root: str) -> str:
    """The one-line command, for a card or a README (``root`` as typed, e.g. ``./NAME``)."""
    return shlex.join(["lerobot-train", *train_args(repo_id, root)])


def train_config(repo_id: str) -> dict[str, Any]:
    """The same settings as a draccus config file of LeRobot's TrainPipelineConfig (root: its folder)."""
    return {
        "dataset": {"repo_id": repo_id, "root": ".", "video_backend": VIDEO_BACKEND},
        "policy": {
            "type": POLICY,
            "push_to_hub": False,
            "normalization_mapping": dict(NORMALIZATION_MAPPING),
        },
    }


def train_script(repo_id: str) -> str:
    lines = [shlex.quote(a) for a in train_args(repo_id, "ROOT")]
    lines = [a.replace("=ROOT", '="$DIR"') if a == "--dataset.root=ROOT" else a for a in lines]
    body = " \\\n  ".join(["exec lerobot-train", *lines, '"$@"'])
    return (
        "#!/bin/sh\n"
        f"# Train LeRobot's {POLICY} policy on this export (written by demokit export). Run it from any\n"
        "# folder; options after it are added, e.g. --steps=2 --output_dir=outputs/run (LeRobot's defaults\n"
        f"# otherwise). The same settings as a config: lerobot-train --config_path={TRAIN_CONFIG}, run here.\n"
        "# `demokit train` runs this trainer with demokit's presets and EMA of weights.\n"
        'DIR=$(cd "$(dirname "$0")" && pwd)\n'
        f"{body}\n"
    )


def write_train_files(folder: Path, repo_id: str) -> list[Path]:
    """Write ``lerobot_train.sh`` (executable) and ``lerobot_train.json`` into ``folder``."""
    script, config = folder / TRAIN_SCRIPT, folder / TRAIN_CONFIG
    script.write_text(train_script(repo_id))
    script.chmod(0o755)
    config.write_text(json.dumps(train_config(repo_id), indent=2) + "\n")
    return [script, config]
