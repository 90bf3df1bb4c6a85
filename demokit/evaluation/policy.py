"""A trained LeRobot policy with its saved pre- and post-processors, driven one step at a time for a batch of
episodes (one per env), each with its own seeded sampling noise."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np

from demokit.errors import BadInput, Unavailable


class LoadedPolicy:
    """``act(groups)`` -> one action (numpy), through LeRobot's own normalizer/unnormalizer pipelines."""

    def __init__(self, pretrained: Path, device: str = "cpu"):
        import torch
        from lerobot.configs.policies import PreTrainedConfig
        from lerobot.policies.factory import get_policy_class

        if device == "cuda" and not torch.cuda.is_available():
            raise Unavailable("`device` cuda: torch finds no CUDA GPU on this machine; use `device` cpu")
        try:
            cfg = PreTrainedConfig.from_pretrained(str(pretrained))
        except Exception as e:  # draccus/json errors of a foreign or broken config
            raise BadInput(f"{pretrained}: unreadable LeRobot policy config ({e})") from e
        cfg.device = device
        cfg.pretrained_path = Path(pretrained)
        self.config, self.device = cfg, device
        with _checkpoint_errors(pretrained):
            with contextlib.redirect_stdout(io.StringIO()):  # LeRobot prints "Loading weights from ..."
                self.policy = get_policy_class(cfg.type).from_pretrained(str(pretrained), config=cfg)
            self._load_processors(pretrained)
        self.policy.eval()
        _check_finite_weights(self.policy, pretrained)
        self.action_dim = int(cfg.output_features["action"].shape[0])
        self.input_shapes = {k: tuple(v.shape) for k, v in cfg.input_features.items()}
        self.own_action_steps = cfg.n_action_steps  # what use_action_steps(None) goes back to

        self.sampler: SeededSampler | None = None
        self.dtype = torch.float32

    def _load_processors(self, pretrained: Path) -> None:
        from lerobot.policies.factory import make_pre_post_processors

        self.preprocessor, self.postprocessor = make_pre_post_processors(
            policy_cfg=self.config,
            pretrained_path=str(pretrained),
            preprocessor_overrides={"device_processor": {"device": self.device}},
        )

    def load_weights(self, pretrained: Path) -> bool:
        """Another checkpoint of the same config (config.json alike) in place: its weights copied into this
        model (cast to its precision, as ``use_precision`` casts them) and its processors (normalization
        stats) loaded, so the policy computes what a new ``LoadedPolicy`` of it would, without building one.
        False (this policy unusable) when the weights do not name exactly this model's tensors: LeRobot's
        loader would keep a new model's random init for the missing ones."""
        from safetensors.torch import load_model

        self.config.pretrained_path = Path(pretrained)
        self.sampler = None
        with _checkpoint_errors(pretrained):
            weights = str(pretrained / "model.safetensors")
            missing, unexpected = load_model(self.policy, weights, strict=False, device=self.device)
            if missing or unexpected:
                return False
            self._load_processors(pretrained)
        _check_finite_weights(self.policy, pretrained)
        return True

    def use_precision(self, precision: str) -> None:
        """Compute the policy in ``precision`` ("float32" or "float64"); actions are float32 either way.
        float64 makes each row's actions independent of the batch size in practice: CPU GEMM and
        convolution kernels sum in a batch-size-dependent order, which in float32 changes the last bits,
        while in float64 those differences (~1e-15) vanish when the actions are rounded to float32. (What
        remains across K comes from the simulator: a reset env still carries some state of its earlier
        episodes.)"""
        import torch

        if precision not in PRECISIONS:
            raise BadInput(f"precision {precision!r}: choose one of {', '.join(PRECISIONS)}")
        self.dtype = getattr(torch, precision)
        self.policy.to(self.dtype)
        if self.dtype != torch.float32 and self.config.type == "diffusion":
            # LeRobot's sinusoidal step embedding always returns float32
            embed = self.policy.diffusion.unet.diffusion_step_encoder[0]
            embed.register_forward_hook(lambda _m, _i, out: out.to(self.dtype))

    def use_sampler(self, sampler: str, steps: int | None) -> None:
        """Sample action chunks with ``sampler`` ("ddim" or "ddpm") in ``steps`` denoising steps, each
        episode's noise drawn from its own generator (diffusion policies only)."""
        import torch

        trace = TRACE_UNET and self.dtype == torch.float32 and self.device == "cpu"
        self.sampler = SeededSampler(self.policy.diffusion, sampler, steps, trace)

    def use_action_steps(self, steps: int | None) -> None:
        """Execute ``steps`` actions of each predicted chunk before predicting the next (None: the policy's
        own ``n_action_steps``); a diffusion chunk holds ``horizon - n_obs_steps + 1`` usable actions."""
        cfg = self.config
        if steps is None:
            cfg.n_action_steps = self.own_action_steps
            self.policy.reset()
            return
        usable = cfg.horizon - cfg.n_obs_steps + 1 if cfg.type == "diffusion" else cfg.n_action_steps
        if not 1 <= steps <= usable:
            raise BadInput(
                f"`action_steps` {steps}: must be between 1 and the {usable} actions a chunk holds"
            )
        cfg.n_action_steps = int(steps)
        self.policy.reset()  # the action queue's length follows n_action_steps

    def reset(self, seeds: list[int] | None = None) -> None:
        """Clear the observation and action queues (call at every episode start); ``seeds`` reseed each
        episode's sampling noise."""
        self.policy.reset()
        if self.sampler is not None and seeds is not None:
            self.sampler.seed(seeds)

    def state(self) -> tuple:
        """The rollout state of the episodes in flight (observation/action queues, noise generators), to run
        two groups of episodes in turn with one policy (``set_state``)."""
        return (self.policy._queues, self.sampler.generators if self.sampler else None)

    def set_state(self, state: tuple) -> None:
        self.policy._queues = state[0]
        if self.sampler is not None:
            self.sampler.generators = state[1]

    def act(self, groups: dict[str, np.ndarray]) -> np.ndarray:
        """{group: (B, size)} observations of B episodes -> (B, action_dim) actions."""
        import torch

        batch = {k: torch.as_tensor(np.asarray(v, dtype=np.float32)) for k, v in groups.items()}
        batch = self.preprocessor(batch)
        batch = {
            k: v.to(self.dtype) if torch.is_tensor(v) and v.is_floating_point() else v
            for k, v in batch.items()
        }
        with torch.inference_mode():
            action = self.policy.select_action(batch).to(torch.float32)
        action = self.postprocessor(action)
        return action.to("cpu").numpy().reshape(len(next(iter(groups.values()))), -1)


