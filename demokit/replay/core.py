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
- **A ledger of the conversion's fidelity** (``ledger.py``): per source episode, success before and after, the
  first state where the replay leaves the recording beyond ``ledger.DIVERGENCE_TOL_M`` and the largest
  deviation, from the two files' env states. A failed episode is retried once with ManiSkill's env-state replay
  where ManiSkill allows it (``retry_switch``), in shards that depend only on the failed episodes, so the output
  stays the same whatever the worker count (``assemble.py`` puts the final file together in source order).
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
from demokit.formats.maniskill.episode_copy import check_selected, copy_episodes, output_entries
from demokit.formats.maniskill.read import ManiSkillSource
from demokit.formats.maniskill.validate import open_checked
from demokit.ioerrors import output_of, write_error
from demokit.lengths import length_summary
from demokit.manifest import Manifest, file_entry, manifest_beside, process_command
from demokit.manifest_types import ReplayManifest
from demokit.names import LEDGER_FILE, MANIFEST_FILE, trajectory_paths
from demokit.outguard import releases_claims
from demokit.portable import write_manifest
from demokit.progress import bar
from demokit.replay.assemble import FIRST_TRY, Assembler, Target, drop_row
from demokit.replay.ledger import Ledger, LedgerRow, write_ledger
from demokit.replay.shard_worker import ShardResult, ShardTask, init_worker, replay_shard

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
    ledger: Path | None = None  # replay_ledger.json: what became of each source episode
    retry: str | None = None  # the ManiSkill switch failed episodes were retried with (None: no retry)
    retried: list[int] = dataclasses.field(default_factory=list)  # source ids of the retried episodes
    converted_on_retry: int = 0

    def line(self) -> str:
        """The one-line summary: the counts converted, retried and lost (with the first lost ids and why)."""
        why = ", ".join(f"{d['source_id']} ({d['reason_code']})" for d in self.dropped[:5])
        more = f" +{len(self.dropped) - 5} more" if len(self.dropped) > 5 else ""
        lost = f"{len(self.dropped)} lost" + (f": {why}{more}" if self.dropped else "")
        how = f" (with {self.retry}, {self.converted_on_retry} converted)" if self.retried else ""
        on = f" ({self.executor})" if self.executor else ""
        return (
            f"replay: {self.converted} of {self.episodes_in} episodes converted to "
            f"{self.control_mode} + {self.obs_mode}, {len(self.retried)} retried{how}, {lost} "
            f"in {self.seconds:.1f} s{on} -> {self.out}"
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


def retry_switch(source_control_mode: str, opts: ReplayOptions) -> str | None:
    """The switch of ManiSkill's replay ``Args`` a failed episode is retried with, None where there is no retry.

    ManiSkill's env-state replay, as far as its ``replay_cpu_sim`` allows: ``use_env_states`` (the recorded
    state set after every step) only where the control mode stays (it asserts so: a conversion changes how
    many steps reach a state); across control modes only ``use_first_env_state`` (the recorded first state set
    after the reset; ManiSkill 3.0.1 then saves the recorded second state as the first: README, Known
    limitations). A replay by env states already (``use_env_states``) has nothing to retry with.
    """
    if not opts.retry or opts.use_env_states:
        return None
    return "use_env_states" if opts.control_mode in (None, source_control_mode) else "use_first_env_state"


def _desc(src: ManiSkillSource, control_mode: str, obs_mode: str) -> str:
    return (
        f"demokit replay of {src.h5_path.name} (sha256 {src.sha256[:12]}) with {REPLAY_ENTRY} "
        f"to control_mode={control_mode}, obs_mode={obs_mode}"
    )


def _write_shard(src: ManiSkillSource, records: list[EpisodeRecord], folder: Path) -> str:
    folder.mkdir(parents=True)
    items = ((src.h5, r, None) for r in records)
    return str(copy_episodes(folder, src.env_info, items, src.header.source_type, "demokit replay shard"))


def _stats(lengths: list[int]) -> dict[str, Any]:
    s = length_summary(lengths)
    if not s.count:
        return {"episodes": 0, "total": 0}
    return {"episodes": s.count, **s.pick("total", "mean", "min", "max", digits=2)}


@dataclasses.dataclass(frozen=True)
class ReplayOptions:
    """What ``replay_file`` converts to and how: target modes (None keeps the source's), worker processes,
    the first ``count`` episodes only (as ManiSkill's ``--count``), ManiSkill's replay switches, whether a
    failed episode is retried once (``retry_switch``), and the executor the shards run on (the output bytes are
    the same on any)."""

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
    retry: bool = True
    command: str = dataclasses.field(default_factory=process_command)  # recorded in its manifest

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

    def target(self) -> Target:
        retry = retry_switch(self.source.control_mode, self.opts)
        desc = _desc(self.source, self.control_mode, self.obs_mode)
        return Target(self.control_mode, self.obs_mode, self.opts.keep_failed, retry, desc)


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
            dropped.append(drop_row(r, 0, None, "no_actions", "the source episode has no actions to replay"))
        else:
            todo.append(r)
    if not todo:
        raise BadInput(f"{source.h5_path}: none of the {len(records)} episodes has actions to replay")
    check_selected(source, [r.episode_id for r in todo])  # the schema check, before any simulator
    return _Run(source, opts, records, todo, before, dropped, shard_plan(len(todo), opts.shard_size))


def _replay_shards(run: _Run, tmp: Path) -> Assembler:
    """Every shard replayed by ManiSkill, the failed episodes retried once, assembled into ``tmp``'s trajectory."""
    target = run.target()
    asm = Assembler(trajectory_paths(tmp)[0], run.source, run.before, target)
    try:
        _replay_pass(run, asm, [run.shard(i) for i in range(len(run.plan))], FIRST_TRY, tmp)
        again = asm.to_retry(run.todo)
        if again and target.retry:  # shards of the failed episodes alone: the same for any worker count
            shards = [[again[k] for k in r] for r in shard_plan(len(again), run.opts.shard_size)]
            _replay_pass(run, asm, shards, target.retry, tmp)
        asm.finish()
    finally:
        asm.close()
    if not asm.id_map:
        raise BadInput(
            f"{run.source.h5_path}: none of the {len(run.records)} episodes replayed successfully to "
            f"{run.control_mode} + {run.obs_mode}; nothing written (`keep_failed` keeps failed replays)"
        )
    shutil.rmtree(tmp.resolve() / ".shards")
    return asm


def _replay_pass(
    run: _Run, asm: Assembler, shards: list[list[EpisodeRecord]], replay: str, tmp: Path
) -> None:
    """``shards`` replayed by ManiSkill on the executor's workers, each output handed to ``asm`` in order:
    ``replay`` is ``FIRST_TRY`` or the switch of ManiSkill's ``Args`` a retry sets."""
    root = tmp.resolve() / ".shards"  # absolute: a Ray worker does not run in this process's folder
    args = run.opts.maniskill_args()
    args, prefix = (args, "") if replay == FIRST_TRY else ({**args, replay: True}, "retry-")
    tasks = [
        ShardTask(i, _write_shard(run.source, recs, root / f"{prefix}{i:04d}"), args)
        for i, recs in enumerate(shards)
    ]
    ex = executor_for(run.opts.executor)
    label, what = ex.label(), "replay" if replay == FIRST_TRY else "retry"
    with bar(len(tasks), f"{what} ({label})" if label else what, "shard") as b:
        opts = MapOptions(
            workers=min(run.opts.workers, len(tasks)), initializer=init_worker, on_done=lambda _: b.update(1)
        )
        results = ex.map(replay_shard, tasks, opts)
        try:
            for res in results:
                _check(res, shards[res.index], run.source, run.control_mode, tmp)
                asm.add(res, shards[res.index], replay)
        finally:
            results.close()


def _ledger(run: _Run, asm: Assembler) -> Ledger:
    """The ledger's rows in source order: the replayed episodes' and those without actions (lost unreplayed)."""
    rows = {r.source_id: r for r in asm.rows(run.todo)}
    for d in run.dropped:
        rows[d["source_id"]] = LedgerRow(
            d["source_id"], d["episode_seed"], d["source_success"], 0, (), None, "lost", d["reason_code"]
        )
    return Ledger(tuple(rows[r.episode_id] for r in run.records), asm.target.retry)


@releases_claims
def replay_file(
    src: Path | str, out: Path | str, opts: ReplayOptions | None = None, force: bool = False
) -> ReplayResult:
    """Replay ``src`` through ManiSkill into ``out/trajectory.{h5,json}`` + ``out/manifest.json``.

    Episodes whose replay does not end in success are retried once (``retry_switch``) and, when that fails
    too, dropped (recorded in the manifest) unless ``opts.keep_failed``; ``out/replay_ledger.json`` says what
    became of each source episode (``ledger.py``).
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
            ledger = _ledger(run, asm)
            write_ledger(ledger, tmp / LEDGER_FILE)
            write_manifest(_manifest(run, asm.id_map, dropped, ledger, tmp, out), tmp / MANIFEST_FILE)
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
        ledger=out / LEDGER_FILE,
        retry=ledger.retry,
        retried=[r.source_id for r in ledger.rows if r.retried],
        converted_on_retry=ledger.counts()["converted_on_retry"],
    )


def _check(
    res: ShardResult, shard_records: list[EpisodeRecord], source: ManiSkillSource, target: str, tmp: Path
) -> None:
    if res.error is not None or res.out_h5 is None:
        io = write_error(RuntimeError(res.error), output_of(tmp), tmp) if res.error else None
        if io is not None:  # the shard could not be written (a full disk): not the source's fault
            raise io
        first, last = shard_records[0].episode_id, shard_records[-1].episode_id
        raise BadInput(
            f"{source.h5_path}: ManiSkill's replay failed on episodes {first}-{last} ({source.env_id}, "
            f"from {source.control_mode} to {target}): {res.error}"
        )


def _manifest(
    run: _Run,
    id_map: list[dict[str, Any]],
    dropped: list[dict[str, Any]],
    ledger: Ledger,
    folder: Path,
    final: Path,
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
        retry=ledger.retry,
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
        ledger=ledger.summary(),
    )
    m = Manifest.of(body, command=run.opts.command)
    m.inputs = [file_entry(source.h5_path, "source"), file_entry(source.json_path, "source_json")]
    m.add_parent(manifest_beside(source.h5_path))
    entry = file_entry(folder / LEDGER_FILE, "ledger")
    m.outputs = [*output_entries(folder, final), {**entry, "path": str(final / LEDGER_FILE)}]
    return m
