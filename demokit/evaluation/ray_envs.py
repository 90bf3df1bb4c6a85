"""The K lockstep envs of an evaluation as Ray actors (``--executor ray``): the same interface as
``envpool.LockstepEnvs``, so ``rollout`` keeps the batched policy call in the driver and the two groups
taking turns. Each actor builds one env (one torch thread) and steps it on request; RecordEpisode writes its
recordings where the driver asked, on storage every node sees."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from demokit.evaluation.envpool import EnvSpec, StepResult, flat_array, info_flag, make_spec_env
from demokit.execution import ExecutorSpec, executor_for
from demokit.pool import single_thread_worker


class EnvServer:
    """One env in a Ray actor: ``reset(seed)`` -> obs, ``step(action)`` -> (obs, reward, success)."""

    def __init__(self, spec: EnvSpec) -> None:

        single_thread_worker()
        self.env = make_spec_env(spec)

    def action_dim(self) -> int:
        return int(self.env.action_space.shape[-1])

    def reset(self, seed: int) -> np.ndarray:
        obs, _ = self.env.reset(seed=int(seed))
        return flat_array(obs)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool]:
        obs, reward, _, _, info = self.env.step(action)
        return flat_array(obs), float(flat_array(reward)[0]), info_flag(info, "success")

    def close(self) -> None:
        self.env.close()  # RecordEpisode writes its last episode here


class RayLockstepEnvs:
    """``reset(seeds)``, ``send_actions``/``receive`` and ``step`` over the first ``len(seeds)`` of K actors."""

    def __init__(self, spec: EnvSpec, k: int, record_dirs: list[str | None], executor: ExecutorSpec):
        specs = [(dataclasses.replace(spec, record_dir=d),) for d in (record_dirs or [None] * k)]
        self.k, self.active = k, 0
        self.group: Any = executor_for(executor).actors(EnvServer, specs)  # type: ignore[attr-defined]
        self._pending: dict[tuple[int, int], list[Any]] = {}
        try:
            self.action_dim = int(self._all("action_dim")[0])
        except BaseException:
            self.group.close()
            raise

    def _all(self, method: str, *per_env: list[Any]) -> list[Any]:
        n = len(per_env[0]) if per_env else self.k
        return self.group.get([self.group.submit(i, method, *(a[i] for a in per_env)) for i in range(n)])

    def reset(self, seeds: list[int]) -> np.ndarray:
        self.active = len(seeds)
        return np.stack(self._all("reset", [int(s) for s in seeds]))

    def step(self, actions: np.ndarray) -> StepResult:
        self.send_actions(0, self.active, actions)
        return self.receive(0, self.active)

    def send_actions(self, lo: int, hi: int, actions: np.ndarray) -> None:
        refs = [
            self.group.submit(i, "step", np.asarray(a, dtype=np.float32))
            for i, a in zip(range(lo, hi), actions, strict=True)
        ]
        self._pending[(lo, hi)] = refs

    def receive(self, lo: int, hi: int) -> StepResult:
        out = self.group.get(self._pending.pop((lo, hi)))
        return StepResult(
            obs=np.stack([o for o, _, _ in out]),
            reward=np.array([r for _, r, _ in out], dtype=np.float32),
            success=np.array([s for _, _, s in out], dtype=bool),
        )

    def close(self) -> None:
        if self.group.handles:
            try:
                self._all("close")
            finally:
                self.group.close()

    def __enter__(self) -> RayLockstepEnvs:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
