"""A real Ray cluster of two nodes for the tests: ``ray start --head`` and a second ``ray start --address``,
each its own raylet with 1 CPU, on this machine (``--node-ip-address 127.0.0.1``: Ray turns it into the host's
own address). Both run with ``--block``, so each stays a child of this process, and ``stop()`` ends them by
their own pids (``ray stop`` would end every Ray on the machine, other people's too).

Worker processes are found as descendants of those two (``task_workers``): a Ray worker's title is
``ray::<function>`` while it runs a task (``ray::demokit_task`` for demokit's executor)."""

from __future__ import annotations

import dataclasses
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RAY = Path(sys.executable).parent / "ray"
START_S = 180  # a loaded 2-core machine takes a while to bring up two raylets
NODE_ENV = {"RAY_worker_niceness": "0"}  # Ray's default nice 15 starves the workers on a busy machine
# the nodes' and the drivers' (set before Ray is imported): token authentication with a token of the test
# cluster's own (a fresh machine has no ~/.ray/auth_token, and `ray start` makes none; a driver given an
# address never turns authentication on by itself)
AUTH_ENV = {"RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(32)}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ports() -> list[str]:
    """Ports two nodes on one machine would otherwise share (Ray's fixed defaults)."""
    flags = ("--dashboard-agent-listen-port", "--dashboard-agent-grpc-port", "--metrics-export-port",
             "--runtime-env-agent-port")  # fmt: skip
    return [x for f in flags for x in (f, str(free_port()))]


@dataclasses.dataclass
class Cluster:
    address: str
    temp: Path
    procs: list[subprocess.Popen]

    def descendants(self) -> list[int]:
        """Pids of every process under the two ``ray start`` processes."""
        children: dict[int, list[int]] = {}
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
        out, todo = [], [p.pid for p in self.procs]
        while todo:
            pid = todo.pop()
            for c in children.get(pid, []):
                out.append(c)
                todo.append(c)
        return out

    def task_workers(self, function: str = "demokit_task") -> list[int]:
        """Pids of this cluster's workers running ``function`` now."""
        found = []
        for pid in self.descendants():
            try:
                cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0].decode()
            except OSError:
                continue
            if cmd.startswith(f"ray::{function}"):
                found.append(pid)
        return found

    def stop(self) -> None:
        for p in reversed(self.procs):  # the second node, then the head
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(timeout=60)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        shutil.rmtree(self.temp, ignore_errors=True)


def _node(args: list[str], temp: Path, name: str) -> subprocess.Popen:
    log = open(temp / f"{name}.log", "wb")  # noqa: SIM115 (the node's own output, kept for a failing run)
    common = ["--block", "--num-cpus", "1", "--num-gpus", "0", "--node-ip-address", "127.0.0.1",
              "--object-store-memory", str(100 * 1024**2), "--disable-usage-stats", *_ports()]  # fmt: skip
    env = {**os.environ, **NODE_ENV, **AUTH_ENV}
    return subprocess.Popen(
        [str(RAY), "start", *args, *common], stdout=log, stderr=subprocess.STDOUT, env=env
    )


def _wait_port(port: int, proc: subprocess.Popen, temp: Path) -> None:
    deadline = time.monotonic() + START_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"ray start --head exited: {(temp / 'head.log').read_text()[-2000:]}")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.5)
    raise RuntimeError(f"the Ray head did not listen on {port} in {START_S} s")


def start_cluster() -> Cluster:
    """The head and a second node; returns once both are alive (``wait_nodes`` from the driver)."""
    temp = Path(tempfile.mkdtemp(prefix="dkray-", dir="/tmp"))  # short: Ray's socket paths have a limit
    port = free_port()
    head = _node(["--head", "--port", str(port), "--temp-dir", str(temp), "--include-dashboard", "false"],
                 temp, "head")  # fmt: skip
    cluster = Cluster(f"127.0.0.1:{port}", temp, [head])
    try:
        _wait_port(port, head, temp)
        cluster.procs.append(_node(["--address", cluster.address], temp, "node2"))
    except BaseException:
        cluster.stop()
        raise
    return cluster


def wait_nodes(n: int) -> None:
    """Block until ``n`` nodes are alive (the driver is connected)."""
    import ray

    deadline = time.monotonic() + START_S
    while sum(1 for x in ray.nodes() if x.get("Alive")) < n:
        if time.monotonic() > deadline:
            raise RuntimeError(f"fewer than {n} Ray nodes alive after {START_S} s")
        time.sleep(0.5)
