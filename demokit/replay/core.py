"""``replay_file``: convert a ManiSkill trajectory file to another control / observation mode.

The conversion itself is ManiSkill's (``mani_skill.trajectory.replay_trajectory.main``, see ``worker.py``).
demokit adds what that tool lacks:

- **Output independent of ``--workers``.** ManiSkill's CPU replay carries simulator state from one episode to
  the next inside an env, so its output depends on how episodes are split across processes (``-n``). demokit
  cuts the source into shards whose size depends only on the episode count (``shard_plan``), replays every
  shard with fresh envs, and assembles the result in source order with ``ManiSkillWriter.copy_from``:
  ``--workers 1`` and ``--workers 2`` give SHA-256-equal files.
- **Drops are recorded, not just counted.** ManiSkill is asked to keep failed replays (``allow_failure``), and
  demokit applies ManiSkill's own rule (an episode whose replay does not end in success is dropped) itself, so
  the manifest says which episode was dropped and why, and maps new ids to source ids.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import time
from pathlib import Path
from typing import Any

from demokit.atomic import atomic_dir, check_writable
from demokit.envmodes import check_modes
from demokit.episode import EpisodeRecord
from demokit.errors import BadInput
from demokit.execution import LOCAL, ExecutorSpec, MapOptions, executor_for
from demokit.formats.maniskill.read import ManiSkillSource
from demokit.formats.maniskill.validate import open_checked
from demokit.formats.maniskill.write import ManiSkillWriter
from demokit.lengths import length_summary
from demokit.manifest import Manifest, file_entry, manifest_beside
from demokit.manifest_types import ReplayManifest
from demokit.names import MANIFEST_FILE, trajectory_paths
from demokit.outguard import releases_claims
from demokit.portable import write_manifest
from demokit.progress import bar
from demokit.replay.worker import ShardResult, ShardTask, init_worker, replay_shard
from demokit.splits.files import check_selected, copy_episodes, output_entries

SHARD_TARGET = 4  # shards per file (2 or 4 workers stay busy; each shard pays two env set-ups) ...
SHARD_MAX = 32  # ... but never more episodes than this in one shard (load balance on long files)
REPLAY_ENTRY = "mani_skill.trajectory.replay_trajectory.main"
ID_MAP_KEYS = ("episode_id", "source_id", "episode_seed", "steps_before", "steps_after")


@dataclasses.dataclass
class ReplayResult:
    out: Path
    h5: Path
    json: Path
    manifest: Path
    episodes_in: int
    converted: int
    dropped: list[dict[str, Any]]
    id_map: list[dict[str, Any]]
    control_mode: str
    obs_mode: str
    seconds: float
    executor: str = ""  # the executor's label (the node count on Ray), empty for the local pool

    def line(self) -> str:
        why = ", ".join(f"{d['source_id']} ({d['reason_code']})" for d in self.dropped[:5])
        more = f" +{len(self.dropped) - 5} more" if len(self.dropped) > 5 else ""
        drop = f"; dropped {len(self.dropped)}: {why}{more}" if self.dropped else ""
        on = f" ({self.executor})" if self.executor else ""
        return (
            f"replay: {self.converted} of {self.episodes_in} episodes converted to "
            f"{self.control_mode} + {self.obs_mode}{drop} in {self.seconds:.1f} s{on} -> {self.out}"
        )


def shard_size_for(n: int) -> int:
    """Episodes per shard: a function of the episode count only (never of the worker count)."""
    return max(1, min(SHARD_MAX, math.ceil(n / SHARD_TARGET)))


def shard_plan(n: int, shard_size: int | None = None) -> list[range]:
    """Contiguous index ranges covering ``range(n)``."""
    size = shard_size or shard_size_for(n)
    return [range(i, min(i + size, n)) for i in range(0, n, size)]


def maniskill_args(
    control_mode: str | None,
    obs_mode: str | None,
    sim_backend: str = "physx_cpu",
    use_env_states: bool = False,
    record_rewards: bool = False,
) -> dict[str, Any]:
    """The fields of ManiSkill's replay ``Args`` demokit sets (recorded in the manifest)."""
    return {
        "sim_backend": sim_backend,
        "obs_mode": obs_mode,
        "target_control_mode": control_mode,
        "save_traj": True,
        "allow_failure": True,  # demokit applies ManiSkill's success rule itself, to record what it drops
        "use_env_states": use_env_states,
        "record_rewards": record_rewards,
        "num_envs": 1,
        "count": None,
        "max_retry": 0,
    }


