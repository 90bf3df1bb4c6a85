"""Generate demonstrations with an expert, recorded by ManiSkill's own RecordEpisode wrapper.

One attempt = one seed = one episode. Each attempt is recorded by a fresh ``RecordEpisode`` into its own
scratch file (with env states, so the output replays and converts to other modes); the main process copies
successful episodes, in seed order, into ``DIR/trajectory.h5`` with ``ManiSkillWriter.copy_from`` (and
failures into ``DIR/failed/trajectory.h5`` with ``keep_failed``). Attempts run in a worker pool
(``demokit.pool.ordered_map``) whose results come back in seed order, so the output does not depend on the
worker count.

Seeds follow demokit.seeds: ``start`` upward, skipping every seed the workspace's demos already use; a failed
attempt consumes its seed. ``n`` counts successes; generation stops after ``max_attempts`` attempts.

SIGTERM / SIGINT stop the run after the episode being copied, and the finished episodes are written as a
valid file whose manifest says it is incomplete; ``resume=True`` continues it to the file an uninterrupted
run writes (byte-identical: the kept episodes are copied again, the remaining seeds simulated).
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import inspect
import json
import shutil
import signal
import statistics
import time
from collections import Counter
from collections.abc import Iterator
from itertools import islice
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from demokit.errors import BadInput
from demokit.outguard import releases_claims
from demokit.workspace import MANIFEST_FILE, TRAJECTORY_STEM, find_workspace, trajectory_paths

SCRATCH_DIR = ".scratch"  # per-attempt recordings, inside the temporary sibling, removed before the rename
FAILED_SUBDIR = "failed"  # DIR/failed/trajectory.{h5,json}: the failures, with keep_failed
SIM_BACKEND = "physx_cpu"
BLOCK = 8  # seeds per freshly built scene (see _iter_block); changing it changes the output bytes
EXIT_SHORT = 1  # stopped at max_attempts with fewer than n successes (the output is still written)
EXIT_SIGNAL = {signal.SIGTERM: 143, signal.SIGINT: 130}

# parameters that must match when resuming (n and max_attempts may grow)
_RESUME_FIXED = ("env_id", "expert", "seed", "control_mode", "obs_mode", "max_episode_steps", "keep_failed")


@dataclasses.dataclass(frozen=True)
class GenConfig:
    """Everything a worker needs to run attempts (picklable)."""

    env_id: str
    expert: str
    control_mode: str
    obs_mode: str
    max_episode_steps: int
    scratch: str
    source_type: str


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

    def log(self) -> dict[str, Any]:
        return {"seed": self.seed, "success": self.success, "steps": self.steps, "reason": self.reason}


@dataclasses.dataclass
class GenerationResult:
    out: Path
    n: int
    successes: int
    attempts: int
    complete: bool
    stopped: str  # "done" | "max_attempts" | "interrupted" | "already complete"
    wall_time_s: float
    exit_code: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "out": str(self.out)}

    def line(self) -> str:
        rate = self.successes / self.attempts if self.attempts else 0.0
        head = f"{self.out}: {self.successes}/{self.n} successful episodes from {self.attempts} attempts"
        tail = {
            "done": "",
            "already complete": " (already complete; nothing to do)",
            "max_attempts": f" - stopped at --max-attempts {self.attempts} with fewer than --n",
            "interrupted": " - interrupted; the finished episodes are written, rerun with --resume",
        }[self.stopped]
        return f"{head} ({rate:.0%} success, {self.wall_time_s:.1f} s){tail}"


# ----------------------------------------------------------------------------------------- worker side

_W: dict[str, Any] = {}


class _KeepOpen(gym.Wrapper):
    """Lets a per-attempt RecordEpisode close its file without closing the worker's env."""

    def close(self) -> None:
        pass


