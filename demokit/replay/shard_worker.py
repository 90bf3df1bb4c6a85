"""One replay shard, run by ManiSkill's own replay tool (``mani_skill.trajectory.replay_trajectory``).

A shard is a small ManiSkill file (a contiguous slice of the source's episodes) in its own folder. The worker
builds ManiSkill's ``Args`` and calls its ``main``, which makes the envs, converts the actions
(``trajectory.utils.actions.conversion``), records with ``RecordEpisode`` and writes
``trajectory.<obs>.<control>.<backend>.h5`` beside the shard. Nothing here re-implements the replay.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
from pathlib import Path
from typing import Any

from demokit.sim import quiet_imports

# Lines of ManiSkill's replay output worth keeping (the rest is progress-bar chatter).
_KEEP = ("not replayed successfully", "does not exist", "Replayed ")


@dataclasses.dataclass
class ShardTask:
    index: int
    h5: str  # the shard's trajectory.h5
    args: dict[str, Any]  # fields of mani_skill.trajectory.replay_trajectory.Args, traj_path excepted


@dataclasses.dataclass
class ShardResult:
    index: int
    out_h5: str | None  # ManiSkill's output file, None when the replay raised
    log: list[str]
    error: str | None = None


def init_worker() -> None:
    """Pool initializer: ManiSkill's start-up warnings are not actionable here."""

    quiet_imports()


def replay_shard(task: ShardTask) -> ShardResult:
    """Run ManiSkill's replay ``main`` on one shard; its console output is captured, not printed."""
    init_worker()
    from mani_skill.trajectory import replay_trajectory

    args = replay_trajectory.Args(traj_path=task.h5, **task.args)
    buf = io.StringIO()
    try:
        with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
            replay_trajectory.main(args)
    except Exception as e:  # a ManiSkill refusal (unsupported conversion, bad mode): reported as one line
        msg = str(e).strip().splitlines()[0] if str(e).strip() else ""
        return ShardResult(task.index, None, _kept(buf), f"{type(e).__name__}: {msg}".rstrip(": "))
    folder = Path(task.h5).parent
    stem = Path(task.h5).stem
    outs = sorted(p for p in folder.glob(f"{stem}.*.h5"))
    if len(outs) != 1:
        return ShardResult(task.index, None, _kept(buf), f"ManiSkill's replay wrote {len(outs)} files")
    return ShardResult(task.index, str(outs[0]), _kept(buf))


def _kept(buf: io.StringIO) -> list[str]:
    lines = buf.getvalue().replace("\r", "\n").splitlines()
    return [ln.strip() for ln in lines if any(k in ln for k in _KEEP)]
