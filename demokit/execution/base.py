"""The execution layer's types: what to run on (``ExecutorSpec``), how to map (``MapOptions``) and the
``Executor`` protocol both executors follow. Nothing here knows about demos, simulators or datasets."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, Protocol, TypeVar

from demokit.errors import BadInput, DemokitError

T = TypeVar("T")
R = TypeVar("R")

EXECUTORS = ("local", "ray")


@dataclasses.dataclass(frozen=True)
class ExecutorSpec:
    """Where parallel work runs: ``local`` (a process pool on this machine, the default) or ``ray`` (tasks on
    the Ray cluster at ``RAY_ADDRESS``, else a local Ray started for the run). ``max_retries``: how many times
    Ray runs a task again when its worker process or node dies. None of it changes the output bytes."""

    kind: str = "local"
    max_retries: int = 3

    def __post_init__(self) -> None:
        if self.kind not in EXECUTORS:
            raise BadInput(f"`executor` {self.kind!r}: choose one of {', '.join(EXECUTORS)}")
        if self.max_retries < 0:
            raise BadInput(f"`max_retries` {self.max_retries}: give 0 or more")


LOCAL = ExecutorSpec()


@dataclasses.dataclass(frozen=True)
class MapOptions:
    """How ``Executor.map`` runs ``fn`` over the tasks.

    ``workers``: tasks running at once (local: processes; ray: tasks in flight); ``initializer(*initargs)``
    runs once in each worker process before its first task (one env per process); ``start_method`` is the
    local pool's (``spawn`` or ``fork``); ``num_cpus``/``num_gpus`` are each Ray task's resources;
    ``on_done(n)`` is called with the count of finished tasks each time one finishes.
    """

    workers: int = 1
    initializer: Callable[..., None] | None = None
    initargs: tuple[Any, ...] = ()
    start_method: str = "spawn"
    num_cpus: float = 1
    num_gpus: float = 0
    on_done: Callable[[int], None] | None = None


class TaskFailed(DemokitError):
    """A task could not finish on the executor (its worker died more often than retries allow)."""


class Executor(Protocol):
    """Runs a picklable function over tasks; results come back in task order whatever finishes first, so an
    output assembled from them does not depend on the executor, the worker count or the nodes."""

    kind: str

    def map(self, fn: Callable[[T], R], tasks: Sequence[T], opts: MapOptions) -> Iterator[R]:
        """``fn(task)`` for each task, yielded in task order; ``close()`` on the iterator stops the tasks
        still running and returns once none of them can write anything more."""
        ...

    def in_process(self, workers: int) -> bool:
        """Whether ``map`` with ``workers`` runs the tasks in this process (no pickling)."""
        ...

    def check_storage(self, outputs: Iterable[Path], inputs: Iterable[Path] = ()) -> None:
        """Raise ``BadInput`` (one line) unless every worker can see and write each folder of ``outputs`` and
        sees each file of ``inputs`` as this process does."""
        ...

    def label(self) -> str:
        """What the run's progress bar and summary line add: empty locally, the node count on Ray."""
        ...