def _desc(src: ManiSkillSource, control_mode: str, obs_mode: str) -> str:
    return (
        f"demokit replay of {src.h5_path.name} (sha256 {src.sha256[:12]}) with {REPLAY_ENTRY} "
        f"to control_mode={control_mode}, obs_mode={obs_mode}"
    )


def _write_shard(src: ManiSkillSource, records: list[EpisodeRecord], folder: Path) -> str:
    folder.mkdir(parents=True)
    items = ((src.h5, r, None) for r in records)
    return str(copy_episodes(folder, src.env_info, items, src.header.source_type, "demokit replay shard"))


def _match(shard_records: list[EpisodeRecord], replayed: list[EpisodeRecord]):
    """Pair source records with ManiSkill's output records, in order, by reset seed."""
    j = 0
    for rec in shard_records:
        if j < len(replayed) and replayed[j].episode_seed == rec.episode_seed:
            yield rec, replayed[j]
            j += 1
        else:
            yield rec, None


def _stats(lengths: list[int]) -> dict[str, Any]:
    s = length_summary(lengths)
    if not s.count:
        return {"episodes": 0, "total": 0}
    return {"episodes": s.count, **s.pick("total", "mean", "min", "max", digits=2)}


@dataclasses.dataclass(frozen=True)
class ReplayOptions:
    """What ``replay_file`` converts to and how: target modes (None keeps the source's), worker processes,
    the first ``count`` episodes only (as ManiSkill's ``--count``), ManiSkill's replay switches, and the
    executor the shards run on (the output bytes are the same on any)."""

    control_mode: str | None = None
    obs_mode: str | None = None
    workers: int = 1
    count: int | None = None
    use_env_states: bool = False
    keep_failed: bool = False
    record_rewards: bool = False
    shard_size: int | None = None
    sim_backend: str = "physx_cpu"
    executor: ExecutorSpec = LOCAL

    def check(self) -> None:
        if self.count is not None and self.count < 1:
            raise BadInput(f"`count` {self.count}: give a positive number of episodes to replay")
        if self.workers < 1:
            raise BadInput(f"`workers` {self.workers}: give at least 1 worker")

    def maniskill_args(self) -> dict[str, Any]:
        return maniskill_args(
            self.control_mode, self.obs_mode, self.sim_backend, self.use_env_states, self.record_rewards
        )


@dataclasses.dataclass
class _Run:
    """One replay: its source, the episodes asked for and those with actions, their lengths and shards."""

    source: ManiSkillSource
    opts: ReplayOptions
    records: list[EpisodeRecord]
    todo: list[EpisodeRecord]
    before: dict[int, int]
    dropped: list[dict[str, Any]]
    plan: list[range]

    @property
    def control_mode(self) -> str:
        return self.opts.control_mode or self.source.control_mode

    @property
    def obs_mode(self) -> str:
        return self.opts.obs_mode or self.source.obs_mode

    def shard(self, index: int) -> list[EpisodeRecord]:
        return [self.todo[k] for k in self.plan[index]]


def _plan(source: ManiSkillSource, opts: ReplayOptions) -> _Run:
    """The episodes to replay (those without actions dropped up front), checked before any simulator."""
    records = source.records[: opts.count] if opts.count is not None else list(source.records)
    if not records:
        raise BadInput(f"{source.h5_path}: no episodes to replay")
    before = {r.episode_id: int(n) for r, n in zip(source.records, source.lengths(), strict=True)}
    dropped: list[dict[str, Any]] = []
    todo = []
    for r in records:
        if before[r.episode_id] == 0:
            dropped.append(_drop(r, 0, None, "no_actions", "the source episode has no actions to replay"))
        else:
            todo.append(r)
    if not todo:
        raise BadInput(f"{source.h5_path}: none of the {len(records)} episodes has actions to replay")
    check_selected(source, [r.episode_id for r in todo])  # the schema check, before any simulator
    return _Run(source, opts, records, todo, before, dropped, shard_plan(len(todo), opts.shard_size))