SAMPLERS = ("ddim", "ddpm")
# The U-Net traced (torch.jit.trace: the same aten ops, without the Python of its ~200 module calls) computes
# what the eager one does bit for bit (checked at batch sizes 1-8 over 200 calls, and per seed in
# tests/evaluation/test_eval.py) in about 80% of its CPU time (cpu-preset widths, one thread, batch 4: 10 vs.
# 13 ms; measured on a loaded 2-core machine, indicative). float32 on CPU only: float64 goes through a hook.
TRACE_UNET = True
PRECISIONS = ("float32", "float64")


@contextlib.contextmanager
def _checkpoint_errors(pretrained: Path):
    """Errors of a truncated or garbled checkpoint (safetensors, torch, JSON) as one BadInput line."""
    try:
        yield
    except Exception as e:
        if not _is_checkpoint_error(e):
            raise
        raise BadInput(
            f"{pretrained}: unreadable checkpoint weights or processors ({type(e).__name__}: {e})"
        ) from e


def _is_checkpoint_error(e: Exception) -> bool:
    """Errors that mean the files are broken, not that demokit has a bug."""
    names = {"SafetensorError", "HeaderTooLarge", "HeaderTooSmall", "InvalidHeaderDeserialization"}
    return (
        isinstance(e, OSError | ValueError | KeyError | RuntimeError | EOFError) or type(e).__name__ in names
    )


def _check_finite_weights(policy, pretrained: Path) -> None:
    import torch

    for name, t in policy.state_dict().items():
        if t.is_floating_point() and not torch.isfinite(t).all():
            raise BadInput(f"{pretrained}: the checkpoint's {name} holds NaN or Inf")


class SeededSampler:
    """Replaces a LeRobot ``DiffusionModel``'s ``conditional_sample``: the same denoising loop, with one
    ``torch.Generator`` per batch row (seeded from that episode's evaluation seed), so an episode's actions
    do not depend on which env ran it or how many ran together. ``ddim`` builds diffusers' DDIM scheduler on
    the model's own noise schedule (a DDPM-trained model admits it; eta 0: no noise between steps); ``ddpm``
    keeps the model's DDPM scheduler, strided when ``steps`` is below its training timesteps."""

    def __init__(self, model, sampler: str, steps: int | None, trace: bool = False):
        from diffusers import DDIMScheduler

        if sampler not in SAMPLERS:
            raise BadInput(f"sampler {sampler!r}: choose one of {', '.join(SAMPLERS)}")
        base = model.noise_scheduler
        # "trailing" spacing: the first of few DDIM steps starts at the last training timestep (pure noise);
        # diffusers' default "leading" starts 100 // S - 1 steps short of it
        ddim = (
            DDIMScheduler.from_config(base.config, timestep_spacing="trailing") if sampler == "ddim" else None
        )
        self.scheduler = ddim or base
        self.steps = int(steps or model.num_inference_steps)
        if not 1 <= self.steps <= base.config.num_train_timesteps:
            raise BadInput(
                f"inference_steps {self.steps}: must be between 1 and the model's "
                f"{base.config.num_train_timesteps} training timesteps"
            )
        self.model = model
        self.generators: list = []
        self.trace, self.traced = trace, None  # the U-Net traced on the first call (``trace``)
        model.conditional_sample = self.sample

    def seed(self, seeds: list[int]) -> None:
        import torch

        self.generators = [torch.Generator().manual_seed(int(s)) for s in seeds]

    def sample(self, batch_size: int, global_cond=None, generator=None, noise=None):
        import torch

        if len(self.generators) != batch_size:
            raise RuntimeError(f"{len(self.generators)} episode seeds for a batch of {batch_size}")
        cfg, unet = self.model.config, self.model.unet
        shape = (1, cfg.horizon, cfg.action_feature.shape[0])
        sample = torch.cat([torch.randn(shape, generator=g) for g in self.generators])  # float32 noise
        dtype = global_cond.dtype if global_cond is not None else torch.float32
        sample = sample.to(global_cond.device if global_cond is not None else "cpu", dtype)
        self.scheduler.set_timesteps(self.steps)
        for t in self.scheduler.timesteps:
            ts = torch.full((batch_size,), int(t), dtype=torch.long, device=sample.device)
            out = self._denoise(unet, sample, ts, global_cond)
            sample = self.scheduler.step(out, t, sample, generator=self.generators).prev_sample
        return sample

    def _denoise(self, unet, sample, ts, global_cond):
        """One U-Net call, through its trace when ``trace`` (made on the first call, with these inputs)."""
        if not self.trace or global_cond is None:
            return unet(sample, ts, global_cond=global_cond)
        if self.traced is None:
            import warnings

            import torch

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # TracerWarnings of LeRobot's shape arithmetic
                self.traced = torch.jit.trace(unet, (sample, ts, global_cond), check_trace=False)
        return self.traced(sample, ts, global_cond)
