"""Rollouts of a policy in ManiSkill: K envs in lockstep worker processes, one batched policy call per step.

Like ManiSkill's baselines, an episode runs for ``max_steps`` steps whatever happens (terminations are not
acted on); ``success_once`` = success at any step, ``success_at_end`` = success at the last step. Seeds are
taken K at a time: env i runs seeds i, K+i, 2K+i, ... Each episode's sampling noise comes from its own seed,
so its result does not depend on K or on which env ran it, up to the last bits of batched CPU kernels in
float32 (which a rollout can amplify; ``precision="float64"`` removes them) and up to what a reset env
carries over from its earlier episodes.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from demokit.errors import BadInput
from demokit.evaluation.envpool import EnvSpec, LockstepEnvs
from demokit.evaluation.observation import ObservationBuilder
from demokit.evaluation.policy import LoadedPolicy
from demokit.evaluation.ray_envs import RayLockstepEnvs
from demokit.execution import LOCAL, ExecutorSpec
from demokit.layout import Layout

EpisodeResult = dict[str, Any]


@dataclasses.dataclass
class EvalSpec:
    """Everything a rollout needs."""

    pretrained: str
    layout: dict[str, Any]
    env_id: str
    control_mode: str
    max_steps: int
    envs: int = 1
    sampler: str = "ddpm"
    inference_steps: int | None = None
    action_steps: int | None = None  # actions executed per predicted chunk (None: the policy's own)
    precision: str = "float32"  # float64: per-seed results independent of K (see LoadedPolicy.use_precision)
    device: str = "cpu"
    record_dir: str | None = None  # per-env folders record_dir/chunk-<i> (ManiSkill RecordEpisode)
    video: bool = False
    keep_arrays: bool = False  # per-step arrays in the results (for Rerun)
    executor: ExecutorSpec = LOCAL  # where the K envs run: local worker processes or Ray actors


def open_envs(spec: EvalSpec, env_spec: EnvSpec, k: int):
    """The K lockstep envs: worker processes of this machine, or Ray actors (``ray_envs``)."""
    if spec.executor.kind == "ray":
        return RayLockstepEnvs(env_spec, k, record_dirs(spec, k), spec.executor)
    return LockstepEnvs(env_spec, k, record_dirs(spec, k))


def record_dirs(spec: EvalSpec, k: int) -> list[str | None]:
    return [str(Path(spec.record_dir) / f"chunk-{i}") if spec.record_dir else None for i in range(k)]


class ColdStart:
    """Where an evaluation gets its envs and its policy: new worker processes and a policy loaded from
    scratch, both gone afterwards (``warm.WarmEvaluator`` keeps them)."""

    def envs(self, spec: EvalSpec, env_spec: EnvSpec, k: int):
        """A context manager giving K lockstep envs for this evaluation's episodes."""
        return open_envs(spec, env_spec, k)

    def policy(self, spec: EvalSpec):
        """``spec``'s checkpoint loaded, in its precision (the rest is set by ``run_episodes``)."""

        policy = LoadedPolicy(Path(spec.pretrained), spec.device)
        policy.use_precision(spec.precision)
        return policy


def run_episodes(
    spec: EvalSpec,
    seeds: list[int],
    on_episode: Callable[[EpisodeResult], None] | None = None,
    start: Any = None,
) -> list[EpisodeResult]:
    """One episode per seed, K at a time; results in seed order. The envs are started (forked where safe)
    before the policy is loaded (and built while it loads), and the policy runs with one torch thread beside
    them. ``start``: where the envs and the policy come from (default: started afresh)."""
    import torch

    start = start or ColdStart()
    k = max(1, min(spec.envs, len(seeds)))
    env_spec = EnvSpec(
        spec.env_id, spec.control_mode, spec.max_steps, video=spec.video,
        source_desc=f"rollouts of {spec.pretrained} (demokit eval)",
    )  # fmt: skip
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # measured: the policy and K simulators share 2 cores; more threads contend
    try:
        with start.envs(spec, env_spec, k) as envs:
            policy = start.policy(spec)
            builder = _configure(policy, spec, envs.action_dim)
            results: list[EpisodeResult] = []
            for b in range(0, len(seeds), k):
                for r in _batch(envs, policy, builder, [int(s) for s in seeds[b : b + k]], spec):
                    results.append(r)
                    if on_episode is not None:
                        on_episode(r)
    finally:
        torch.set_num_threads(threads)
    return results


