"""The Ray executor: each task is a Ray task (``num_cpus``/``num_gpus`` as asked, ``max_retries`` when its worker
dies) on the cluster at ``RAY_ADDRESS``; with none set, a local Ray starts for the run and says so on stderr.

Results come back in task order (tasks finish in any order), at most ``workers`` tasks in flight. A Ray worker
process is reused across tasks: the initializer runs once per process (one simulator per process, one torch
thread), as in the local pool. Tasks write only into the temporary sibling the driver made, on storage every
node sees (``check_storage``), so a retried task rewrites its own files and a stopped run leaves nothing.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, TypeVar

import ray
from ray import exceptions as rex

from demokit.envvars import demokit_vars
from demokit.errors import BadInput, Unavailable
from demokit.execution.base import ExecutorSpec, MapOptions, TaskFailed
from demokit.execution.storage import SHARED_HINT, driver_probes, file_stamp, probe_folders
from demokit.pool import single_thread_worker

T = TypeVar("T")
R = TypeVar("R")

# the driver's environment that Ray workers need to import and run demokit the same way
PASSED_ENV = (
    "PYTHONPATH",
    "HF_HUB_OFFLINE",
    "HF_DATASETS_OFFLINE",
    "HF_HOME",
    "HF_LEROBOT_HOME",
    "MS_ASSET_DIR",
)
WAIT_S = 1.0  # ray.wait's timeout: the driver's signal handlers run at least this often
STOP_WAIT_S = 60.0  # how long a stopped map waits for its cancelled tasks to be gone
PROBE_WAIT_S = 300.0

_ready: list[bytes] = []  # in a worker process: the pickled (initializer, initargs) that last ran here


def demokit_task(
    fn: Callable[[Any], Any], initializer: Callable[..., None] | None, initargs: tuple, task: Any
):
    """One task in a Ray worker (its process title is ``ray::demokit_task`` while it runs)."""
    import pickle

    key = pickle.dumps((initializer, initargs))
    if key not in _ready:
        single_thread_worker()
        if initializer is not None:
            initializer(*initargs)
        _ready[:] = [key]
    return fn(task)


_AUTH_LOGGER = "ray._private.authentication.authentication_token_setup"


def _token_notice(record: logging.LogRecord) -> bool:
    """Drop Ray's notice that token authentication is on (its default): not news, and not one line."""
    return not record.getMessage().startswith("Token authentication is enabled")


def _passed_env() -> dict[str, str]:
    env = {k: os.environ[k] for k in PASSED_ENV if k in os.environ}
    env.update(demokit_vars())
    return env


def connect() -> None:
    """``ray.init`` on the cluster at ``RAY_ADDRESS``, else a local Ray started now (one line on stderr)."""
    if ray.is_initialized():
        return
    address = os.environ.get("RAY_ADDRESS") or None
    logging.getLogger(_AUTH_LOGGER).addFilter(_token_notice)
    kw: dict[str, Any] = {
        "runtime_env": {"env_vars": _passed_env()},
        "log_to_driver": False,
        "logging_level": logging.WARNING,
    }
    if address is None:
        # a Ray of our own, like the local pool: workers at this process's priority (Ray's default nice 15
        # starves them on a busy machine)
        os.environ.setdefault("RAY_worker_niceness", "0")
        ray.init(address="local", include_dashboard=False, **kw)
        cpus = int(ray.cluster_resources().get("CPU", 0))
        print(
            f"demokit: RAY_ADDRESS is not set: started a local Ray on this machine ({cpus} CPUs); "
            "set RAY_ADDRESS to run on a cluster",
            file=sys.stderr,
        )
        return
    try:
        ray.init(address=address, **kw)
    except (ConnectionError, RuntimeError) as e:
        raise Unavailable(
            f"RAY_ADDRESS {address}: no Ray cluster answers there ({str(e).splitlines()[0] if str(e) else e}); "
            "start one (`ray start` on each node) or unset RAY_ADDRESS for a local Ray"
        ) from None


def alive_nodes() -> list[dict[str, Any]]:
    return [n for n in ray.nodes() if n.get("Alive")]


