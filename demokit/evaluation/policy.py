"""A trained LeRobot policy with its saved pre- and post-processors, driven one env step at a time."""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path

import numpy as np

from demokit.errors import BadInput, Unavailable


class LoadedPolicy:
    """``act(groups)`` -> one action (numpy), through LeRobot's own normalizer/unnormalizer pipelines."""

    def __init__(self, pretrained: Path, device: str = "cpu"):
        import torch
        from lerobot.configs.policies import PreTrainedConfig
        from lerobot.policies.factory import get_policy_class, make_pre_post_processors

        if device == "cuda" and not torch.cuda.is_available():
            raise Unavailable("--device cuda: torch finds no CUDA GPU on this machine; use --device cpu")
        try:
            cfg = PreTrainedConfig.from_pretrained(str(pretrained))
        except Exception as e:  # draccus/json errors of a foreign or broken config
            raise BadInput(f"{pretrained}: unreadable LeRobot policy config ({e})") from e
        cfg.device = device
        cfg.pretrained_path = Path(pretrained)
        self.config = cfg
        with contextlib.redirect_stdout(sys.stderr):  # LeRobot prints "Loading weights ..." on stdout
            self.policy = get_policy_class(cfg.type).from_pretrained(str(pretrained), config=cfg)
        self.policy.eval()
        self.preprocessor, self.postprocessor = make_pre_post_processors(
            policy_cfg=cfg,
            pretrained_path=str(pretrained),
            preprocessor_overrides={"device_processor": {"device": device}},
        )
        self.device = device
        self.action_dim = int(cfg.output_features["action"].shape[0])
        self.input_shapes = {k: tuple(v.shape) for k, v in cfg.input_features.items()}

    def reset(self) -> None:
        """Clear the observation and action queues (call at every episode start)."""
        self.policy.reset()

    def act(self, groups: dict[str, np.ndarray]) -> np.ndarray:
        import torch

        batch = {
            k: torch.as_tensor(np.asarray(v, dtype=np.float32)).reshape(1, -1) for k, v in groups.items()
        }
        batch = self.preprocessor(batch)
        with torch.inference_mode():
            action = self.policy.select_action(batch)
        action = self.postprocessor(action)
        return action.reshape(-1).to("cpu").numpy()
