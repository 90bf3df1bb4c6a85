"""The execution layer: one way to run parallel work, two executors.

``executor_for(spec)`` gives the ``Executor`` for an ``ExecutorSpec``: ``local`` (demokit's process pool, the
default; nothing to start) or ``ray`` (Ray tasks on the cluster at ``RAY_ADDRESS``; Ray is imported only
then, and a missing Ray is one line, exit 2). Both map a picklable function over tasks with results in task
order, so what a command assembles from them is byte-identical on either. This package imports nothing of
demokit's domain (only its error types and worker pool).
"""

from __future__ import annotations

import importlib.util
import sys

from demokit.errors import Unavailable
from demokit.execution.base import EXECUTORS, LOCAL, Executor, ExecutorSpec, MapOptions, TaskFailed

_executors: dict[ExecutorSpec, Executor] = {}


def ray_available() -> bool:
    """Whether Ray can be imported here (without importing it)."""
    if "ray" in sys.modules:
        return sys.modules["ray"] is not None
    return importlib.util.find_spec("ray") is not None


def require_ray() -> None:
    if not ray_available():
        raise Unavailable(
            "`executor` ray: Ray is not installed here; install the extra: pip install 'demokit[ray]'"
        )


def executor_for(spec: ExecutorSpec | None = None) -> Executor:
    """The executor of ``spec`` (local when None), one per process."""
    spec = spec or LOCAL
    if spec not in _executors:
        if spec.kind == "local":
            from demokit.execution.local import LocalExecutor

            _executors[spec] = LocalExecutor()
        else:
            require_ray()
            from demokit.execution.ray_executor import RayExecutor

            _executors[spec] = RayExecutor(spec)
    return _executors[spec]


__all__ = [
    "EXECUTORS",
    "LOCAL",
    "Executor",
    "ExecutorSpec",
    "MapOptions",
    "TaskFailed",
    "executor_for",
    "ray_available",
    "require_ray",
]
