"""The local executor: demokit's process pool (``demokit.pool``) on this machine. One simulator and one torch
thread per worker process; ``workers <= 1`` runs in this process; nothing to start, nothing to check."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import TypeVar

from demokit.execution.base import MapOptions
from demokit.pool import ordered_map

T = TypeVar("T")
R = TypeVar("R")


class LocalExecutor:
    kind = "local"

    def map(self, fn: Callable[[T], R], tasks: Sequence[T], opts: MapOptions) -> Iterator[R]:

        results = ordered_map(fn, tasks, opts.workers, opts.initializer, opts.initargs, opts.start_method)
        try:
            for n, res in enumerate(results, start=1):
                if opts.on_done is not None:
                    opts.on_done(n)
                yield res
        finally:
            results.close()  # a stopped run terminates the pool's workers (pool.ordered_map)

    def in_process(self, workers: int) -> bool:
        return workers <= 1

    def check_storage(self, outputs: Iterable[Path], inputs: Iterable[Path] = ()) -> None:
        """This machine's workers see what this process sees."""

    def label(self) -> str:
        return ""