def _replay_shards(run: _Run, tmp: Path) -> _Assembler:
    """Every shard replayed by ManiSkill (on the executor's workers) and assembled into ``tmp``'s trajectory."""
    shard_root = tmp.resolve() / ".shards"  # absolute: a Ray worker does not run in this process's folder
    args = run.opts.maniskill_args()
    tasks = [
        ShardTask(i, _write_shard(run.source, run.shard(i), shard_root / f"{i:04d}"), args)
        for i in range(len(run.plan))
    ]
    asm = _Assembler(trajectory_paths(tmp)[0], run)
    ex = executor_for(run.opts.executor)
    label = ex.label()
    with bar(len(tasks), f"replay ({label})" if label else "replay", "shard") as b:
        opts = MapOptions(
            workers=min(run.opts.workers, len(tasks)), initializer=init_worker, on_done=lambda _: b.update(1)
        )
        results = ex.map(replay_shard, tasks, opts)
        try:
            for res in results:
                _check(res, run.shard(res.index), run.source, run.control_mode, tmp)
                asm.add(res, run.shard(res.index))
        finally:
            results.close()
            asm.close()
    if not asm.id_map:
        raise BadInput(
            f"{run.source.h5_path}: none of the {len(run.records)} episodes replayed successfully to "
            f"{run.control_mode} + {run.obs_mode}; nothing written (`keep_failed` keeps failed replays)"
        )
    shutil.rmtree(shard_root)
    return asm


@releases_claims
def replay_file(
    src: Path | str, out: Path | str, opts: ReplayOptions | None = None, force: bool = False
) -> ReplayResult:
    """Replay ``src`` through ManiSkill into ``out/trajectory.{h5,json}`` + ``out/manifest.json``.

    Episodes whose replay does not end in success are dropped (recorded in the manifest) unless
    ``opts.keep_failed``.
    """
    t0 = time.perf_counter()
    opts, out = opts or ReplayOptions(), Path(out)
    check_writable(out, force, [src])
    opts.check()
    with open_checked(src) as source:
        cm, om = source.control_mode or "?", source.obs_mode or "none"
        where = f"the source {source.h5_path} is in {cm} (obs {om})"
        check_modes(source.env_id, opts.control_mode, opts.obs_mode, source=where)  # before any simulator
        run = _plan(source, opts)
        executor_for(opts.executor).check_storage([out.parent])  # before any work: every node sees it
        with atomic_dir(out, force=force) as tmp:
            asm = _replay_shards(run, tmp)
            order = {r.episode_id: i for i, r in enumerate(run.records)}
            dropped = sorted(run.dropped + asm.dropped, key=lambda d: order[d["source_id"]])
            write_manifest(_manifest(run, asm.id_map, dropped, tmp, out), tmp / MANIFEST_FILE)
    h5_final, json_final = trajectory_paths(out)
    return ReplayResult(
        out=out,
        h5=h5_final,
        json=json_final,
        manifest=out / MANIFEST_FILE,
        episodes_in=len(run.records),
        converted=len(asm.id_map),
        dropped=dropped,
        id_map=asm.id_map,
        control_mode=run.control_mode,
        obs_mode=run.obs_mode,
        seconds=time.perf_counter() - t0,
        executor=executor_for(opts.executor).label(),
    )


