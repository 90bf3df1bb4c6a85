"""Training handoff: LeRobot's trainer on demokit exports (``demokit train``)."""

from demokit.training.checkpoint import Checkpoint, checkpoint_dirs, resolve_checkpoint
from demokit.training.dataset import DatasetFacts, read_dataset
from demokit.training.trainer import TrainConfig, TrainResult, train_policy

__all__ = [
    "Checkpoint",
    "DatasetFacts",
    "TrainConfig",
    "TrainResult",
    "checkpoint_dirs",
    "read_dataset",
    "resolve_checkpoint",
    "train_policy",
]