def _configure(policy, spec: EvalSpec, env_action_dim: int):
    """``policy`` set to ``spec``'s action steps and sampler; the observation builder of its layout."""

    policy.use_action_steps(spec.action_steps)
    if policy.action_dim < env_action_dim:
        raise BadInput(
            f"the policy outputs {policy.action_dim}-d actions but {spec.env_id} in {spec.control_mode} "
            f"takes {env_action_dim}-d actions"
        )
    if policy.config.type == "diffusion":
        policy.use_sampler(spec.sampler, spec.inference_steps)
    return ObservationBuilder(Layout.from_dict(spec.layout), spec.env_id, policy.input_shapes)


def _batch(envs: Any, policy, builder, seeds: list[int], spec: EvalSpec) -> list[EpisodeResult]:
    """Run len(seeds) episodes side by side for spec.max_steps steps, in two groups taking turns: while one
    group's envs step, the policy computes the other group's actions (the simulators and the policy overlap
    on two cores instead of waiting for each other)."""
    n, steps, act_dim = len(seeds), spec.max_steps, envs.action_dim
    groups = [(0, (n + 1) // 2), ((n + 1) // 2, n)] if n > 1 else [(0, n)]
    states = []
    for lo, hi in groups:
        policy.reset(seeds[lo:hi])
        states.append(policy.state())
    obs = envs.reset(seeds)
    success = np.zeros((steps, n), dtype=bool)
    rewards = np.zeros((steps, n), dtype=np.float32)
    actions = np.zeros((steps, n, act_dim), dtype=np.float32)
    for t in range(steps + 1):
        for (lo, hi), state in zip(groups, states, strict=True):
            if t > 0:
                r = envs.receive(lo, hi)
                obs[lo:hi], rewards[t - 1, lo:hi], success[t - 1, lo:hi] = r.obs, r.reward, r.success
            if t == steps:
                continue
            policy.set_state(state)
            actions[t, lo:hi] = policy.act(builder.build(obs[lo:hi]))[:, :act_dim]
            _check_finite(actions[t, lo:hi], seeds[lo:hi], t, spec)
            envs.send_actions(lo, hi, actions[t, lo:hi])
    return [
        _result(seed, success[:, i], rewards[:, i], actions[:, i], spec.keep_arrays)
        for i, seed in enumerate(seeds)
    ]


def _check_finite(actions: np.ndarray, seeds: list[int], t: int, spec: EvalSpec) -> None:
    if not np.isfinite(actions).all():
        seed = seeds[int(np.argwhere(~np.isfinite(actions))[0][0])]
        raise BadInput(
            f"{spec.pretrained}: the policy produced non-finite actions (NaN/Inf) at step {t} of seed {seed}: "
            "its weights or normalization stats are broken"
        )


def _result(seed: int, success, rewards, actions, keep: bool) -> EpisodeResult:
    steps = len(success)
    first = int(np.argmax(success)) + 1 if success.any() else None
    out: EpisodeResult = {
        "seed": seed,
        "success_once": bool(success.any()),
        "success_at_end": bool(success[-1]),
        "first_success_step": first,
        "episode_length": first if first is not None else steps,
        "steps": steps,
        "return": float(rewards.sum()),
    }
    if keep:
        out["arrays"] = {"action": actions.copy(), "reward": rewards.copy(), "success": success.copy()}
    return out
