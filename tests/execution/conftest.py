"""The two-node Ray cluster every Ray test runs on (one per test session)."""

from __future__ import annotations

import os

import pytest
from ray_cluster import AUTH_ENV, start_cluster, wait_nodes


@pytest.fixture(scope="session")
def ray_cluster():
    """A real local Ray cluster of two nodes (``ray start --head --num-cpus 1`` and ``ray start --address ...
    --num-cpus 1``, each its own raylet, on 127.0.0.1); the tests reach it through ``RAY_ADDRESS``. At the end
    the driver disconnects and both nodes stop."""
    saved = {k: os.environ.get(k) for k in ("RAY_ADDRESS", *AUTH_ENV)}
    cluster = start_cluster()
    os.environ.update({"RAY_ADDRESS": cluster.address, **AUTH_ENV})
    try:
        from demokit.execution.ray_executor import connect

        connect()
        wait_nodes(2)
        yield cluster
    finally:
        import ray

        ray.shutdown()
        cluster.stop()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
