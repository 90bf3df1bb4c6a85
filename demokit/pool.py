"""A process pool shared by generation, replay, export and eval.

Each worker runs one simulator with one torch thread; results come back in task order, so the output is the
same whatever the worker count.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TypeVar

from demokit.children import die_with_parent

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


_FORK_ALLOWED = False


def allow_fork(allowed: bool = True) -> None:
    """Let ``fork_is_safe`` say yes in this process: the CLI allows it for the one-command processes of
    ``generate``, ``export`` and ``eval``; library callers (tests, the pipeline, notebooks) keep spawn unless
    they call this."""
    global _FORK_ALLOWED
    _FORK_ALLOWED = allowed


def fork_is_safe() -> bool:
    """Whether workers may be forked from this process.

    Forking skips each worker's 4 CPU-second import of torch and ManiSkill. It is safe only while this
    process holds no simulator (``demokit.sim.make_env`` was never called here: forked SAPIEN state hangs
    the workers), no CUDA context, and has been allowed to (``allow_fork``).
    """
    import sys

    if not _FORK_ALLOWED or "fork" not in mp.get_all_start_methods():
        return False
    sim = sys.modules.get("demokit.sim")
    if sim is not None and sim.ENV_BUILT:
        return False
    torch = sys.modules.get("torch")
    return torch is None or not torch.cuda.is_initialized()


def _init(parent: int, user_init: Callable[..., None] | None, args: tuple[Any, ...]) -> None:

    die_with_parent(parent)  # a worker ends with this process, also when it is SIGKILLed
    # a forked worker inherits the parent's Python signal handlers (generate's clean-stop handler):
    # workers must die on SIGTERM and leave SIGINT to the parent, as spawned ones do
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    single_thread_worker()
    if user_init is not None:
        user_init(*args)


def ordered_map(
    fn: Callable[[T], R],
    tasks: Iterable[T],
    workers: int = 1,
    initializer: Callable[..., None] | None = None,
    initargs: tuple[Any, ...] = (),
    start_method: str = "spawn",
) -> Iterator[R]:
    """Apply ``fn`` to each task and yield results in task order.

    ``workers <= 1`` runs in this process (no pickling, easy debugging); otherwise a pool runs them, one
    task at a time per worker. The default ``spawn`` is always safe (SAPIEN and CUDA do not survive fork);
    ``fork`` (see ``fork_is_safe``) saves the workers' imports where this process built no simulator.
    """
    if workers <= 1:
        if initializer is not None:
            initializer(*initargs)
        for t in tasks:
            yield fn(t)
        return
    ctx = mp.get_context(start_method)
    pool = ctx.Pool(workers, initializer=_init, initargs=(os.getpid(), initializer, initargs))
    done = False
    try:
        yield from pool.imap(fn, tasks, chunksize=1)
        done = True
    finally:
        # done: the workers exit on their own, running their clean-ups (a worker's tqdm lock is a named
        # semaphore: killed by terminate(), it was reported as "leaked" by resource_tracker at exit)
        pool.close() if done else pool.terminate()
        pool.join()
