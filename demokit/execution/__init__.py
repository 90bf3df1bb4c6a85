"""The execution layer: one way to run parallel work, two executors.

``executor_for(spec)`` gives the ``Executor`` for an ``ExecutorSpec``: ``local`` (demokit's process pool, the
default; nothing to start) or ``ray`` (Ray tasks on the cluster at ``RAY_ADDRESS``; Ray is imported only
then, and a missing Ray is one line, exit 2). Both map a picklable function over tasks with results in task
order, so what a command assembles from them is byte-identical on either. This package imports nothing of
demokit's domain (only its error types and worker pool).
"""

from demokit.execution.base import EXECUTORS, LOCAL, Executor, ExecutorSpec, MapOptions, TaskFailed
from demokit.execution.choose import executor_for, ray_available, require_ray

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
