"""The environments PPO experts train and act in: ManiSkill ``state`` observations padded by a tail Layout.

A PPO expert sees the task's flat state placed into the union layout of the tasks it may transfer between
(``demokit.layout`` with ``align="tail"``: each task's vector followed by zeros, the reference work's
zero-padding), so a checkpoint trained on one task loads on another. Training uses the normalized dense
reward and ignores terminations (episodes run to the step limit; staying at the goal earns the maximal
reward), CPU simulation with one env per subprocess, or ManiSkill's batched GPU simulation where CUDA exists.
"""

from __future__ import annotations

import contextlib
import functools
import os
from typing import Any

import gymnasium as gym
import numpy as np

from demokit.children import die_with_parent
from demokit.errors import BadInput, Unavailable
from demokit.layout import Layout
from demokit.pool import single_thread_worker
from demokit.sim import make_env, quiet_imports

REWARD_MODE = "normalized_dense"
DEFAULT_CONTROL_MODE = "pd_joint_delta_pos"  # 2.5x cheaper CPU steps than ee-delta IK; learns PushCube faster
SIM_BACKENDS = ("physx_cpu", "physx_cuda")


def pad_index(layout: Layout, env_id: str) -> np.ndarray:
    """For each dim of ``env_id``'s flat state, its index in the layout's padded vector."""
    size = layout.tasks[env_id].size
    marked = layout.pack_vector(env_id, np.arange(1, size + 1, dtype=np.float64)[None])[0]
    dst = np.zeros(size, dtype=np.int64)
    for pos in np.flatnonzero(marked):
        dst[int(round(marked[pos])) - 1] = pos
    return dst


def padded_size(layout: Layout) -> int:
    return int(sum(layout.sizes.values()))


class PadObservation(gym.ObservationWrapper):
    """Places the env's flat state obs (numpy or torch, single or batched) into the padded layout vector."""

    def __init__(self, env: gym.Env, layout: Layout, env_id: str):
        super().__init__(env)
        self.index = pad_index(layout, env_id)
        self.size = padded_size(layout)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (self.size,), np.float32)
        # ManiSkill's batched envs (and their SB3 wrapper) read these attributes directly.
        for name in ("num_envs", "single_action_space"):
            if hasattr(env, name) or hasattr(env.unwrapped, name):
                setattr(self, name, getattr(env.unwrapped, name))
        self.single_observation_space = self.observation_space

    def observation(self, obs: Any) -> Any:
        if type(obs).__module__.startswith("torch"):  # batched torch obs (GPU sim)
            import torch

            out = torch.zeros((*obs.shape[:-1], self.size), dtype=torch.float32, device=obs.device)
            out[..., torch.as_tensor(self.index, device=obs.device)] = obs.float()
            return out
        obs = np.asarray(obs, dtype=np.float32)
        out = np.zeros((*obs.shape[:-1], self.size), dtype=np.float32)
        out[..., self.index] = obs
        return out


class IgnoreTerminations(gym.Wrapper):
    """Batched (GPU) envs: episodes end only at the step limit, as CPUGymWrapper(ignore_terminations) does."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        for name in ("num_envs", "single_observation_space", "single_action_space"):
            if hasattr(env, name):
                setattr(self, name, getattr(env, name))

    def step(self, action):
        obs, rew, terminated, truncated, info = self.env.step(action)
        return obs, rew, terminated & False, truncated, info


def make_cpu_env(
    env_id: str,
    layout: Layout,
    control_mode: str = DEFAULT_CONTROL_MODE,
    max_episode_steps: int | None = None,
    monitor: bool = False,
) -> gym.Env:
    """One CPU env (numpy API) with padded state obs and the training reward, running to the step limit."""
    from mani_skill.utils.wrappers.gymnasium import CPUGymWrapper

    quiet_imports()
    import logging

    import mani_skill  # noqa: F401  (its import sets the logger level; quiet it afterwards)

    logging.getLogger("mani_skill").setLevel(logging.ERROR)
    env = make_env(
        env_id,
        obs_mode="state",
        control_mode=control_mode,
        max_episode_steps=max_episode_steps,
        reward_mode=REWARD_MODE,
        # Without it, ManiSkill draws the start of every auto-reset episode (reset without a seed) from the
        # process's global torch RNG, which SB3 seeds only in the main process: the same --seed trained
        # different experts with SubprocVecEnv workers. With it, each episode seed comes from the env's own
        # RNG, fixed by SB3's seeded first reset.
        enhanced_determinism=True,
    )
    # Training reads episode statistics from SB3's Monitor; evaluation from ManiSkill's own metrics.
    env = CPUGymWrapper(env, ignore_terminations=True, record_metrics=not monitor)
    env = PadObservation(env, layout, env_id)
    if monitor:
        from stable_baselines3.common.monitor import Monitor

        env = Monitor(env)
    return env


def _worker_env(
    env_id: str,
    layout_dict: dict,
    control_mode: str,
    max_episode_steps: int | None,
    parent: int | None = None,
) -> gym.Env:
    """Subprocess env factory: one torch/BLAS thread per worker (module level, so it pickles); a worker
    ends with the process that started it (``parent``)."""

    if parent is not None and parent != os.getpid():  # DummyVecEnv builds it in this process
        die_with_parent(parent)
    single_thread_worker()
    return make_cpu_env(env_id, Layout.from_dict(layout_dict), control_mode, max_episode_steps, monitor=True)


def check_sim_backend(sim_backend: str) -> None:
    if sim_backend not in SIM_BACKENDS:
        raise BadInput(f"`sim_backend`: unknown backend {sim_backend!r} (choose {', '.join(SIM_BACKENDS)})")
    if sim_backend == "physx_cuda":
        import torch

        if not torch.cuda.is_available():
            raise Unavailable(
                "`sim_backend` physx_cuda needs a CUDA GPU and this machine has none; use physx_cpu"
            )


def make_train_vec_env(
    env_id: str,
    layout: Layout,
    control_mode: str,
    n_envs: int,
    sim_backend: str = "physx_cpu",
    max_episode_steps: int | None = None,
):
    """The SB3 VecEnv PPO trains on: SubprocVecEnv of CPU envs, or ManiSkill's SB3 wrapper on physx_cuda."""
    check_sim_backend(sim_backend)
    if sim_backend == "physx_cuda":
        from mani_skill.vector.wrappers.sb3 import ManiSkillSB3VectorEnv

        env = make_env(
            env_id,
            obs_mode="state",
            control_mode=control_mode,
            sim_backend="physx_cuda",
            max_episode_steps=max_episode_steps,
            reward_mode=REWARD_MODE,
            num_envs=n_envs,
        )
        return ManiSkillSB3VectorEnv(PadObservation(IgnoreTerminations(env), layout, env_id))
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    fn = functools.partial(
        _worker_env, env_id, layout.to_dict(), control_mode, max_episode_steps, os.getpid()
    )
    if n_envs == 1:
        return DummyVecEnv([fn])
    with _quiet_env():
        return SubprocVecEnv([fn] * n_envs, start_method="spawn")


@contextlib.contextmanager
def _quiet_env():
    """Workers inherit the environment: keep them on one thread and without a display."""
    saved = {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "SAPIEN_NO_DISPLAY")}
    os.environ.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", SAPIEN_NO_DISPLAY="1")
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