def _init_worker(cfg: GenConfig) -> None:
    """Build this process's env and expert (called once per worker; in-process for workers=1)."""
    from demokit.experts.base import make_expert
    from demokit.sim import make_env, quiet_imports

    quiet_imports()
    old = _W.pop("env", None)
    if old is not None:
        old.close()
    expert = make_expert(cfg.expert, cfg.env_id)
    expert.control_mode = cfg.control_mode
    env = make_env(
        cfg.env_id,
        obs_mode=cfg.obs_mode,
        control_mode=cfg.control_mode,
        sim_backend=SIM_BACKEND,
        max_episode_steps=cfg.max_episode_steps,
    )
    _W.update(cfg=cfg, env=env, keep_open=_KeepOpen(env), expert=expert)
    # Rebuilding the scene each block runs gc.collect() (ManiSkill's _clear); freezing what exists now (the
    # simulator, torch, ...) keeps that collection from walking every long-lived object (0.2 s -> 0.04 s).
    gc.freeze()


def _unbatch(x: Any) -> Any:
    """Batched torch obs of a single env -> numpy without the batch dim (dicts recursively)."""
    if isinstance(x, dict):
        return {k: _unbatch(v) for k, v in x.items()}
    if hasattr(x, "cpu"):
        x = x.cpu().numpy()
    return x[0] if isinstance(x, np.ndarray) and x.ndim > 0 else x


def _iter_block(block: list[tuple[int, int]]) -> Iterator[Attempt]:
    """Run a block of (attempt index, seed) in order, starting from a freshly built scene.

    PhysX CPU contacts depend on the scene's history (pair caches and ordering), so an episode's bytes
    depend on what ran before it in the same scene. Rebuilding the scene (``reconfigure``) at the start
    of every block of BLOCK seeds makes that history a function of the seeds alone, whichever worker runs
    the block and whether the run was resumed.
    """
    _W["env"].reset(seed=block[0][1], options={"reconfigure": True})
    for index, seed in block:
        yield _run_attempt(index, seed)


def _run_block(block: list[tuple[int, int]]) -> list[Attempt]:
    """Picklable form of ``_iter_block`` for worker processes."""
    return list(_iter_block(block))


def _run_attempt(index: int, seed: int) -> Attempt:
    """Record one episode with ``seed`` into a scratch file of its own."""
    from mani_skill.utils.wrappers.record import RecordEpisode

    from demokit.experts.base import state_obs

    cfg: GenConfig = _W["cfg"]
    expert = _W["expert"]
    name = f"attempt-{index:07d}"
    rec = RecordEpisode(
        _W["keep_open"],
        output_dir=cfg.scratch,
        trajectory_name=name,
        save_video=False,
        record_env_state=True,
        source_type=cfg.source_type,
    )
    reason = None
    info: dict[str, Any] = {}
    try:
        obs, info = rec.reset(seed=seed)
        expert.reset(rec, seed)
        while True:
            if expert.obs_mode is None or expert.obs_mode == cfg.obs_mode:
                eobs = _unbatch(obs)
            else:
                eobs = state_obs(rec)
            action = np.asarray(expert.act(rec, eobs), dtype=np.float32)
            obs, _, terminated, truncated, info = rec.step(action)
            if bool(info["success"][0]) or bool(terminated) or bool(truncated):
                break
    except BadInput:
        raise
    except Exception as e:  # a failure of this episode (IK, sim, policy), recorded as its reason
        reason = f"error: {type(e).__name__}: {e}"
    success = bool(info.get("success", [False])[0]) if reason is None else False
    if not success and reason is None:
        if "fail" in info and bool(info["fail"][0]):
            reason = "env reported failure"
        else:
            reason = expert.failure_reason(rec, info) or "time limit"
            reason = f"time limit ({cfg.max_episode_steps} steps): {reason}"
    rec.close()
    h5 = Path(cfg.scratch) / f"{name}.h5"
    episodes = json.loads(h5.with_suffix(".json").read_text())["episodes"]
    if not episodes:  # nothing was stepped (error before the first action)
        h5.unlink(missing_ok=True)
        h5.with_suffix(".json").unlink(missing_ok=True)
        return Attempt(index, seed, False, 0, reason)
    record = episodes[0]
    # the main process copies the episode with HDF5's object copy, as a resumed run copies the episodes it
    # keeps from demokit's own file: same bytes either way (h5py writes no object timestamps)
    return Attempt(index, seed, success, int(record["elapsed_steps"]), reason, str(h5), record)


