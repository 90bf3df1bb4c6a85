"""Choosing the executor of an ``ExecutorSpec`` (one per process), and whether Ray is there."""

from __future__ import annotations

import importlib.util
import sys

from demokit.errors import Unavailable
from demokit.execution.base import LOCAL, Executor, ExecutorSpec
from demokit.execution.local import LocalExecutor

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
            _executors[spec] = LocalExecutor()
        else:
            require_ray()
            from demokit.execution.ray_executor import RayExecutor

            _executors[spec] = RayExecutor(spec)
    return _executors[spec]
