"""A warm evaluator: one env pool and one loaded policy kept across evaluations (a study's checkpoints).

``evaluate_policy`` starts K env workers and loads the policy (LeRobot imported, the model built) for every
evaluation, and a study scores six or more checkpoints of every run. ``WarmEvaluator.evaluate(cfg)`` gives
the report ``evaluate_policy(cfg)`` gives (every field but ``seconds``), from

- one pool of worker processes, started once (again only when an evaluation needs more envs than it has).
  Each evaluation has its workers build fresh envs (``LockstepEnvs.renew``), as new workers build theirs, so
  its episodes do not see what earlier episodes left in a reset env (contacts, solver state), and the
  workers build them while the policy loads;
- one ``LoadedPolicy`` per config: a checkpoint with the same config.json (every checkpoint of a run, the
  runs of one preset and task) only has its weights and processors loaded into it.

One thread at a time; local envs only (with the Ray executor each evaluation starts cold). Close it (or use
it as a context manager): the workers live until then.
"""

from __future__ import annotations

import contextlib
import time
from pathlib import Path
from typing import Any

from demokit.evaluation.envpool import EnvSpec, LockstepEnvs
from demokit.evaluation.evaluate import evaluate_policy
from demokit.evaluation.rollout import ColdStart, EvalSpec, record_dirs


class WarmEvaluator:
    """``evaluate(cfg)`` -> the report of ``evaluate_policy(cfg)``, the envs and the policy kept warm."""

    def __init__(self) -> None:
        self.pool: LockstepEnvs | None = None
        self._policy: Any = None
        self._policy_key: tuple[str, str, str] | None = None
        self.counts = {"evaluations": 0, "pool_starts": 0, "policy_loads": 0, "weight_loads": 0}
        # the last evaluation's start-up (seconds): the policy loaded, the envs ready (from the evaluation's
        # start, their build overlapping the load)
        self.startup: dict[str, float] = {}
        self._envs_t0 = 0.0
        self._ran = False  # a policy was loaded (and ran) in this process

    def evaluate(self, cfg, on_episode=None) -> dict[str, Any]:
        """``evaluate_policy(cfg, on_episode)`` with this evaluator's envs and policy. A failed evaluation
        closes them (workers may be mid-episode); the next one starts afresh."""

        if cfg.executor.kind != "local":
            return evaluate_policy(cfg, on_episode)
        try:
            report = evaluate_policy(cfg, on_episode, start=self)
        except BaseException:
            self.close()
            raise
        self.counts["evaluations"] += 1
        return report

    @contextlib.contextmanager
    def envs(self, spec: EvalSpec, env_spec: EnvSpec, k: int):
        """The pool's first K workers with fresh envs of ``env_spec``; closed after the episodes (their
        recordings written before the evaluation merges them)."""
        self._envs_t0 = time.perf_counter()
        dirs = record_dirs(spec, k)
        if self.pool is not None and self.pool.k < k:
            self.pool.close()
            self.pool = None
        if self.pool is None:
            # forked only before this process ran a policy (a fork after torch's thread pools ran can hang)
            self.pool = LockstepEnvs(env_spec, k, dirs, fork=not self._ran)
            self.counts["pool_starts"] += 1
        else:
            self.pool.renew(env_spec, dirs)
        yield self.pool
        self.pool.drop(wait=spec.record_dir is not None)

    def policy(self, spec: EvalSpec):
        """``spec``'s checkpoint: its weights loaded into the policy of the last evaluation when their
        configs, device and precision agree, else loaded from scratch. Returns once the envs are ready too."""
        t0 = time.perf_counter()
        pretrained = Path(spec.pretrained)
        key = ((pretrained / "config.json").read_text(), spec.device, spec.precision)
        if key == self._policy_key and self._policy.load_weights(pretrained):
            self.counts["weight_loads"] += 1
        else:
            self._policy = self._policy_key = None
            self._policy, self._ran = ColdStart().policy(spec), True
            self._policy_key = key
            self.counts["policy_loads"] += 1
        loaded = time.perf_counter()
        if self.pool is not None:
            _ = self.pool.action_dim  # the envs' build, overlapping the load
        self.startup = {"policy_load": loaded - t0, "envs_ready": time.perf_counter() - self._envs_t0}
        return self._policy

    def close(self) -> None:
        pool, self.pool = self.pool, None
        self._policy = self._policy_key = None
        if pool is not None:
            pool.close()

    def __enter__(self) -> WarmEvaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
