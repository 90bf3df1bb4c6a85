"""Benchmark: the ray executor on a two-node local Ray cluster against the local executor, 2 workers, in one run.

- replay of 120 PushCube-v1 motion-planning episodes (the embedded demos) to pd_ee_delta_pos + state;
- a 1,000-episode scripted PushCube-v1 generate;

each as its own ``demokit`` process, timed from the shell (imports and worker start-up included): local, then
ray (``--executor ray`` with ``RAY_ADDRESS`` at the cluster), then the outputs' SHA-256 compared. The fixed
start-up costs are measured apart: bringing the cluster up (``ray start --head`` and a second ``ray start``,
each 1 CPU, as the tests' fixture does: ``tests/support/ray_cluster.py``), and a driver that connects and runs one
empty task on each of 2 workers (a new job: Ray starts its worker processes) against the same driver's bare
imports. Target (issue 24): ray >= 0.9x local for the 120-episode replay.

    .venv/bin/python bench/bench_ray.py [--count 120] [--n 1000] [--out bench/results/ray.md]
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PUSH = REPO / "demos" / "maniskill" / "PushCube-v1" / "motionplanning" / "trajectory.h5"
PY = sys.executable
SEED = 20000
DATA = ("trajectory.h5", "trajectory.json")
NOOP = (
    "from demokit.execution import ExecutorSpec, MapOptions, executor_for\n"
    "list(executor_for(ExecutorSpec('{kind}')).map(abs, [0, 0], MapOptions(workers=2)))\n"
)


def _env(ray_address: str | None) -> dict[str, str]:
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1", "PYTHONPATH": str(REPO)}
    env.pop("RAY_ADDRESS", None)
    if ray_address:
        env["RAY_ADDRESS"] = ray_address
    return env


def _run(cmd: list[str], ray_address: str | None) -> float:
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=REPO, env=_env(ray_address), capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr[-3000:]}")
    return dt


def _demokit(args: list[str], out: Path, executor: str, address: str | None) -> float:
    cmd = [PY, "-m", "demokit", *args, "--workers", "2", "--executor", executor, "--out", str(out)]
    return _run(cmd, address if executor == "ray" else None)


def _same(a: Path, b: Path, files=DATA) -> bool:
    from demokit.hashing import sha256_file

    return all(sha256_file(a / f) == sha256_file(b / f) for f in files)


def _subset(dst: Path, count: int) -> Path:
    from demokit.formats.maniskill.episode_copy import copy_episodes
    from demokit.formats.maniskill.read import ManiSkillSource

    dst.mkdir(parents=True, exist_ok=True)
    with ManiSkillSource(PUSH) as s:
        recs = s.records[:count]
        return copy_episodes(dst, s.env_info, ((s.h5, r, None) for r in recs), "motionplanning", "bench")


def _cluster_up():
    """Start the two-node cluster; (cluster, seconds until both nodes are alive)."""
    import ray
    from ray_cluster import start_cluster, wait_nodes

    t0 = time.perf_counter()
    cluster = start_cluster()
    ray.init(address=cluster.address, logging_level=logging.WARNING, log_to_driver=False)
    wait_nodes(2)
    dt = time.perf_counter() - t0
    ray.shutdown()
    return cluster, dt


def _measure(a: argparse.Namespace, work: Path, address: str) -> dict[str, float | bool]:
    traj = _subset(work / "src", a.count)
    replay = ["replay", str(traj), "--control-mode", "pd_ee_delta_pos", "--obs-mode", "state"]
    gen = ["generate", "--env", "PushCube-v1", "--expert", "scripted", "--n", str(a.n), "--seed", str(SEED)]
    r: dict[str, float | bool] = {}
    r["noop_local"] = _run([PY, "-c", NOOP.format(kind="local")], None)
    r["noop_ray"] = _run([PY, "-c", NOOP.format(kind="ray")], address)
    for kind in ("local", "ray"):
        r[f"replay_{kind}"] = _demokit(replay, work / f"replay-{kind}", kind, address)
    r["replay_same"] = _same(work / "replay-local", work / "replay-ray")
    if a.n:
        for kind in ("local", "ray"):
            r[f"generate_{kind}"] = _demokit(gen, work / f"gen-{kind}", kind, address)
        r["generate_same"] = _same(work / "gen-local", work / "gen-ray")
    return r


def _report(a: argparse.Namespace, r: dict, up: float, load: tuple[float, float]) -> str:
    from demokit.manifest import stack_versions

    v = stack_versions()
    ratio = r["replay_local"] / r["replay_ray"]
    lines = [
        "# Ray executor benchmark (`bench/bench_ray.py`)",
        "",
        "The ray executor on a two-node local Ray cluster (`ray start --head --num-cpus 1` and a second "
        "`ray start --address ... --num-cpus 1`, each its own raylet, on this machine) against the local "
        "executor (demokit's process pool), `--workers 2` each, run one after the other. Wall-clock seconds "
        "per `demokit` process, imports and worker start-up included.",
        "",
        f"Machine: {os.cpu_count()} CPU cores: load average {load[0]:.1f} before, {load[1]:.1f} after (1-min).",
        "",
        "| work | local s | ray s | ray vs local (local time / ray time) | same bytes |",
        "|---|---:|---:|---:|---|",
        f"| replay {a.count} PushCube episodes | {r['replay_local']:.1f} | {r['replay_ray']:.1f} | "
        f"**{ratio:.2f}x** (target >= 0.9x) | {r['replay_same']} |",
    ]
    if a.n:
        g = r["generate_local"] / r["generate_ray"]
        lines.append(
            f"| generate {a.n} scripted PushCube episodes | {r['generate_local']:.1f} | "
            f"{r['generate_ray']:.1f} | {g:.2f}x | {r['generate_same']} |"
        )
    lines += [
        "",
        "Fixed start-up, apart from the work:",
        "",
        f"- bringing the two-node cluster up (both `ray start`, until 2 nodes are alive): {up:.1f} s, once.",
        f"- per command: a driver that connects and runs one empty task on each of 2 workers took "
        f"{r['noop_ray']:.1f} s, against {r['noop_local']:.1f} s for the same through the local pool "
        f"(+{r['noop_ray'] - r['noop_local']:.1f} s: connecting, a new job's runtime environment, Ray's "
        "worker processes).",
        "",
        "Versions: "
        + ", ".join(f"{k} {v[k]}" for k in ("python", "mani-skill", "torch", "numpy", "h5py"))
        + f", ray {__import__('ray').__version__}",
        "",
    ]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--count", type=int, default=120, help="replay episodes")
    ap.add_argument("--n", type=int, default=1000, help="generate episodes (0: skip)")
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "ray.md"))
    a = ap.parse_args()
    sys.path[:0] = [str(REPO), str(REPO / "tests" / "support")]  # demokit, and the tests' cluster (tests/support/ray_cluster.py)
    from ray_cluster import AUTH_ENV

    os.environ.update(AUTH_ENV)  # before Ray is imported; the demokit processes inherit it
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # a stopped bench still stops its cluster
    load0 = os.getloadavg()
    cluster, up = _cluster_up()
    try:
        with tempfile.TemporaryDirectory(prefix="bench-ray-") as d:
            r = _measure(a, Path(d), cluster.address)
    finally:
        cluster.stop()
    text = _report(a, r, up, (load0[0], os.getloadavg()[0]))
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
