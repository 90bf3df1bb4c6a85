"""K ManiSkill envs stepping in lockstep, one per worker process, started once and reused across episodes.

The main process keeps the policy and sends each env its action; a worker only steps its simulator and
answers with the flat state observation, the reward and the success flag. ManiSkill's CPU simulation runs one
env per process, and gymnasium's vector envs reset an env when its episode terminates, which an evaluation
that runs every episode to its step limit must not do: hence this small pool of pipes.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import os
import signal
import traceback
from typing import Any

import numpy as np

from demokit.children import die_with_parent
from demokit.errors import BadInput, DemokitError
from demokit.pool import fork_is_safe, single_thread_worker
from demokit.sim import make_env


@dataclasses.dataclass(frozen=True)
class EnvSpec:
    """What every worker builds (picklable)."""

    env_id: str
    control_mode: str
    max_steps: int
    record_dir: str | None = None  # one folder per worker: ManiSkill RecordEpisode of its episodes
    video: bool = False
    source_desc: str = ""


@dataclasses.dataclass
class StepResult:
    obs: np.ndarray  # (K, D) flat state observations
    reward: np.ndarray  # (K,) float32
    success: np.ndarray  # (K,) bool


def make_spec_env(spec: EnvSpec):

    env = make_env(
        spec.env_id,
        obs_mode="state",
        control_mode=spec.control_mode,
        max_episode_steps=spec.max_steps,
        render_mode="rgb_array" if spec.video else None,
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
            source_desc=spec.source_desc,
        )
    return env


def flat_array(x) -> np.ndarray:
    x = x.cpu().numpy() if hasattr(x, "cpu") else np.asarray(x)
    return np.asarray(x, dtype=np.float32).reshape(-1)


def info_flag(info: dict[str, Any], key: str) -> bool:
    v = info.get(key, False)
    return bool(flat_array(v)[0]) if hasattr(v, "reshape") or hasattr(v, "cpu") else bool(v)


def _serve(conn, spec: EnvSpec, parent: int) -> None:
    """Worker loop: ("reset", seed) -> obs; ("step", action) -> (obs, reward, success); ("make", spec) -> a
    fresh env in place of the last (the warm evaluator's next evaluation, as a new worker would make it);
    ("drop", answer) closes the env (RecordEpisode writes its last episode); ("close", None) ends."""

    die_with_parent(parent)  # ends with the evaluating process, also when it is SIGKILLed
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    single_thread_worker()
    env = None
    try:
        env = make_spec_env(spec)
        conn.send(("ready", int(env.action_space.shape[-1])))
    except BaseException as e:  # the parent turns this into one line
        conn.send(("error", _describe(e)))
        return
    try:
        while True:
            cmd, arg = conn.recv()
            if cmd == "reset":
                obs, _ = env.reset(seed=int(arg))
                conn.send(("ok", flat_array(obs)))
            elif cmd == "step":
                obs, reward, _, _, info = env.step(arg)
                conn.send(("ok", (flat_array(obs), float(flat_array(reward)[0]), info_flag(info, "success"))))
            elif cmd == "make":
                env = _close(env)
                env = make_spec_env(arg)
                conn.send(("ready", int(env.action_space.shape[-1])))
            elif cmd == "drop":
                env = _close(env)
                if arg:
                    conn.send(("dropped", None))
            else:
                break
    except BaseException as e:
        conn.send(("error", _describe(e)))
    finally:
        _close(env)
        conn.send(("closed", None))


def _close(env) -> None:
    if env is not None:
        env.close()


def _describe(e: BaseException) -> str:
    if isinstance(e, DemokitError):
        return str(e)
    return f"{type(e).__name__}: {e} ({traceback.format_exc(limit=-1).strip().splitlines()[-2].strip()})"


class LockstepEnvs:
    """``reset(seeds)`` and ``step(actions)`` over the first ``len(seeds)`` of K worker envs. The workers
    build their envs while the caller goes on (loading the policy): ``action_dim`` waits for them."""

    def __init__(self, spec: EnvSpec, k: int, record_dirs: list[str | None] | None = None, fork: bool = True):

        ctx = mp.get_context("fork" if fork and fork_is_safe() else "spawn")
        self.k, self.active = k, 0
        self.conns, self.procs = [], []
        for i in range(k):
            wspec = dataclasses.replace(spec, record_dir=(record_dirs or [None] * k)[i])
            parent, child = ctx.Pipe()
            p = ctx.Process(target=_serve, args=(child, wspec, os.getpid()), daemon=True)
            p.start()
            child.close()
            self.conns.append(parent)
            self.procs.append(p)
        self._building = list(range(k))  # workers whose "ready" answer is still to come
        self._action_dim = 0

    @property
    def action_dim(self) -> int:
        """The envs' action size, once every env being built has answered."""
        dims = [self._answer(self.conns[i]) for i in self._building]
        self._building = []
        if dims:
            self._action_dim = int(dims[0])
        return self._action_dim

    def _answer(self, conn):
        try:
            kind, value = conn.recv()
        except EOFError:
            self.close()
            raise DemokitError("an evaluation env worker died (see its output above)") from None
        if kind == "error":
            self.close()
            raise BadInput(value) if "cannot make env" in value else DemokitError(f"env worker: {value}")
        return value

    def renew(self, spec: EnvSpec, record_dirs: list[str | None]) -> None:
        """Fresh envs from ``spec`` in the first ``len(record_dirs)`` workers (one record folder each), built
        as a new worker builds its own, so an evaluation in them runs as in a new pool."""
        _ = self.action_dim
        if len(record_dirs) > self.k:
            raise ValueError(f"{len(record_dirs)} envs asked of a pool of {self.k}")
        for c, d in zip(self.conns, record_dirs, strict=False):
            c.send(("make", dataclasses.replace(spec, record_dir=d)))
        self._building = list(range(len(record_dirs)))

    def drop(self, wait: bool) -> None:
        """Close every worker's env (its recording written); ``wait``: until every worker has."""
        _ = self.action_dim
        for c in self.conns:
            c.send(("drop", wait))
        if wait:
            for c in self.conns:
                self._answer(c)

    def reset(self, seeds: list[int]) -> np.ndarray:
        _ = self.action_dim
        self.active = len(seeds)
        for c, s in zip(self.conns, seeds, strict=False):
            c.send(("reset", int(s)))
        return np.stack([self._answer(c) for c in self.conns[: self.active]])

    def step(self, actions: np.ndarray) -> StepResult:
        self.send_actions(0, self.active, actions)
        return self.receive(0, self.active)

    def send_actions(self, lo: int, hi: int, actions: np.ndarray) -> None:
        """Start envs lo..hi-1 on their next step (answers come with ``receive``)."""
        for c, a in zip(self.conns[lo:hi], actions, strict=True):
            c.send(("step", np.asarray(a, dtype=np.float32)))

    def receive(self, lo: int, hi: int) -> StepResult:
        out = [self._answer(c) for c in self.conns[lo:hi]]
        return StepResult(
            obs=np.stack([o for o, _, _ in out]),
            reward=np.array([r for _, r, _ in out], dtype=np.float32),
            success=np.array([s for _, _, s in out], dtype=bool),
        )

    def close(self) -> None:
        """Each worker closes its env (RecordEpisode writes its last episode) and exits."""
        for c in self.conns:
            try:
                c.send(("close", None))
                while c.poll(30) and c.recv()[0] != "closed":
                    pass
            except (BrokenPipeError, EOFError, OSError):
                pass
        for p in self.procs:
            p.join(timeout=30)
            if p.is_alive():
                p.kill()
        self.conns, self.procs, self._building = [], [], []

    def kill(self) -> None:
        """Stop every worker now (the evaluation failed or was stopped: nothing it would write is kept)."""
        for p in self.procs:
            p.kill()
        for p in self.procs:
            p.join(timeout=30)
        for c in self.conns:
            c.close()
        self.conns, self.procs = [], []

    def __enter__(self) -> LockstepEnvs:
        return self

    def __exit__(self, exc_type, *exc) -> None:
        if isinstance(exc_type, type) and issubclass(exc_type, KeyboardInterrupt):
            self.kill()
        else:
            self.close()
