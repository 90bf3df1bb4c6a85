"""Generate demonstrations with an expert, recorded by ManiSkill's own RecordEpisode wrapper.

One attempt = one seed = one episode. Each attempt is recorded by a fresh ``RecordEpisode`` into its own
scratch file (with env states, so the output replays and converts to other modes); the main process copies
successful episodes, in seed order, into ``DIR/trajectory.h5`` with ``ManiSkillWriter.copy_from`` (and
failures into ``DIR/failed/trajectory.h5`` with ``keep_failed``). Blocks of attempts run on an executor
(``demokit.execution``: the local worker pool or Ray tasks, workers in ``experts/generation_worker.py``) whose results
come back in seed order, so the output depends on neither the worker count nor the executor.

Seeds follow demokit.seeds (``generation_run.GenerationRun.plan``); ``n`` counts successes; generation
stops after ``max_attempts`` attempts.

SIGTERM / SIGINT stop the run after the episode being copied, and the finished episodes are written as a
valid file whose manifest says it is incomplete; ``resume=True`` continues it to the file an uninterrupted
run writes (byte-identical: the kept episodes are copied again, the remaining seeds simulated).
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import json
import shutil
import time
from pathlib import Path
from typing import Any

from demokit.atomic import atomic_dir, check_writable
from demokit.episode import EpisodeRecord
from demokit.errors import BadInput
from demokit.execution import LOCAL, ExecutorSpec, MapOptions, executor_for
from demokit.experts.base import parse_spec
from demokit.experts.generation_manifest import FAILED_SUBDIR, write_generation_manifest
from demokit.experts.generation_params import (
    GenerationParams,
    GenerationRequest,
    PreviousRun,
    default_max_attempts,
    resolve_params,
)
from demokit.experts.generation_run import (
    ALREADY_COMPLETE,
    DONE,
    EXIT_SHORT,
    MAX_ATTEMPTS,
    GenerationResult,
    GenerationRun,
)
from demokit.experts.generation_worker import (
    SIM_BACKEND,
    Attempt,
    WorkerConfig,
    init_worker,
    iter_block,
    run_block,
)
from demokit.experts.shipped import expert_location
from demokit.experts.signals import SignalStop, StopRequested
from demokit.formats.maniskill.write import ManiSkillWriter
from demokit.manifest import process_command
from demokit.names import TRAJECTORY_STEM, trajectory_paths
from demokit.outguard import releases_claims
from demokit.pool import fork_is_safe
from demokit.progress import progress
from demokit.seeds import workspace_seeds
from demokit.workspace import Workspace

SCRATCH_DIR = ".scratch"  # per-attempt recordings, inside the temporary sibling, removed before the rename


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """How to run a generation (none of it changes the output bytes)."""

    workers: int = 1
    resume: bool = False
    force: bool = False
    progress: bool = True
    executor: ExecutorSpec = LOCAL
    command: str = dataclasses.field(default_factory=process_command)  # recorded in its manifest


def env_info_for(cfg: WorkerConfig) -> dict[str, Any]:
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


def reserved_seeds(ws: Workspace | None, out: Path) -> set[int]:
    """Every seed recorded in ``ws`` outside ``out`` (none without a workspace)."""
    if ws is None:
        return set()

    return workspace_seeds(ws, exclude=[out])


def _read_previous(out: Path, req: GenerationRequest) -> PreviousRun | None:
    previous = PreviousRun.read(out)
    if previous is None and not (req.env_id and req.expert):
        raise BadInput(
            f"{out}: nothing to resume (no earlier run was written there); "
            "run without `resume`, giving `env_id` and `expert`"
        )
    return previous


def _already_finished(out: Path, params: GenerationParams, prev: PreviousRun) -> GenerationResult | None:
    """The result of an earlier run that has nothing left to do (n reached or attempts spent), else None."""
    ok, tried = prev.successes, len(prev.attempt_log)
    if ok < params.n and tried < params.max_attempts:
        return None
    done = ok >= params.n
    stopped, code = (ALREADY_COMPLETE, 0) if done else (MAX_ATTEMPTS, EXIT_SHORT)
    return GenerationResult(out, params.n, ok, tried, done, stopped, prev.wall_time_s, code)


@releases_claims
def generate_demos(
    req: GenerationRequest, out: Path | str, opts: RunOptions, seeds_of: Workspace | None = None
) -> GenerationResult:
    """Write ``req.n`` successful episodes to ``out`` (see the module docstring), skipping every seed recorded
    in the workspace ``seeds_of`` (``demokit generate``'s: ``demokit.resolve.generate.seed_workspace``).

    On ``opts.resume``, parameters left None are taken from the earlier run in ``out``.
    """

    t0 = time.perf_counter()
    out = Path(out)
    expert_arg = parse_spec(req.expert)[1] if req.expert else None
    # an expert's argument is an input where it names a file (ppo:CHECKPOINT), not a profile (scripted:fast)
    located = expert_location(expert_arg) if expert_arg else None
    checkpoint = [located] if located is not None and located.exists() else []
    check_writable(out, opts.force or opts.resume, checkpoint)  # resume replaces the run it continues
    previous = _read_previous(out, req) if opts.resume else None
    params, ex = resolve_params(req, previous)
    if previous is not None and (finished := _already_finished(out, params, previous)) is not None:
        return finished
    run = GenerationRun.plan(params, previous, reserved_seeds(seeds_of, out))
    executor_for(opts.executor).check_storage([out.parent], inputs=checkpoint)  # every node sees them
    try:
        with atomic_dir(out, force=True) as tmp:
            # inside the temporary sibling (a killed run leaves nothing elsewhere); absolute for Ray's workers
            scratch = tmp.resolve() / SCRATCH_DIR
            scratch.mkdir()
            cfg = WorkerConfig(
                params.env_id, params.expert, params.control_mode, params.obs_mode,
                params.max_episode_steps, str(scratch), params.source_type,
            )  # fmt: skip
            with _Outputs(tmp, cfg, params) as outputs:
                if previous is not None:
                    outputs.copy_previous(out)
                if not run.check_done():
                    _simulate(run, cfg, outputs, opts)
            shutil.rmtree(scratch)
            wall = (previous.wall_time_s if previous else 0.0) + (time.perf_counter() - t0)
            write_generation_manifest(tmp, run, ex, wall, opts.command)
    finally:
        gc.unfreeze()  # workers=1 froze this process's objects in init_worker
    return run.result(out, wall)


def _source_desc(p: GenerationParams, failed: bool = False) -> str:
    which = "failed attempts" if failed else "successful episodes only"
    return (
        f"demokit generate --expert {p.expert} on {p.env_id} ({p.control_mode}, obs {p.obs_mode}, "
        f"max {p.max_episode_steps} steps): {which}, seeds from {p.seed} per demokit.seeds"
    )


class _Outputs:
    """The run's output files: successes in ``tmp/trajectory.h5``, failures in ``tmp/failed/`` (keep_failed)."""

    def __init__(self, tmp: Path, cfg: WorkerConfig, params: GenerationParams) -> None:

        env_info = env_info_for(cfg)
        h5_path, _ = trajectory_paths(tmp)
        self.writer = ManiSkillWriter(h5_path, env_info, cfg.source_type, _source_desc(params))
        self.failed = None
        if params.keep_failed:
            (tmp / FAILED_SUBDIR).mkdir()
            failed_h5 = trajectory_paths(tmp / FAILED_SUBDIR)[0]
            self.failed = ManiSkillWriter(failed_h5, env_info, cfg.source_type, _source_desc(params, True))

    def __enter__(self) -> _Outputs:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.writer.close()
        if self.failed is not None:
            self.failed.close()

    def copy_previous(self, out: Path) -> None:
        """Copy the episodes an earlier run in ``out`` kept (resume)."""
        _copy_episodes(out, self.writer)
        if self.failed is not None:
            _copy_episodes(out / FAILED_SUBDIR, self.failed)

    def consume(self, att: Attempt) -> None:
        """Copy one finished attempt into the output (successes) or the failed file, then drop its scratch."""
        import h5py

        target = self.writer if att.success else self.failed
        if att.file is None:
            return
        if target is not None and att.record is not None:
            rec = EpisodeRecord.from_json(att.record)
            with h5py.File(att.file, "r") as f:
                target.copy_from(f, rec, new_id=len(target.records), native=True)
        att.drop_scratch()


def _copy_episodes(folder: Path, writer: Any) -> None:
    import h5py

    h5p, jsp = trajectory_paths(folder)
    if not jsp.exists():
        return
    with h5py.File(h5p, "r") as f:
        for raw in json.loads(jsp.read_text())["episodes"]:
            writer.copy_from(f, EpisodeRecord.from_json(raw), native=True)


def _simulate(run: GenerationRun, cfg: WorkerConfig, outputs: _Outputs, opts: RunOptions) -> None:
    """Run the new seeds on the executor and copy their episodes in order, until done, spent or stopped."""

    ex = executor_for(opts.executor)
    fn = iter_block if ex.in_process(opts.workers) else run_block
    label = ex.label()
    with SignalStop() as stopper:
        try:
            # this process imported ManiSkill but built no env: forked workers skip the import
            start = "fork" if fork_is_safe() else "spawn"
            mapping = MapOptions(
                workers=opts.workers, initializer=init_worker, initargs=(cfg,), start_method=start
            )
            results = ex.map(fn, run.blocks(), mapping)
            bar = progress(
                (att for blk in results for att in blk),
                total=run.earlier_attempts + len(run.new_seeds),
                initial=run.earlier_attempts,
                desc=f"{cfg.env_id} {cfg.expert}" + (f" ({label})" if label else ""),
                unit="attempt",
                postfix=run.progress_text if opts.progress else None,
            )
            with contextlib.closing(results), contextlib.closing(bar):
                for att in bar:
                    if run.is_rerun(att):  # re-run for the block's history; already kept
                        run.check_rerun(att)
                        att.drop_scratch()
                        continue
                    with stopper.critical_section():
                        outputs.consume(att)
                        run.record(att)
                        if run.stopped == DONE:
                            break
        except StopRequested:
            run.interrupt(stopper.exit_code)


__all__ = [
    "FAILED_SUBDIR",
    "GenerationRequest",
    "GenerationResult",
    "RunOptions",
    "TRAJECTORY_STEM",
    "default_max_attempts",
    "generate_demos",
]
