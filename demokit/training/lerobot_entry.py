"""The child process of ``demokit train``: LeRobot's own trainer (``lerobot.scripts.lerobot_train``), with
three things LeRobot 0.4.4 lacks kept around it, not inside it:

- an exponential moving average of the weights (Diffusion Policy's: diffusers' ``EMAModel``, warm-up power
  0.75), updated after every optimizer step; every checkpoint LeRobot saves holds the EMA weights;
- a guard on each step's loss and gradient norm: a NaN or Inf stops training with exit code 3 and one line
  ``demokit: non-finite loss ... at step N`` (LeRobot itself trains on and saves NaN weights);
- for datasets without cameras, items cut from in-memory arrays (``demokit.training.frames``): the same
  tensors as ``LeRobotDataset.__getitem__``, without its per-item Arrow queries, which cost about as much as
  the gradient step on a CPU.

Run as ``python -m demokit.training.lerobot_entry <lerobot-train options>``; the EMA is set by the environment
variable ``DEMOKIT_EMA_POWER`` (``0`` turns it off), torch's threads by ``DEMOKIT_TORCH_THREADS``, the item
path by ``DEMOKIT_DATA_PATH`` (``memory``, the default, or ``lerobot``: LeRobot's own ``__getitem__``,
untouched), and ``DEMOKIT_STEP_LOSSES=FILE`` appends each step's loss to FILE as ``step repr(loss)`` (exact,
for comparisons).
"""

from __future__ import annotations

import math
import os
import sys

import demokit.training.frames as frames
from demokit.children import adopt, tie_forks
from demokit.envvars import TrainerChannel

NONFINITE_EXIT = 3
NONFINITE_MARK = "demokit: non-finite"
EMA_MAX_DECAY = 0.9999


class TrainingGuard:
    """Wraps LeRobot's ``update_policy`` and ``save_checkpoint``: EMA updates, the finiteness check, and
    checkpoints written with the averaged weights (the raw ones are restored right after)."""

    def __init__(self, ema_power: float, loss_file: str | None = None):
        self.ema_power = ema_power
        self.ema = None
        self.step = 0
        self.losses = open(loss_file, "a") if loss_file else None  # open for the whole run

    def wrap_update(self, update_policy):
        def update(train_metrics, policy, *args, **kwargs):
            train_metrics, out = update_policy(train_metrics, policy, *args, **kwargs)
            self.step += 1
            loss, grad = train_metrics.loss.val, train_metrics.grad_norm.val
            if not (math.isfinite(loss) and math.isfinite(grad)):
                print(f"{NONFINITE_MARK} loss {loss} / gradient norm {grad} at step {self.step}", flush=True)
                os._exit(NONFINITE_EXIT)
            if self.losses is not None:
                self.losses.write(f"{self.step} {loss!r}\n")
                self.losses.flush()
            if self.ema_power > 0:
                self._ema_step(policy)
            return train_metrics, out

        return update

    def _ema_step(self, policy) -> None:
        params = list(policy.parameters())
        if self.ema is None:
            from diffusers.training_utils import EMAModel

            self.ema = EMAModel(params, decay=EMA_MAX_DECAY, use_ema_warmup=True, power=self.ema_power)
        self.ema.step(params)

    def wrap_save(self, save_checkpoint):
        def save(*args, policy, **kwargs):
            if self.ema is None:
                return save_checkpoint(*args, policy=policy, **kwargs)
            params = list(policy.parameters())
            self.ema.store(params)
            self.ema.copy_to(params)
            try:
                return save_checkpoint(*args, policy=policy, **kwargs)
            finally:
                self.ema.restore(params)

        return save


def main(argv: list[str]) -> None:

    adopt()  # this trainer dies with the demokit process that started it
    tie_forks()  # and its DataLoader workers with it
    import torch

    channel = TrainerChannel.from_env()
    torch.set_num_threads(channel.threads)
    import lerobot.scripts.lerobot_train as lerobot_train
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    if channel.data_path == frames.LEROBOT:
        print(f"{frames.DATA_PATH_MARK} {frames.LEROBOT}: asked for (`data_path` lerobot)", flush=True)
    else:
        frames.install(LeRobotDataset)
        lerobot_train.make_dataset = frames.wrap_make_dataset(lerobot_train.make_dataset)
    guard = TrainingGuard(channel.ema_power, channel.step_losses)
    lerobot_train.update_policy = guard.wrap_update(lerobot_train.update_policy)
    lerobot_train.save_checkpoint = guard.wrap_save(lerobot_train.save_checkpoint)
    sys.argv = ["lerobot-train", *argv]
    lerobot_train.main()


if __name__ == "__main__":
    main(sys.argv[1:])
