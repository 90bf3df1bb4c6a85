"""The child process of ``demokit train``: LeRobot's own trainer (``lerobot.scripts.lerobot_train``), with two
things LeRobot 0.4.4 lacks kept around it, not inside it:

- an exponential moving average of the weights (Diffusion Policy's: diffusers' ``EMAModel``, warm-up power
  0.75), updated after every optimizer step; every checkpoint LeRobot saves holds the EMA weights;
- a guard on each step's loss and gradient norm: a NaN or Inf stops training with exit code 3 and one line
  ``demokit: non-finite loss ... at step N`` (LeRobot itself trains on and saves NaN weights);
- a memo of ``LeRobotDataset.__getitem__`` for datasets without cameras: an item (a frame with its
  observation and action windows) is the same every epoch, and LeRobot's per-item Arrow queries cost as much
  as the gradient step itself on a CPU (measured: 0.19 s of 0.35 s per batch of 64).

Run as ``python -m demokit.training.lerobot_entry <lerobot-train options>``; the EMA is set by the environment
variable ``DEMOKIT_EMA_POWER`` (``0`` turns it off) and torch's threads by ``DEMOKIT_TORCH_THREADS``.
"""

from __future__ import annotations

import math
import os
import sys

NONFINITE_EXIT = 3
NONFINITE_MARK = "demokit: non-finite"
EMA_MAX_DECAY = 0.9999


class TrainingGuard:
    """Wraps LeRobot's ``update_policy`` and ``save_checkpoint``: EMA updates, the finiteness check, and
    checkpoints written with the averaged weights (the raw ones are restored right after)."""

    def __init__(self, ema_power: float):
        self.ema_power = ema_power
        self.ema = None
        self.step = 0

    def wrap_update(self, update_policy):
        def update(train_metrics, policy, *args, **kwargs):
            train_metrics, out = update_policy(train_metrics, policy, *args, **kwargs)
            self.step += 1
            loss, grad = train_metrics.loss.val, train_metrics.grad_norm.val
            if not (math.isfinite(loss) and math.isfinite(grad)):
                print(f"{NONFINITE_MARK} loss {loss} / gradient norm {grad} at step {self.step}", flush=True)
                os._exit(NONFINITE_EXIT)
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


def memoize_items(dataset_cls) -> None:
    """Keep each item of a camera-free, transform-free dataset after its first read (same values)."""
    read = dataset_cls.__getitem__

    def getitem(self, idx):
        if self.meta.camera_keys or self.image_transforms is not None:
            return read(self, idx)
        memo = self.__dict__.setdefault("_demokit_items", {})
        key = int(idx)
        if key not in memo:
            memo[key] = read(self, key)
        return memo[key]

    dataset_cls.__getitem__ = getitem


def main(argv: list[str]) -> None:
    from demokit.children import adopt

    adopt()  # this trainer dies with the demokit process that started it
    import torch

    torch.set_num_threads(max(1, int(os.environ.get("DEMOKIT_TORCH_THREADS", "1"))))
    import lerobot.scripts.lerobot_train as lerobot_train
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    memoize_items(LeRobotDataset)

    guard = TrainingGuard(float(os.environ.get("DEMOKIT_EMA_POWER", "0")))
    lerobot_train.update_policy = guard.wrap_update(lerobot_train.update_policy)
    lerobot_train.save_checkpoint = guard.wrap_save(lerobot_train.save_checkpoint)
    sys.argv = ["lerobot-train", *argv]
    lerobot_train.main()


if __name__ == "__main__":
    main(sys.argv[1:])
