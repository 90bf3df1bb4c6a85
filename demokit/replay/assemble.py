"""The final trajectory of a replay, put together from ManiSkill's shard outputs, and its ledger rows.

Every shard output is judged episode by episode as it comes (success, steps, the deviation of its env states
from the recorded ones: ``ledger.deviation``). An episode whose replay did not end in success is retried once
(``Target.retry``) when the replay allows it; its retry's output is what the final file holds. Episodes are
copied in source order and renumbered 0..N-1: a shard is copied as soon as no episode before it awaits a
retry, so a replay without failures streams its shards into the final file as before (and writes the same
bytes), and only the shards from the first failure on wait for the retries.
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path
from typing import Any

from demokit.episode import EpisodeRecord
from demokit.formats.maniskill.read import ManiSkillSource
from demokit.formats.maniskill.write import ManiSkillWriter
from demokit.replay.ledger import Attempt, LedgerRow, deviation
from demokit.replay.shard_worker import ShardResult

FIRST_TRY = "actions"  # an attempt that replays the recorded actions (ManiSkill's default replay)


@dataclasses.dataclass(frozen=True)
class Target:
    """What the replay converts to, whether failed replays are kept, and the ManiSkill switch a failed
    episode is retried with (None: no retry); ``desc`` is the final file's ``source_desc``."""

    control_mode: str
    obs_mode: str
    keep_failed: bool
    retry: str | None
    desc: str


@dataclasses.dataclass(frozen=True)
class _Found:
    """Where one attempt's converted episode is: ManiSkill's output file and the episode's record there."""

    h5: str
    record: EpisodeRecord


def match(shard_records: list[EpisodeRecord], replayed: list[EpisodeRecord]):
    """Pair source records with ManiSkill's output records, in order, by reset seed."""
    j = 0
    for rec in shard_records:
        if j < len(replayed) and replayed[j].episode_seed == rec.episode_seed:
            yield rec, replayed[j]
            j += 1
        else:
            yield rec, None


def drop_row(
    rec: EpisodeRecord, steps_before: int, steps_after: int | None, code: str, reason: str
) -> dict[str, Any]:
    """One entry of the manifest's ``dropped``: a source episode the output does not hold, and why."""
    return {
        "source_id": rec.episode_id,
        "episode_seed": rec.episode_seed,
        "reason_code": code,
        "reason": reason,
        "steps_before": steps_before,
        "steps_after": steps_after,
        "source_success": rec.success,
    }


