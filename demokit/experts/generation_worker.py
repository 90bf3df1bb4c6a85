"""The generation worker: one env and one expert per process, recording attempts into scratch files.

``init_worker`` builds the process's env and expert once (in this process for workers=1). A block of
(attempt index, seed) pairs runs from a freshly built scene (``iter_block``); each attempt is recorded by a
fresh ManiSkill ``RecordEpisode`` into a scratch file of its own (``run_attempt``), which the main process
copies into the output. An episode fails on the time limit, on the env's own failure flag, on an
``ExpertFailure`` or on a simulator error; any other exception is a bug and stops the run.
"""

from __future__ import annotations

import dataclasses
import gc
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from demokit.experts.base import Expert, ExpertFailure, make_expert, state_obs
from demokit.sim import make_env, quiet_imports

SIM_BACKEND = "physx_cpu"


@dataclasses.dataclass(frozen=True)
class WorkerConfig:
    """Everything a worker needs to run attempts (picklable)."""

    env_id: str
    expert: str
    control_mode: str
    obs_mode: str
    max_episode_steps: int
    scratch: str
    source_type: str


@dataclasses.dataclass(frozen=True)
class LoggedAttempt:
    """One attempt as the manifest's ``attempt_log`` records it."""

    seed: int
    success: bool
    steps: int
    reason: str | None

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LoggedAttempt:
        return cls(int(d["seed"]), bool(d["success"]), int(d["steps"]), d["reason"])

    def to_dict(self) -> dict[str, Any]:
        return {"seed": self.seed, "success": self.success, "steps": self.steps, "reason": self.reason}


@dataclasses.dataclass
class Attempt:
    """The outcome of one seed."""

    index: int
    seed: int
    success: bool
    steps: int
    reason: str | None = None
    file: str | None = None  # scratch .h5 recorded by RecordEpisode (None once consumed)
    record: dict[str, Any] | None = None  # its .json episode record

    def log(self) -> LoggedAttempt:
        return LoggedAttempt(self.seed, self.success, self.steps, self.reason)

    def drop_scratch(self) -> None:
        """Delete the attempt's scratch recording (once copied, or when it is not kept)."""
        if self.file is not None:
            Path(self.file).unlink(missing_ok=True)
            Path(self.file).with_suffix(".json").unlink(missing_ok=True)
            self.file = None


class SimulationError(Exception):
    """The simulator failed while resetting or stepping an episode (recorded as its failure reason)."""


@dataclasses.dataclass
class _Worker:
    cfg: WorkerConfig
    env: Any
    keep_open: gym.Wrapper
    expert: Expert


_worker: _Worker | None = None  # this process's env and expert, built by init_worker


class _KeepOpen(gym.Wrapper):
    """Lets a per-attempt RecordEpisode close its file without closing the worker's env."""

    def close(self) -> None:
        pass


def init_worker(cfg: WorkerConfig) -> None:
    """Build this process's env and expert (called once per worker; in-process for workers=1)."""
    global _worker

    quiet_imports()
    if _worker is not None:
        _worker.env.close()
        _worker = None
    expert = make_expert(cfg.expert, cfg.env_id)
    expert.control_mode = cfg.control_mode
    env = make_env(
        cfg.env_id,
        obs_mode=cfg.obs_mode,
        control_mode=cfg.control_mode,
        sim_backend=SIM_BACKEND,
        max_episode_steps=cfg.max_episode_steps,
    )
    _worker = _Worker(cfg, env, _KeepOpen(env), expert)
    # Rebuilding the scene each block runs gc.collect() (ManiSkill's _clear); freezing what exists now (the
    # simulator, torch, ...) keeps that collection from walking every long-lived object (0.2 s -> 0.04 s).
    gc.freeze()


def iter_block(block: list[tuple[int, int]]) -> Iterator[Attempt]:
    """Run a block of (attempt index, seed) in order, starting from a freshly built scene.

    PhysX CPU contacts depend on the scene's history (pair caches and ordering), so an episode's bytes
    depend on what ran before it in the same scene. Rebuilding the scene (``reconfigure``) at the start
    of every block of seeds makes that history a function of the seeds alone, whichever worker runs
    the block and whether the run was resumed.
    """
    assert _worker is not None, "init_worker first"
    _worker.env.reset(seed=block[0][1], options={"reconfigure": True})
    for index, seed in block:
        yield run_attempt(index, seed)