class RayExecutor:
    kind = "ray"

    def __init__(self, spec: ExecutorSpec) -> None:
        self.spec = spec

    def in_process(self, workers: int) -> bool:
        return False

    def label(self) -> str:
        connect()
        n = len(alive_nodes())
        return f"ray: {n} node{'s' if n != 1 else ''}"

    def map(self, fn: Callable[[T], R], tasks: Sequence[T], opts: MapOptions) -> Iterator[R]:
        connect()
        tasks = list(tasks)
        remote = ray.remote(demokit_task).options(
            num_cpus=opts.num_cpus,
            num_gpus=opts.num_gpus,
            max_retries=self.spec.max_retries,
            retry_exceptions=False,  # an exception is the task's own answer (a bug, a refusal): not retried
        )
        flight: dict[Any, int] = {}  # object ref -> task index
        done: dict[int, Any] = {}
        submitted = finished = 0
        try:
            for want in range(len(tasks)):
                while want not in done:
                    while submitted < len(tasks) and len(flight) < max(1, opts.workers):
                        ref = remote.remote(fn, opts.initializer, opts.initargs, tasks[submitted])
                        flight[ref] = submitted
                        submitted += 1
                    ready, _ = ray.wait(list(flight), num_returns=1, timeout=WAIT_S)
                    for ref in ready:
                        i = flight.pop(ref)
                        done[i] = self._result(ref, i)
                        finished += 1
                        if opts.on_done is not None:
                            opts.on_done(finished)
                yield done.pop(want)
        finally:
            _stop(list(flight))

    def _result(self, ref: Any, index: int) -> Any:
        try:
            return ray.get(ref)
        except rex.RayTaskError as e:
            cause = getattr(e, "cause", None)
            if isinstance(cause, Exception):
                raise cause from None
            raise
        except (rex.WorkerCrashedError, rex.NodeDiedError, rex.ObjectLostError, rex.ActorDiedError) as e:
            raise TaskFailed(
                f"task {index}: its Ray worker died {self.spec.max_retries + 1} times "
                f"({type(e).__name__}); the output was not written"
            ) from None

    def actors(self, cls: type, args: list[tuple], num_cpus: float = 1, num_gpus: float = 0) -> RayActors:
        """Long-lived workers: one Ray actor of ``cls`` per ``args`` entry (``start_actors``)."""
        return start_actors(cls, args, num_cpus, num_gpus)

    def check_storage(self, outputs: Iterable[Path], inputs: Iterable[Path] = ()) -> None:
        """A task on every alive node reads the driver's probe, writes one of its own and finds the inputs
        (``storage``); the first node that cannot is one line (``BadInput``)."""
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        connect()
        nodes = alive_nodes()
        probe = ray.remote(probe_folders)
        files = {str(Path(p).resolve()): file_stamp(p) for p in inputs}
        with driver_probes(outputs) as (paths, token):
            refs = [
                probe.options(
                    num_cpus=0,
                    max_retries=0,
                    scheduling_strategy=NodeAffinitySchedulingStrategy(n["NodeID"], soft=False),
                ).remote(paths, token, files)
                for n in nodes
            ]
            try:
                answers = ray.get(refs, timeout=PROBE_WAIT_S)
            except rex.GetTimeoutError:
                raise BadInput(f"Ray: the storage check got no answer in {PROBE_WAIT_S:.0f} s") from None
        for node, why in zip(nodes, answers, strict=True):
            if why is not None:
                raise BadInput(f"Ray node {node.get('NodeManagerAddress', '?')}: {why}; {SHARED_HINT}")


class RayActors:
    """Ray actors of one class, one per worker process (started once, kept for the whole run), called by
    index; each actor answers its calls in the order they were made."""

    def __init__(self, handles: list[Any]) -> None:
        self.handles = handles

    def submit(self, index: int, method: str, *args: Any) -> Any:
        return getattr(self.handles[index], method).remote(*args)

    def get(self, refs: Sequence[Any]) -> list[Any]:
        try:
            return ray.get(list(refs))
        except rex.RayTaskError as e:
            cause = getattr(e, "cause", None)
            if isinstance(cause, Exception):
                raise cause from None
            raise
        except rex.RayActorError as e:
            raise TaskFailed(f"a Ray actor died ({type(e).__name__}); the run stopped") from None

    def close(self) -> None:
        for h in self.handles:
            with contextlib.suppress(Exception):
                ray.kill(h, no_restart=True)
        self.handles = []


def start_actors(cls: type, args: list[tuple], num_cpus: float = 1, num_gpus: float = 0) -> RayActors:
    """One actor of ``cls`` per ``args`` entry, each holding ``num_cpus``/``num_gpus`` while it lives; refused in
    one line where the cluster could never place them all (they would wait for ever)."""
    connect()
    cpus = ray.cluster_resources().get("CPU", 0)
    if len(args) * num_cpus > cpus:
        raise BadInput(
            f"`envs` {len(args)}: the Ray cluster has {cpus:g} CPUs, {num_cpus:g} per env; give at most "
            f"{int(cpus // num_cpus)}"
        )
    remote = ray.remote(cls).options(num_cpus=num_cpus, num_gpus=num_gpus, max_restarts=0)
    return RayActors([remote.remote(*a) for a in args])


def _stop(refs: list[Any]) -> None:
    """Cancel the tasks still in flight (their workers are killed) and wait until none can write."""
    if not refs:
        return
    for ref in refs:
        with contextlib.suppress(Exception):  # already finished, or its owner gone: nothing left to stop
            ray.cancel(ref, force=True)
    ray.wait(refs, num_returns=len(refs), timeout=STOP_WAIT_S)