class Assembler:
    """Judges shard outputs, asks for retries, and copies the kept episodes into the final file."""

    def __init__(self, h5_out: Path, source: ManiSkillSource, before: dict[int, int], target: Target):
        self.h5_out, self.source, self.before, self.target = h5_out, source, before, target
        self.writer: ManiSkillWriter | None = None
        self.id_map: list[dict[str, Any]] = []
        self.dropped: list[dict[str, Any]] = []
        self.tries: dict[int, list[Attempt]] = {}
        self.found: dict[int, _Found] = {}  # source id -> where its last attempt's episode is
        self.logs: dict[int, list[str]] = {}  # source id -> ManiSkill's kept lines of its last attempt
        self.pending: list[tuple[Path, list[EpisodeRecord]]] = []  # first-try shards not copied yet
        self.retry_dirs: list[Path] = []

    def add(self, res: ShardResult, shard_records: list[EpisodeRecord], replay: str = FIRST_TRY) -> None:
        """One shard output of ``replay`` (a first try, or a retry with that ManiSkill switch), judged."""
        with ManiSkillSource(res.out_h5) as rs:
            if self.writer is None:  # env_info as ManiSkill's replay wrote it (new control/obs modes)
                self.writer = ManiSkillWriter(
                    self.h5_out, rs.env_info, self.source.header.source_type, self.target.desc
                )
            for rec, new in match(shard_records, rs.records):
                self.tries.setdefault(rec.episode_id, []).append(self._attempt(replay, rec, rs, new))
                self.logs[rec.episode_id] = res.log
                if new is not None:
                    self.found[rec.episode_id] = _Found(str(res.out_h5), new)
                else:
                    self.found.pop(rec.episode_id, None)
        folder = Path(res.out_h5).parent
        if replay != FIRST_TRY:
            self.retry_dirs.append(folder)
            return
        self.pending.append((folder, shard_records))
        if not any(self._awaits_retry(r) for _, recs in self.pending for r in recs):
            self._copy_pending()

    def _attempt(
        self, replay: str, rec: EpisodeRecord, rs: ManiSkillSource, new: EpisodeRecord | None
    ) -> Attempt:
        if new is None:
            return Attempt(replay, None, None, None)
        recorded = self.source.h5[self.source.group_name(rec.episode_id)]
        replayed = rs.h5[rs.group_name(new.episode_id)]
        both = "env_states" in recorded and "env_states" in replayed
        dev = deviation(recorded["env_states"], replayed["env_states"]) if both else None
        return Attempt(replay, bool(new.success), int(new.elapsed_steps), dev)

    def _awaits_retry(self, rec: EpisodeRecord) -> bool:
        tries = self.tries[rec.episode_id]
        return self.target.retry is not None and len(tries) == 1 and not tries[0].success

    def to_retry(self, records: list[EpisodeRecord]) -> list[EpisodeRecord]:
        """The episodes of ``records`` whose first try failed, when the replay retries."""
        return [r for r in records if r.episode_id in self.tries and self._awaits_retry(r)]

    def finish(self) -> None:
        """Every shard copied (after the retries), ManiSkill's outputs removed, the final file closed."""
        self._copy_pending()
        for folder in self.retry_dirs:
            shutil.rmtree(folder)
        self.retry_dirs = []
        self.close()

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()

    def _copy_pending(self) -> None:
        opened: dict[str, ManiSkillSource] = {}
        try:
            for folder, records in self.pending:
                for rec in records:
                    self._place(rec, opened)
                for h5 in [h for h in opened if Path(h).parent == folder]:
                    opened.pop(h5).close()
                shutil.rmtree(folder)
        finally:
            for rs in opened.values():
                rs.close()
        self.pending = []

    def _place(self, rec: EpisodeRecord, opened: dict[str, ManiSkillSource]) -> None:
        """The episode's last attempt copied into the final file, or its drop recorded."""
        last, found, steps = (
            self.tries[rec.episode_id][-1],
            self.found.get(rec.episode_id),
            self.before[rec.episode_id],
        )
        if found is None:
            why = "ManiSkill's replay wrote no episode for it: " + (
                "; ".join(self.logs[rec.episode_id]) or "no message"
            )
            self.dropped.append(drop_row(rec, steps, None, "not_recorded", why + self._retried(rec)))
            return
        if not last.success and not self.target.keep_failed:
            why = (
                f"the replay in {self.target.control_mode} did not end in success{self._retried(rec)} "
                "(ManiSkill's replay drops these; --keep-failed keeps them)"
            )
            self.dropped.append(drop_row(rec, steps, found.record.elapsed_steps, "replay_failed", why))
            return
        if found.h5 not in opened:
            opened[found.h5] = ManiSkillSource(found.h5)
        new_id = len(self.id_map)
        assert self.writer is not None
        self.writer.copy_from(
            opened[found.h5].h5, dataclasses.replace(found.record, origin=rec.origin), new_id
        )
        self.id_map.append(
            {
                "episode_id": new_id,
                "source_id": rec.episode_id,
                "episode_seed": rec.episode_seed,
                "steps_before": steps,
                "steps_after": found.record.elapsed_steps,
                "success": bool(found.record.success),
            }
        )

    def _retried(self, rec: EpisodeRecord) -> str:
        tries = self.tries[rec.episode_id]
        return f", nor did its retry with {tries[-1].replay}" if len(tries) > 1 else ""

    def rows(self, records: list[EpisodeRecord]) -> list[LedgerRow]:
        """The ledger rows of the replayed ``records`` (after ``finish``), in their order."""
        new_ids = {m["source_id"]: m["episode_id"] for m in self.id_map}
        codes = {d["source_id"]: d["reason_code"] for d in self.dropped}
        out = []
        for rec in records:
            tries = tuple(self.tries[rec.episode_id])
            new_id = new_ids.get(rec.episode_id)
            out.append(
                LedgerRow(
                    source_id=rec.episode_id,
                    episode_seed=rec.episode_seed,
                    success_before=rec.success,
                    steps_before=self.before[rec.episode_id],
                    attempts=tries,
                    episode_id=new_id,
                    outcome=_outcome(new_id, tries),
                    reason_code=codes.get(rec.episode_id),
                )
            )
        return out


def _outcome(new_id: int | None, tries: tuple[Attempt, ...]) -> str:
    if new_id is None:
        return "lost"
    if not tries[-1].success:
        return "kept_failed"
    return "converted_on_retry" if len(tries) > 1 else "converted"
