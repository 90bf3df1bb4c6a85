"""One run: its trainings in order and the evaluations of what they made, the one train-then-evaluate that
the main job (``pipeline/report_steps``) and a study (``study/work``) both use.

A ``RunSpec`` is plain data (a ``TrainConfig`` per stage, a ``RunEval`` per evaluation), so it pickles to a
Ray task or a child process as it is. A stage is done when its run folder has a manifest; an evaluation
when its report file exists; a run when every evaluation is done (then nothing is trained again, even where
its checkpoints are gone), or, with no evaluations, when every stage is. The caller says how evaluations
are scored (``score``: in this process, a child, one warm evaluator) and how two runs that share a stage
keep from training it twice (``lock``).
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Callable, Iterator
from pathlib import Path

from demokit.errors import DemokitError
from demokit.evaluation.evaluate import EvalConfig
from demokit.names import MANIFEST_FILE
from demokit.training.checkpoint import checkpoint_dirs
from demokit.training.trainer import TrainConfig, TrainResult, train_policy

LAST = "last"  # RunEval.checkpoint: the stage's last saved checkpoint


@contextlib.contextmanager
def _no_lock(name: str) -> Iterator[None]:
    yield


def _quiet(message: str) -> None:
    pass


Lock = Callable[[str], contextlib.AbstractContextManager[None]]


@dataclasses.dataclass(frozen=True)
class RunEval:
    """One evaluation of a run: ``settings`` (its policy: the stage's run folder) scored into ``out``.

    ``checkpoint`` None hands the run folder to the evaluator as it is (it takes the last checkpoint);
    ``LAST`` or a step picks that checkpoint's own folder. ``shared`` names an evaluation that several runs
    share (a source's own scores): it is done under that name's lock, before the run's own."""

    settings: EvalConfig
    out: Path
    checkpoint: int | str | None = None
    shared: str | None = None
    label: str = ""  # how a log line names it

    def is_done(self) -> bool:
        return self.out.is_file()

    def config(self) -> EvalConfig:
        """``settings`` with the policy this evaluation scores (a checkpoint resolved now, after training)."""
        if self.checkpoint is None:
            return self.settings
        stage = self.settings.policy
        found = dict(checkpoint_dirs(stage))
        step = max(found) if self.checkpoint == LAST and found else self.checkpoint
        if step not in found:
            raise DemokitError(f"{stage}: no checkpoint at step {step}")
        return dataclasses.replace(self.settings, policy=found[step])


@dataclasses.dataclass(frozen=True)
class StageOutcome:
    """A stage of a run after ``RunSpec.train``: trained now (with its result) or found done."""

    config: TrainConfig
    result: TrainResult | None  # None: it was done already


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """A run: ``stages`` trained in order (each later one fine-tunes from the one before: its
    ``init_from``), then ``evals`` scored."""

    name: str
    stages: tuple[TrainConfig, ...]
    evals: tuple[RunEval, ...] = ()

    @property
    def folder(self) -> Path:
        """The last stage's run folder: the run's policy."""
        return self.stages[-1].out

    def stage_done(self, stage: TrainConfig) -> bool:
        return (stage.out / MANIFEST_FILE).is_file()

    def is_trained(self) -> bool:
        return all(self.stage_done(st) for st in self.stages)

    def is_done(self) -> bool:
        return all(e.is_done() for e in self.evals) if self.evals else self.is_trained()

    def train(
        self,
        redo: bool = False,
        lock: Lock = _no_lock,
        upto: int | None = None,
        log: Callable[[str], None] = _quiet,
    ) -> list[StageOutcome]:
        """Each stage (the first ``upto`` only, if given) trained unless done (``redo``: trained again),
        under ``lock(its folder)``; ``log`` hears ``train <folder name>`` before each training."""
        outcomes = []
        for stage in self.stages[:upto]:
            with lock(str(stage.out)):
                if self.stage_done(stage) and not redo:
                    outcomes.append(StageOutcome(stage, None))
                    continue
                log(f"train {stage.out.name}")
                outcomes.append(StageOutcome(stage, train_policy(stage)))
        return outcomes

    def evaluate(
        self,
        score: Callable[[list[RunEval]], None],
        redo: bool = False,
        lock: Lock = _no_lock,
        shared_only: bool = False,
    ) -> list[RunEval]:
        """The evaluations not done yet (``redo``: all), handed to ``score``: the shared ones first, each
        group under its lock, then the run's own (unless ``shared_only``). Returns those handed on."""
        pending = [e for e in self.evals if redo or not e.is_done()]
        handed: list[RunEval] = []
        shared = [e for e in self.evals if e.shared]
        for name in dict.fromkeys(e.shared for e in shared):
            with lock(f"evaluate {name}"):  # another run may have scored it meanwhile
                group = [e for e in shared if e.shared == name and (redo or not e.is_done())]
                handed += _score(score, group)
        if not shared_only:
            handed += _score(score, [e for e in pending if not e.shared])
        return handed

    def train_and_evaluate(
        self,
        score: Callable[[list[RunEval]], None],
        lock: Lock = _no_lock,
        log: Callable[[str], None] = _quiet,
        evaluate: bool = True,
    ) -> list[StageOutcome] | None:
        """What the run lacks, trained and then (unless not ``evaluate``) evaluated; None when it was done
        already (nothing run), else each stage's outcome."""
        if self.is_done():
            return None
        outcomes = self.train(lock=lock, log=log)
        if evaluate:
            self.evaluate(score, lock=lock)
        return outcomes


def _score(score: Callable[[list[RunEval]], None], evals: list[RunEval]) -> list[RunEval]:
    if evals:
        score(evals)
    return evals
