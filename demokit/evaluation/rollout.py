"""Rollouts of a policy in a ManiSkill env: one worker runs a chunk of seeds in one env.

Like ManiSkill's baselines, an episode runs for ``max_steps`` steps whatever happens (terminations are not
acted on); ``success_once`` = success at any step, ``success_at_end`` = success at the last step.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from demokit.errors import BadInput
from demokit.layout import Layout


@dataclasses.dataclass
class EvalSpec:
    """Everything a worker needs (picklable)."""

    pretrained: str
    layout: dict[str, Any]
    env_id: str
    control_mode: str
    max_steps: int
    device: str = "cpu"
    record_dir: str | None = None
    video: bool = False
    keep_arrays: bool = False  # per-step arrays in the results (for Rerun)


def _flag(info: dict[str, Any], key: str) -> bool:
    v = info.get(key, False)
    return bool(v.reshape(-1)[0]) if hasattr(v, "reshape") else bool(v)


def run_chunk(
    spec: EvalSpec, seeds: list[int], on_episode: Callable[[dict[str, Any]], None] | None = None
) -> list[dict[str, Any]]:
    """Run one episode per seed in one env (optionally recorded with ManiSkill's RecordEpisode), with one
    torch thread (the simulator and a small policy step in lockstep; more threads only contend)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # measured: a small policy in the loop runs ~70x faster than with 2 threads here
    try:
        return _run_chunk(spec, seeds, on_episode)
    finally:
        torch.set_num_threads(threads)


def _run_chunk(
    spec: EvalSpec, seeds: list[int], on_episode: Callable[[dict[str, Any]], None] | None
) -> list[dict[str, Any]]:
    from demokit.evaluation.observation import ObservationBuilder
    from demokit.evaluation.policy import LoadedPolicy
    from demokit.sim import make_env

    policy = LoadedPolicy(Path(spec.pretrained), spec.device)
    builder = ObservationBuilder(Layout.from_dict(spec.layout), spec.env_id, policy.input_shapes)
    env = make_env(
        spec.env_id,
        obs_mode="state",
        control_mode=spec.control_mode,
        max_episode_steps=spec.max_steps,
        render_mode="rgb_array" if spec.video else None,
    )
    try:
        act_dim = int(env.action_space.shape[-1])
        if policy.action_dim < act_dim:
            raise BadInput(
                f"the policy outputs {policy.action_dim}-d actions but {spec.env_id} in {spec.control_mode} "
                f"takes {act_dim}-d actions"
            )
        if spec.record_dir is not None:
            from mani_skill.utils.wrappers.record import RecordEpisode

            env = RecordEpisode(
                env,
                output_dir=spec.record_dir,
                trajectory_name="trajectory",
                save_video=spec.video,
                save_on_reset=True,
                record_reward=True,
                record_env_state=True,
                video_fps=int(env.unwrapped.control_freq),
                source_type="policy",
                source_desc=f"rollouts of {spec.pretrained} (demokit eval)",
            )
        results = []
        for seed in seeds:
            r = _episode(env, policy, builder, int(seed), spec.max_steps, act_dim, spec.keep_arrays)
            results.append(r)
            if on_episode is not None:
                on_episode(r)
    finally:
        env.close()  # RecordEpisode writes the last episode here
    return results


def _episode(env, policy, builder, seed: int, max_steps: int, act_dim: int, keep: bool) -> dict[str, Any]:
    import torch

    torch.manual_seed(seed)  # diffusion sampling noise: the same episode whatever the worker or order
    policy.reset()
    obs, _ = env.reset(seed=seed)
    success = np.zeros(max_steps, dtype=bool)
    rewards = np.zeros(max_steps, dtype=np.float32)
    actions = np.zeros((max_steps, act_dim), dtype=np.float32)
    for t in range(max_steps):
        a = policy.act(builder.build_one(obs))[:act_dim]
        actions[t] = a
        obs, reward, _, _, info = env.step(a)
        rewards[t] = float(np.asarray(reward.cpu() if hasattr(reward, "cpu") else reward).reshape(-1)[0])
        success[t] = _flag(info, "success")
    first = int(np.argmax(success)) + 1 if success.any() else None
    out: dict[str, Any] = {
        "seed": seed,
        "success_once": bool(success.any()),
        "success_at_end": bool(success[-1]),
        "first_success_step": first,
        "episode_length": first if first is not None else max_steps,
        "steps": max_steps,
        "return": float(rewards.sum()),
    }
    if keep:
        out["arrays"] = {"action": actions, "reward": rewards, "success": success}
    return out


def chunk_task(args: tuple[EvalSpec, list[int]]) -> list[dict[str, Any]]:
    """Pool task: one chunk of seeds (module-level, picklable)."""
    spec, seeds = args
    return run_chunk(spec, seeds)