def run_block(block: list[tuple[int, int]]) -> list[Attempt]:
    """Picklable form of ``iter_block`` for worker processes."""
    return list(iter_block(block))


def _unbatch(x: Any) -> Any:
    """Batched torch obs of a single env -> numpy without the batch dim (dicts recursively)."""
    if isinstance(x, dict):
        return {k: _unbatch(v) for k, v in x.items()}
    if hasattr(x, "cpu"):
        x = x.cpu().numpy()
    return x[0] if isinstance(x, np.ndarray) and x.ndim > 0 else x


def _sim(call: Any, *args: Any, **kwargs: Any) -> Any:
    """``call(*args, **kwargs)`` on the env, its RuntimeErrors (PhysX, SAPIEN) as SimulationError."""
    try:
        return call(*args, **kwargs)
    except RuntimeError as e:
        raise SimulationError(str(e)) from e


def _play(rec: Any, w: _Worker, seed: int) -> dict[str, Any]:
    """Step the expert's actions until success (once the expert's ``episode_done``), failure or the time
    limit; the last step's info."""

    obs, info = _sim(rec.reset, seed=seed)
    w.expert.reset(rec, seed)
    while True:
        if w.expert.obs_mode is None or w.expert.obs_mode == w.cfg.obs_mode:
            eobs = _unbatch(obs)
        else:
            eobs = state_obs(rec)
        action = np.asarray(w.expert.act(rec, eobs), dtype=np.float32)
        obs, _, terminated, truncated, info = _sim(rec.step, action)
        success = bool(info["success"][0])  # ManiSkill terminates on success: go on while the expert holds
        if (success and w.expert.episode_done()) or (bool(terminated) and not success) or bool(truncated):
            return info


def _failure_reason(rec: Any, w: _Worker, info: dict[str, Any]) -> str:
    if "fail" in info and bool(info["fail"][0]):
        return "env reported failure"
    reason = w.expert.failure_reason(rec, info) or "time limit"
    return f"time limit ({w.cfg.max_episode_steps} steps): {reason}"


def run_attempt(index: int, seed: int) -> Attempt:
    """Record one episode with ``seed`` into a scratch file of its own."""
    from mani_skill.utils.wrappers.record import RecordEpisode

    assert _worker is not None, "init_worker first"
    w = _worker
    name = f"attempt-{index:07d}"
    rec = RecordEpisode(
        w.keep_open,
        output_dir=w.cfg.scratch,
        trajectory_name=name,
        save_video=False,
        record_env_state=True,
        source_type=w.cfg.source_type,
    )
    reason = None
    success = False
    try:
        info = _play(rec, w, seed)
        success = bool(info.get("success", [False])[0])
        if not success:
            reason = _failure_reason(rec, w, info)
    except (ExpertFailure, SimulationError) as e:  # this episode's failure, recorded as its reason
        cause = e.__cause__ if isinstance(e, SimulationError) and e.__cause__ is not None else e
        reason = f"error: {type(cause).__name__}: {cause}"
    rec.close()
    return _collect(index, seed, success, reason)


def _collect(index: int, seed: int, success: bool, reason: str | None) -> Attempt:
    """The attempt with its scratch recording (none when nothing was stepped)."""
    assert _worker is not None
    h5 = Path(_worker.cfg.scratch) / f"attempt-{index:07d}.h5"
    episodes = json.loads(h5.with_suffix(".json").read_text())["episodes"]
    if not episodes:  # nothing was stepped (error before the first action)
        h5.unlink(missing_ok=True)
        h5.with_suffix(".json").unlink(missing_ok=True)
        return Attempt(index, seed, False, 0, reason)
    record = episodes[0]
    # the main process copies the episode with HDF5's object copy, as a resumed run copies the episodes it
    # keeps from demokit's own file: same bytes either way (h5py writes no object timestamps)
    return Attempt(index, seed, success, int(record["elapsed_steps"]), reason, str(h5), record)