# ------------------------------------------------------------------------------------------ main side


class _Stopper:
    """Turns SIGTERM/SIGINT into a clean stop: never while an episode is being copied into the output."""

    class Stop(BaseException):
        """Not an Exception: an episode's own error handling must not swallow it."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.critical = False
        self._old: dict[int, Any] = {}

    def _handler(self, signum: int, frame: Any) -> None:
        if self.signum is not None:  # a second signal: stop now
            raise KeyboardInterrupt
        self.signum = signum
        if not self.critical:
            raise self.Stop

    def __enter__(self) -> _Stopper:
        for s in (signal.SIGTERM, signal.SIGINT):
            with contextlib.suppress(ValueError):  # not the main thread: no handlers
                self._old[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc: Any) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)

    @contextlib.contextmanager
    def critical_section(self) -> Iterator[None]:
        self.critical = True
        try:
            yield
        finally:
            self.critical = False
        if self.signum is not None:
            raise self.Stop


def default_max_attempts(n: int) -> int:
    return max(3 * n, n + 10)


def env_default_steps(env_id: str) -> int | None:
    from demokit.sim import env_spec

    return env_spec(env_id)["max_episode_steps"]


def env_info_for(cfg: GenConfig) -> dict[str, Any]:
    """The ``env_info`` RecordEpisode writes for this configuration (what ManiSkill's replay reads)."""
    return {
        "env_id": cfg.env_id,
        "env_kwargs": {
            "obs_mode": cfg.obs_mode,
            "sim_backend": SIM_BACKEND,
            "render_mode": None,
            "control_mode": cfg.control_mode,
        },
        "max_episode_steps": cfg.max_episode_steps,
    }


def _default_out(env_id: str, expert_name: str) -> Path:
    ws = find_workspace()
    if ws is None:
        raise BadInput("--out is required outside a demokit workspace")
    return ws.demo_dir(env_id, expert_name)


def _reserved_seeds(out: Path) -> set[int]:
    """Seeds of the workspace holding ``out``, else of the one the command runs in (none outside both)."""
    ws = (find_workspace(out.parent) if out.parent.exists() else None) or find_workspace()
    if ws is None:
        return set()
    from demokit.seeds import workspace_seeds

    return workspace_seeds(ws, exclude=[out])


def _read_previous(out: Path) -> dict[str, Any] | None:
    """The manifest of an earlier run in ``out`` (for resume), or None when there is none."""
    from demokit.manifest import Manifest

    mpath = out / MANIFEST_FILE
    if not out.exists():
        return None
    if not mpath.is_file():
        raise BadInput(f"{out}: --resume needs {MANIFEST_FILE} from an earlier `demokit generate` there")
    m = Manifest.read(mpath)
    if m.kind != "generation":
        raise BadInput(f"{mpath}: a {m.kind} manifest, not a generation manifest; cannot --resume")
    return m.to_dict()


def _lengths(xs: list[int]) -> dict[str, float | int | None]:
    if not xs:
        return {"count": 0, "min": None, "max": None, "mean": None, "median": None}
    return {
        "count": len(xs),
        "min": min(xs),
        "max": max(xs),
        "mean": round(statistics.fmean(xs), 3),
        "median": statistics.median(xs),
    }


def _resolve(
    env_id: str | None,
    expert: str | None,
    n: int | None,
    seed: int | None,
    control_mode: str | None,
    obs_mode: str | None,
    max_episode_steps: int | None,
    max_attempts: int | None,
    keep_failed: bool | None,
    previous: dict[str, Any] | None,
) -> dict[str, Any]:
    """Parameters with defaults filled in; on resume, unset ones come from the earlier run and set ones
    must agree with it (``n`` and ``max_attempts`` may change)."""
    from demokit.seeds import GENERATION_SEED_BASE
    from demokit.sim import check_env_id

    given = {
        "env_id": env_id,
        "expert": expert,
        "n": n,
        "seed": seed,
        "control_mode": control_mode,
        "obs_mode": obs_mode,
        "max_episode_steps": max_episode_steps,
        "max_attempts": max_attempts,
        "keep_failed": keep_failed,
    }
    default_steps = max_episode_steps is None
    if previous is not None:
        prev = previous["parameters"]
        # the earlier run's own answer: its step limit is filled in below, but it was the env's default
        default_steps = bool(prev.get("max_episode_steps_is_env_default", default_steps)) and (
            max_episode_steps is None or max_episode_steps == prev["max_episode_steps"]
        )
        for k in _RESUME_FIXED:
            if given[k] is not None and given[k] != prev[k]:
                raise BadInput(
                    f"--resume: {k} {given[k]!r} differs from the earlier run's {prev[k]!r} "
                    "(use --force to start over)"
                )
            given[k] = prev[k]
        if given["max_attempts"] is None:
            grown = given["n"] is not None and int(given["n"]) > int(prev["n"])
            given["max_attempts"] = (
                max(int(prev["max_attempts"]), default_max_attempts(int(given["n"])))
                if grown
                else prev["max_attempts"]
            )
        if given["n"] is None:
            given["n"] = prev["n"]
    p = dict(given)
    if not p["env_id"]:
        raise BadInput("--env is required")
    if not p["expert"]:
        raise BadInput("--expert is required (scripted or ppo:CHECKPOINT)")
    check_env_id(p["env_id"], "--env")
    if p["n"] is None or int(p["n"]) < 1:
        raise BadInput(f"--n must be at least 1 (got {p['n']})")
    p["seed"] = GENERATION_SEED_BASE if p["seed"] is None else int(p["seed"])
    if p["seed"] < 0:
        raise BadInput(f"--seed must be >= 0 (got {p['seed']})")
    if p["max_attempts"] is None:
        p["max_attempts"] = default_max_attempts(int(p["n"]))
    if int(p["max_attempts"]) < int(p["n"]):
        raise BadInput(f"--max-attempts {p['max_attempts']} is below --n {p['n']}: --n can never be reached")
    env_steps = env_default_steps(p["env_id"])
    p["max_episode_steps_default"] = default_steps
    if p["max_episode_steps"] is None:
        if env_steps is None:
            raise BadInput(f"{p['env_id']} has no registered step limit: give --max-episode-steps")
        p["max_episode_steps"] = int(env_steps)
    elif int(p["max_episode_steps"]) < 1:
        raise BadInput(f"--max-episode-steps must be at least 1 (got {p['max_episode_steps']})")
    p["env_max_episode_steps"] = env_steps
    p["keep_failed"] = bool(p["keep_failed"])
    return p


def _check_expert(p: dict[str, Any]) -> Any:
    """Build the expert once here (fails fast with BadInput) and settle the control and obs modes."""
    from demokit.experts.base import make_expert

    ex = make_expert(p["expert"], p["env_id"])
    if p["control_mode"] is None:
        p["control_mode"] = ex.control_mode
    elif p["control_mode"] not in ex.control_modes:
        raise BadInput(
            f"--control-mode {p['control_mode']}: expert {p['expert']!r} acts in {', '.join(ex.control_modes)}"
        )
    ex.control_mode = p["control_mode"]
    if p["obs_mode"] is None:
        p["obs_mode"] = ex.obs_mode or "state"
    if ex.obs_mode not in (None, p["obs_mode"], "state"):
        raise BadInput(f"--obs-mode {p['obs_mode']}: expert {p['expert']!r} needs obs mode {ex.obs_mode}")
    return ex


def _expert_inputs(ex: Any, spec: str) -> list[tuple[Path, str]]:
    found: list[tuple[Path, str]] = []
    src = inspect.getsourcefile(type(ex))
    if src:
        found.append((Path(src), "expert source"))
    _, _, arg = spec.partition(":")
    if arg and Path(arg).exists():
        found.append((Path(arg), "expert checkpoint"))
    return found


@releases_claims
def generate(
    env_id: str | None,
    expert: str | None,
    n: int | None,
    out: Path | str | None = None,
    seed: int | None = None,
    workers: int = 1,
    control_mode: str | None = None,
    obs_mode: str | None = None,
    max_episode_steps: int | None = None,
    max_attempts: int | None = None,
    keep_failed: bool | None = None,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
) -> GenerationResult:
    """Write ``n`` successful episodes of ``expert`` on ``env_id`` to ``out`` (see the module docstring).

    On ``resume``, parameters left None are taken from the earlier run in ``out``.
    """
    from demokit.atomic import atomic_dir, check_writable
    from demokit.experts.base import parse_spec

    t0 = time.perf_counter()
    if out is None:
        if not (env_id and expert):
            raise BadInput("--out is required (or give --env and --expert inside a workspace)")
        out = _default_out(env_id, parse_spec(expert)[0])
    out = Path(out)
    expert_arg = parse_spec(expert)[1] if expert else None
    check_writable(out, force or resume, [expert_arg])  # resume replaces the earlier run it continues
    previous = _read_previous(out) if resume else None
    if resume and previous is None and not (env_id and expert):
        raise BadInput(
            f"{out}: nothing to resume (no earlier run was written there); "
            "run without --resume, giving --env and --expert"
        )
    p = _resolve(
        env_id,
        expert,
        n,
        seed,
        control_mode,
        obs_mode,
        max_episode_steps,
        max_attempts,
        keep_failed,
        previous,
    )
    ex = _check_expert(p)
    n, max_att = int(p["n"]), int(p["max_attempts"])

    done_log: list[dict[str, Any]] = list(previous["results"]["attempt_log"]) if previous else []
    prev_wall = float(previous["results"]["wall_time_s"]) if previous else 0.0
    prev_ok = sum(1 for a in done_log if a["success"])
    if previous is not None and (prev_ok >= n or len(done_log) >= max_att):
        done = prev_ok >= n
        stopped = "already complete" if done else "max_attempts"
        code = 0 if done else EXIT_SHORT
        return GenerationResult(out, n, prev_ok, len(done_log), done, stopped, prev_wall, code)

    from demokit.seeds import free_seeds

    reserved = _reserved_seeds(out)
    if done_log:  # continue the earlier run's seed stream after its last attempted seed
        seeds_it = free_seeds(done_log[-1]["seed"] + 1, reserved)
    else:
        seeds_it = free_seeds(p["seed"], reserved)
    new_seeds = list(islice(seeds_it, max_att - len(done_log)))
    first_seed = done_log[0]["seed"] if done_log else (new_seeds[0] if new_seeds else p["seed"])
    last_seed = new_seeds[-1] if new_seeds else done_log[-1]["seed"]
    skipped = sorted(s for s in reserved if first_seed <= s <= last_seed)

    source_type = "rl" if p["expert"].startswith("ppo") else p["expert"].split(":")[0]
    try:
        with atomic_dir(out, force=True) as tmp:
            scratch = tmp / SCRATCH_DIR  # inside the temporary sibling: a killed run leaves nothing elsewhere
            scratch.mkdir()
            cfg = GenConfig(
                env_id=p["env_id"],
                expert=p["expert"],
                control_mode=p["control_mode"],
                obs_mode=p["obs_mode"],
                max_episode_steps=int(p["max_episode_steps"]),
                scratch=str(scratch),
                source_type=source_type,
            )
            state = _assemble(cfg, p, ex, tmp, out, previous, done_log, new_seeds, workers, progress)
            shutil.rmtree(scratch)
            wall = prev_wall + (time.perf_counter() - t0)
            _write_manifest(tmp, p, ex, state, skipped, wall, previous)
    finally:
        gc.unfreeze()  # workers=1 froze this process's objects in _init_worker
    ok = sum(1 for a in state["log"] if a["success"])
    stopped = state["stopped"]
    code = 0 if stopped == "done" else EXIT_SHORT if stopped == "max_attempts" else state["exit_code"]
    return GenerationResult(out, n, ok, len(state["log"]), ok >= n, stopped, wall, code)


def _source_desc(p: dict[str, Any], failed: bool = False) -> str:
    which = "failed attempts" if failed else "successful episodes only"
    return (
        f"demokit generate --expert {p['expert']} on {p['env_id']} ({p['control_mode']}, obs {p['obs_mode']}, "
        f"max {p['max_episode_steps']} steps): {which}, seeds from {p['seed']} per demokit.seeds"
    )


def _assemble(
    cfg: GenConfig,
    p: dict[str, Any],
    ex: Any,
    tmp: Path,
    out: Path,
    previous: dict[str, Any] | None,
    done_log: list[dict[str, Any]],
    new_seeds: list[int],
    workers: int,
    show_progress: bool,
) -> dict[str, Any]:
    """Copy the earlier run's episodes (resume), then run the new seeds and copy their episodes in order."""
    import h5py

    from demokit.converters.maniskill import ManiSkillWriter
    from demokit.episode import EpisodeRecord
    from demokit.pool import fork_is_safe, ordered_map
    from demokit.progress import progress

    n = int(p["n"])
    env_info = env_info_for(cfg)
    h5_path, _ = trajectory_paths(tmp)
    writer = ManiSkillWriter(h5_path, env_info, cfg.source_type, _source_desc(p))
    fwriter = None
    if p["keep_failed"]:
        (tmp / FAILED_SUBDIR).mkdir()
        fwriter = ManiSkillWriter(
            trajectory_paths(tmp / FAILED_SUBDIR)[0], env_info, cfg.source_type, _source_desc(p, True)
        )
    log = list(done_log)
    counts = {"ok": sum(1 for a in log if a["success"]), "failed": sum(1 for a in log if not a["success"])}
    state: dict[str, Any] = {"log": log, "stopped": "max_attempts", "exit_code": EXIT_SHORT}

    def copy_previous(folder: Path, w: ManiSkillWriter) -> None:
        h5p, jsp = trajectory_paths(folder)
        if not jsp.exists():
            return
        with h5py.File(h5p, "r") as f:
            for raw in json.loads(jsp.read_text())["episodes"]:
                w.copy_from(f, EpisodeRecord.from_json(raw), native=True)

    try:
        if previous is not None:
            copy_previous(out, writer)
            if fwriter is not None:
                copy_previous(out / FAILED_SUBDIR, fwriter)
        if counts["ok"] >= n:
            state["stopped"] = "done"
            return state
        blocks = _blocks(done_log, new_seeds)
        fn = _iter_block if workers <= 1 else _run_block
        with _Stopper() as stopper:
            try:
                # this process imported ManiSkill but built no env: forked workers skip the import
                start = "fork" if fork_is_safe() else "spawn"
                results = ordered_map(fn, blocks, workers, _init_worker, (cfg,), start)

                def postfix() -> str:
                    tried = counts["ok"] + counts["failed"]
                    return f"ok {counts['ok']}/{n}, {counts['ok'] / max(tried, 1):.0%} success"

                bar = progress(
                    (att for blk in results for att in blk),
                    total=len(done_log) + len(new_seeds),
                    initial=len(done_log),
                    desc=f"{cfg.env_id} {cfg.expert}",
                    unit="attempt",
                    postfix=postfix if show_progress else None,
                )
                with contextlib.closing(results), contextlib.closing(bar):
                    for att in bar:
                        if att.index < len(done_log):  # re-run for the block's history; already kept
                            _check_rerun(att, done_log[att.index])
                            _drop(att)
                            continue
                        with stopper.critical_section():
                            _consume(att, writer, fwriter, counts)
                            log.append(att.log())
                            if counts["ok"] >= n:
                                state["stopped"] = "done"
                                break
            except _Stopper.Stop:
                state["stopped"] = "interrupted"
                state["exit_code"] = EXIT_SIGNAL.get(stopper.signum, 143)
    finally:
        writer.close()
        if fwriter is not None:
            fwriter.close()
    return state


def _blocks(done_log: list[dict[str, Any]], new_seeds: list[int]) -> list[list[tuple[int, int]]]:
    """(index, seed) blocks from the block holding the first new attempt to the last new seed."""
    seeds = [a["seed"] for a in done_log] + list(new_seeds)
    start = (len(done_log) // BLOCK) * BLOCK
    indexed = list(enumerate(seeds))[start:]
    return [indexed[i : i + BLOCK] for i in range(0, len(indexed), BLOCK)]


def _check_rerun(att: Attempt, logged: dict[str, Any]) -> None:
    if (att.success, att.steps) != (bool(logged["success"]), int(logged["steps"])):
        raise BadInput(
            f"--resume: seed {att.seed} did not reproduce the earlier run's episode "
            f"(success {att.success} / {att.steps} steps, logged {logged['success']} / {logged['steps']}); "
            "the simulator or expert changed: start over with --force"
        )


def _drop(att: Attempt) -> None:
    if att.file is not None:
        Path(att.file).unlink(missing_ok=True)
        Path(att.file).with_suffix(".json").unlink(missing_ok=True)
        att.file = None


def _consume(att: Attempt, writer: Any, fwriter: Any, counts: dict[str, int]) -> None:
    """Copy one finished attempt into the output (successes) or the failed file, then drop its scratch."""
    import h5py

    from demokit.episode import EpisodeRecord

    target = writer if att.success else fwriter
    if att.success:
        counts["ok"] += 1
    else:
        counts["failed"] += 1
    if att.file is None:
        return
    if target is not None and att.record is not None:
        rec = EpisodeRecord.from_json(att.record)
        with h5py.File(att.file, "r") as f:
            target.copy_from(f, rec, new_id=len(target.records), native=True)
    _drop(att)


def _write_manifest(
    tmp: Path,
    p: dict[str, Any],
    ex: Any,
    state: dict[str, Any],
    skipped: list[int],
    wall: float,
    previous: dict[str, Any] | None,
) -> None:
    from demokit.manifest import Manifest

    log = state["log"]
    ok = [a for a in log if a["success"]]
    bad = [a for a in log if not a["success"]]
    m = Manifest(kind="generation")
    m.parameters = {
        **{k: p[k] for k in ("env_id", "expert", "n", "seed", "control_mode", "obs_mode")},
        "max_episode_steps": p["max_episode_steps"],
        "max_episode_steps_is_env_default": p["max_episode_steps_default"],
        "env_max_episode_steps": p["env_max_episode_steps"],
        "max_attempts": p["max_attempts"],
        "keep_failed": p["keep_failed"],
        "sim_backend": SIM_BACKEND,
        "scene_block": BLOCK,
        "expert_info": ex.describe(),
    }
    for path, role in _expert_inputs(ex, p["expert"]):
        m.add_input(path, role)
    m.seeds = {
        "policy": "demokit.seeds: from --seed upward, skipping the workspace's seeds; failures consume seeds",
        "start": p["seed"],
        "attempted": [a["seed"] for a in log],
        "successful": [a["seed"] for a in ok],
        "failed": [a["seed"] for a in bad],
        "skipped_reserved": skipped,
    }
    steps = [int(a["steps"]) for a in ok]
    m.results = {
        "complete": len(ok) >= int(p["n"]),
        "stopped": state["stopped"],
        "attempts": len(log),
        "successes": len(ok),
        "failures": len(bad),
        "success_rate": round(len(ok) / len(log), 4) if log else None,
        "failure_reasons": dict(Counter(a["reason"] or "unknown" for a in bad).most_common()),
        "episode_length": _lengths(steps),
        "failed_episode_length": _lengths([int(a["steps"]) for a in bad]),
        "wall_time_s": round(wall, 3),
        "successes_per_s": round(len(ok) / wall, 3) if wall > 0 else None,
        "resumed": previous is not None,
        "attempt_log": log,
    }
    files = [(trajectory_paths(tmp), "trajectory")]
    if p["keep_failed"]:
        files.append((trajectory_paths(tmp / FAILED_SUBDIR), "failed attempts"))
    from demokit.manifest import file_entry

    for (h5p, jsp), role in files:
        for f in (h5p, jsp):
            e = file_entry(f, role)
            e["path"] = str(f.relative_to(tmp))
            m.outputs.append(e)
    m.write(tmp / MANIFEST_FILE)


__all__ = ["FAILED_SUBDIR", "GenerationResult", "TRAJECTORY_STEM", "generate", "default_max_attempts"]
