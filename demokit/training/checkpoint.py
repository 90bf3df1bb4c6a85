"""Finding a LeRobot checkpoint and the demokit training run (manifest, layout) it belongs to.

A run folder written by ``demokit train``::

    <run>/manifest.json   kind "training", parents: the dataset's export manifest
    <run>/layout.json     the dataset's layout (how observations were packed)
    <run>/command.txt     the demokit command and the exact lerobot-train command
    <run>/train.log       LeRobot's log
    <run>/lerobot/checkpoints/<step>/pretrained_model/   LeRobot's own checkpoint (config, weights, processors)
    <run>/lerobot/checkpoints/last -> <step>
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from demokit.errors import BadInput
from demokit.layout import Layout
from demokit.manifest import Manifest
from demokit.names import LAYOUT_FILE, MANIFEST_FILE

LEROBOT_DIR = "lerobot"
CHECKPOINTS_DIR = "checkpoints"  # lerobot.utils.constants.CHECKPOINTS_DIR
LAST_LINK = "last"  # lerobot.utils.constants.LAST_CHECKPOINT_LINK
PRETRAINED_DIR = "pretrained_model"  # lerobot.utils.constants.PRETRAINED_MODEL_DIR
COMMAND_FILE = "command.txt"
LOG_FILE = "train.log"


@dataclasses.dataclass
class Checkpoint:
    """A LeRobot ``pretrained_model`` folder, with the demokit run around it when there is one."""

    pretrained: Path
    step: int | None
    run_dir: Path | None
    manifest: Manifest | None
    layout: Layout | None

    @property
    def config(self) -> dict[str, Any]:
        return json.loads((self.pretrained / "config.json").read_text())

    def shapes(self) -> dict[str, list[int]]:
        cfg = self.config
        feats = {**cfg.get("input_features", {}), **cfg.get("output_features", {})}
        return {k: list(v["shape"]) for k, v in feats.items()}

    def describe(self) -> str:
        return f"{self.pretrained}" + (f" (step {self.step})" if self.step is not None else "")


def checkpoint_dirs(run_dir: Path | str) -> list[tuple[int, Path]]:
    """(step, pretrained_model dir) of every checkpoint a run saved, by step."""
    ck = Path(run_dir) / LEROBOT_DIR / CHECKPOINTS_DIR
    out = []
    for d in ck.glob("*") if ck.is_dir() else []:
        if d.name.isdigit() and (d / PRETRAINED_DIR / "config.json").is_file():
            out.append((int(d.name), d / PRETRAINED_DIR))
    return sorted(out)


def _pretrained_dir(p: Path) -> Path:
    for cand in (
        p,
        p / PRETRAINED_DIR,
        p / CHECKPOINTS_DIR / LAST_LINK / PRETRAINED_DIR,
        p / LEROBOT_DIR / CHECKPOINTS_DIR / LAST_LINK / PRETRAINED_DIR,
    ):
        if (cand / "config.json").is_file() and (cand / "model.safetensors").is_file():
            return cand.resolve()
    raise BadInput(
        f"{p}: no LeRobot checkpoint here (expected a demokit run folder, a checkpoints/<step> folder or a "
        "pretrained_model folder with config.json and model.safetensors)"
    )


def _run_dir(pretrained: Path) -> Path | None:
    for d in list(pretrained.parents)[:5]:
        m = d / MANIFEST_FILE
        if m.is_file():
            try:
                if json.loads(m.read_text()).get("kind") == "training":
                    return d
            except ValueError:
                return None
    return None


def resolve_checkpoint(path: Path | str) -> Checkpoint:
    """The checkpoint a user names: a run folder (its last checkpoint), a step folder or pretrained_model."""
    p = Path(path)
    if not p.exists():
        raise BadInput(f"{p}: no such checkpoint")
    pretrained = _pretrained_dir(p)
    step = int(pretrained.parent.name) if pretrained.parent.name.isdigit() else None
    run = _run_dir(pretrained)
    home = run or _dataset_root(pretrained)  # a plain lerobot-train checkpoint: its demokit export's files
    manifest = Manifest.read(home / MANIFEST_FILE) if home and (home / MANIFEST_FILE).is_file() else None
    layout = Layout.read(home / LAYOUT_FILE) if home and (home / LAYOUT_FILE).is_file() else None
    return Checkpoint(pretrained, step, run, manifest, layout)


def _dataset_root(pretrained: Path) -> Path | None:
    """The dataset root a LeRobot checkpoint was trained on (its train_config.json), if it still exists."""
    cfg = pretrained / "train_config.json"
    try:
        root = json.loads(cfg.read_text()).get("dataset", {}).get("root") if cfg.is_file() else None
    except ValueError:
        return None
    return Path(root) if root and Path(root).is_dir() else None