class _Assembler:
    """Copies each shard's converted episodes into the final file: source order, renumbered 0..N-1."""

    def __init__(self, h5_out: Path, run: _Run):
        self.h5_out, self.source, self.before, self.keep_failed = (
            h5_out,
            run.source,
            run.before,
            run.opts.keep_failed,
        )
        self.control_mode, self.obs_mode = run.control_mode, run.obs_mode
        self.writer: ManiSkillWriter | None = None
        self.id_map: list[dict[str, Any]] = []
        self.dropped: list[dict[str, Any]] = []

    def add(self, res: ShardResult, shard_records: list[EpisodeRecord]) -> None:
        with ManiSkillSource(res.out_h5) as rs:
            if self.writer is None:  # env_info as ManiSkill's replay wrote it (new control/obs modes)
                desc = _desc(self.source, self.control_mode, self.obs_mode)
                self.writer = ManiSkillWriter(self.h5_out, rs.env_info, self.source.header.source_type, desc)
            for rec, new in _match(shard_records, rs.records):
                steps = self.before[rec.episode_id]
                if new is None:
                    why = "ManiSkill's replay wrote no episode for it: " + (
                        "; ".join(res.log) or "no message"
                    )
                    self.dropped.append(_drop(rec, steps, None, "not_recorded", why))
                elif not new.success and not self.keep_failed:
                    why = (
                        f"the replay in {self.control_mode} did not end in success "
                        "(ManiSkill's replay drops these; --keep-failed keeps them)"
                    )
                    self.dropped.append(_drop(rec, steps, new.elapsed_steps, "replay_failed", why))
                else:
                    new_id = len(self.id_map)
                    self.writer.copy_from(rs.h5, dataclasses.replace(new, origin=rec.origin), new_id)
                    self.id_map.append(
                        {
                            "episode_id": new_id,
                            "source_id": rec.episode_id,
                            "episode_seed": rec.episode_seed,
                            "steps_before": steps,
                            "steps_after": new.elapsed_steps,
                            "success": bool(new.success),
                        }
                    )
        shutil.rmtree(Path(res.out_h5).parent)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


def _drop(
    rec: EpisodeRecord, steps_before: int, steps_after: int | None, code: str, reason: str
) -> dict[str, Any]:
    return {
        "source_id": rec.episode_id,
        "episode_seed": rec.episode_seed,
        "reason_code": code,
        "reason": reason,
        "steps_before": steps_before,
        "steps_after": steps_after,
        "source_success": rec.success,
    }


def _check(
    res: ShardResult, shard_records: list[EpisodeRecord], source: ManiSkillSource, target: str, tmp: Path
) -> None:
    if res.error is not None or res.out_h5 is None:
        from demokit.ioerrors import output_of, write_error

        io = write_error(RuntimeError(res.error), output_of(tmp), tmp) if res.error else None
        if io is not None:  # the shard could not be written (a full disk): not the source's fault
            raise io
        first, last = shard_records[0].episode_id, shard_records[-1].episode_id
        raise BadInput(
            f"{source.h5_path}: ManiSkill's replay failed on episodes {first}-{last} ({source.env_id}, "
            f"from {source.control_mode} to {target}): {res.error}"
        )


def _manifest(
    run: _Run, id_map: list[dict[str, Any]], dropped: list[dict[str, Any]], folder: Path, final: Path
) -> Manifest:
    source, records, before, opts = run.source, run.records, run.before, run.opts
    args = opts.maniskill_args()
    body = ReplayManifest(
        env_id=source.env_id,
        source_control_mode=source.control_mode,
        source_obs_mode=source.obs_mode,
        control_mode=args["target_control_mode"] or source.control_mode,
        obs_mode=args["obs_mode"] or source.obs_mode,
        count=opts.count,
        keep_failed=opts.keep_failed,
        workers=opts.workers,
        shard_sizes=[len(r) for r in run.plan],
        maniskill_replay={"entry": REPLAY_ENTRY, "args": args},
        episode_seeds=[m["episode_seed"] for m in id_map],
        episodes_in=len(records),
        converted=len(id_map),
        dropped=dropped,
        id_map={
            "columns": "one entry per converted episode, by new episode id",
            **{k: [m[k] for m in id_map] for k in ID_MAP_KEYS},
        },
        lengths_before=_stats([before[r.episode_id] for r in records]),
        lengths_after=_stats([m["steps_after"] for m in id_map]),
        lengthened=sum(1 for m in id_map if m["steps_after"] > m["steps_before"]),
        shortened=sum(1 for m in id_map if m["steps_after"] < m["steps_before"]),
    )
    m = Manifest.of(body)
    m.inputs = [file_entry(source.h5_path, "source"), file_entry(source.json_path, "source_json")]
    m.add_parent(manifest_beside(source.h5_path))
    m.outputs = output_entries(folder, final)
    return m
