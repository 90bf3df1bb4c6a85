"""The state of one generation run: its seeds, its attempt log and counts, and why it stopped.

Seeds follow demokit.seeds: ``seed`` upward, skipping the reserved ones; a failed attempt consumes its
seed. A resumed run continues the earlier run's seed stream after its last attempted seed.
"""

from __future__ import annotations

import dataclasses
from itertools import islice
from pathlib import Path
from typing import Any

from demokit.errors import BadInput
from demokit.experts.generation_params import GenerationParams, PreviousRun
from demokit.experts.generation_worker import Attempt, LoggedAttempt
from demokit.seeds import free_seeds

BLOCK = 8  # seeds per freshly built scene (see worker.iter_block); changing it changes the output bytes
EXIT_SHORT = 1  # stopped at max_attempts with fewer than n successes (the output is still written)

DONE, MAX_ATTEMPTS, INTERRUPTED, ALREADY_COMPLETE = "done", "max_attempts", "interrupted", "already complete"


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
            DONE: "",
            ALREADY_COMPLETE: " (already complete; nothing to do)",
            MAX_ATTEMPTS: f" - stopped at `max_attempts` {self.attempts} with fewer than `n`",
            INTERRUPTED: " - interrupted; the finished episodes are written, rerun with `resume`",
        }[self.stopped]
        return f"{head} ({rate:.0%} success, {self.wall_time_s:.1f} s){tail}"


@dataclasses.dataclass
class GenerationRun:
    """One run's seeds, attempt log, counts and stop reason (the earlier run's attempts included)."""

    params: GenerationParams
    previous: PreviousRun | None
    new_seeds: list[int]  # the seeds this run may still attempt, in order
    skipped: list[int]  # reserved seeds inside the attempted range
    log: list[LoggedAttempt] = dataclasses.field(default_factory=list)
    successes: int = 0
    failures: int = 0
    stopped: str = MAX_ATTEMPTS
    exit_code: int = EXIT_SHORT

    @classmethod
    def plan(
        cls, params: GenerationParams, previous: PreviousRun | None, reserved: set[int]
    ) -> GenerationRun:
        """The run with its seeds allocated: the earlier run's attempts, then free seeds up to max_attempts."""

        done = list(previous.attempt_log) if previous else []
        start = done[-1].seed + 1 if done else params.seed
        new_seeds = list(islice(free_seeds(start, reserved), params.max_attempts - len(done)))
        first = done[0].seed if done else (new_seeds[0] if new_seeds else params.seed)
        last = new_seeds[-1] if new_seeds else done[-1].seed
        skipped = sorted(s for s in reserved if first <= s <= last)
        ok = sum(1 for a in done if a.success)
        return cls(params, previous, new_seeds, skipped, done, ok, len(done) - ok)

    @property
    def attempts(self) -> int:
        return len(self.log)

    @property
    def earlier_attempts(self) -> int:
        return len(self.previous.attempt_log) if self.previous else 0

    @property
    def reached_n(self) -> bool:
        return self.successes >= self.params.n

    def blocks(self) -> list[list[tuple[int, int]]]:
        """(index, seed) blocks from the block holding the first new attempt to the last new seed.

        A resumed run re-runs the earlier attempts of that block (for the scene's history) without keeping them.
        """
        seeds = [a.seed for a in self.log[: self.earlier_attempts]] + self.new_seeds
        start = (self.earlier_attempts // BLOCK) * BLOCK
        indexed = list(enumerate(seeds))[start:]
        return [indexed[i : i + BLOCK] for i in range(0, len(indexed), BLOCK)]

    def is_rerun(self, att: Attempt) -> bool:
        """Whether ``att`` is an earlier run's attempt, re-run only for its block's history."""
        return att.index < self.earlier_attempts

    def check_rerun(self, att: Attempt) -> None:
        """A re-run attempt must reproduce the earlier run's outcome."""

        logged = self.log[att.index]
        if (att.success, att.steps) != (logged.success, logged.steps):
            raise BadInput(
                f"`resume`: seed {att.seed} did not reproduce the earlier run's episode "
                f"(success {att.success} / {att.steps} steps, logged {logged.success} / {logged.steps}); "
                "the simulator or expert changed: start over with `force`"
            )

    def record(self, att: Attempt) -> None:
        """Count and log one new attempt; a run that reaches n is done."""
        if att.success:
            self.successes += 1
        else:
            self.failures += 1
        self.log.append(att.log())
        self.check_done()

    def check_done(self) -> bool:
        """Whether the run has its n successes (and then stops as done)."""
        if self.reached_n:
            self.stopped, self.exit_code = DONE, 0
        return self.reached_n

    def interrupt(self, exit_code: int) -> None:
        self.stopped, self.exit_code = INTERRUPTED, exit_code

    def progress_text(self) -> str:
        tried = self.successes + self.failures
        return f"ok {self.successes}/{self.params.n}, {self.successes / max(tried, 1):.0%} success"

    def result(self, out: Path, wall_time_s: float) -> GenerationResult:
        return GenerationResult(
            out, self.params.n, self.successes, self.attempts, self.reached_n, self.stopped, wall_time_s,
            self.exit_code,
        )  # fmt: skip
