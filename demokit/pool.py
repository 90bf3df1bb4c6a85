"""A process pool shared by generation, replay, export and eval.

Each worker runs one simulator with one torch thread; results come back in task order, so the output is the
same whatever the worker count.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")

_THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def single_thread_worker() -> None:
    """Initializer for worker processes: one thread for torch and BLAS, so workers do not fight."""
    for v in _THREAD_VARS:
        os.environ[v] = "1"
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass


def _init(user_init: Callable[..., None] | None, args: tuple[Any, ...]) -> None:
    single_thread_worker()
    if user_init is not None:
        user_init(*args)


def ordered_map(
    fn: Callable[[T], R],
    tasks: Iterable[T],
    workers: int = 1,
    initializer: Callable[..., None] | None = None,
    initargs: tuple[Any, ...] = (),
) -> Iterator[R]:
    """Apply ``fn`` to each task and yield results in task order.

    ``workers <= 1`` runs in this process (no pickling, easy debugging); otherwise a spawn-context pool
    (SAPIEN and CUDA do not survive fork) runs them, one task at a time per worker.
    """
    if workers <= 1:
        if initializer is not None:
            initializer(*initargs)
        for t in tasks:
            yield fn(t)
        return
    ctx = mp.get_context("spawn")
    with ctx.Pool(workers, initializer=_init, initargs=(initializer, initargs)) as pool:
        yield from pool.imap(fn, tasks, chunksize=1)
