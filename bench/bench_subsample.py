"""Benchmark: `subsample` n=25 from a 1,000-episode file vs re-simulation and vs a bare h5py group copy.

The 1,000-episode file is the PickCube fixture tiled with `demokit merge` (9 copies, 1,080 episodes) and cut to
1,000 with `subsample --keep-duplicate-seeds`. Compared, on the same 25 episodes where it applies:

- re-simulation: ManiSkill's `replay_trajectory --count 25 --save-traj` (the first 25 episodes), a process;
- a bare h5py copy: `h5py.Group.copy` of the 25 groups plus the `.json` records, nothing else (no checks,
  no hashes, no manifest), in-process and as a process;
- `demokit.splits.subsample` in-process, and `demokit subsample` as a process.

In-process timings are the best of --repeat runs (the machine is shared); process timings include Python
start-up and imports. Peak memory is each process's max RSS. Scaling: the same n=25 from 100 vs 1,000 episodes.

    .venv/bin/python bench/bench_subsample.py [--repeat 5] [--out bench/results/subsample.md]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
SHARED = Path(os.environ.get("DEMOKIT_SHARED", REPO.parent / "shared"))
PICK = SHARED / "fixtures" / "maniskill" / "PickCube-v1" / "motionplanning" / "trajectory.h5"
PY = sys.executable
N = 25

BARE = """
import json, sys, h5py
src, dst, ids = sys.argv[1], sys.argv[2], [int(i) for i in sys.argv[3].split(",")]
meta = json.load(open(src[:-3] + ".json"))
by_id = {e["episode_id"]: e for e in meta["episodes"]}
with h5py.File(src, "r") as s, h5py.File(dst, "w") as d:
    for i in ids:
        s.copy(s[f"traj_{i}"], d, f"traj_{i}")
json.dump({"env_info": meta["env_info"], "episodes": [by_id[i] for i in ids]}, open(dst[:-3] + ".json", "w"))
"""


def bare_copy(src: Path, dst: Path, ids: list[int]) -> None:
    """What a user would write by hand: copy the groups, write the records."""
    import h5py

    meta = json.loads(src.with_suffix(".json").read_text())
    by_id = {e["episode_id"]: e for e in meta["episodes"]}
    with h5py.File(src, "r") as s, h5py.File(dst, "w") as d:
        for i in ids:
            s.copy(s[f"traj_{i}"], d, f"traj_{i}")
    dst.with_suffix(".json").write_text(
        json.dumps({"env_info": meta["env_info"], "episodes": [by_id[i] for i in ids]})
    )


def maniskill_inproc(src: Path) -> float:
    """ManiSkill's replay main() re-simulating the first 25 episodes, in this process (imports done first)."""
    import contextlib
    import io

    from mani_skill.trajectory import replay_trajectory

    args = replay_trajectory.Args(traj_path=str(src), count=N, save_traj=True)
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        replay_trajectory.main(args)
    return time.perf_counter() - t0


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def run_process(cmd: list[str], cwd: Path = REPO) -> tuple[float, float, str]:
    """(seconds, peak RSS MiB, output) of one process."""
    wrapper = (
        "import resource, subprocess, sys, time; t = time.perf_counter(); "
        "p = subprocess.run(sys.argv[1:], capture_output=True, text=True); dt = time.perf_counter() - t; "
        "rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024; "
        "print(p.stdout + p.stderr); print(f'@@ {p.returncode} {dt} {rss}')"
    )
    p = subprocess.run(
        [PY, "-c", wrapper, *cmd],
        cwd=cwd,
        capture_output=True,
        text=True,
        env={**os.environ, "HF_HUB_OFFLINE": "1"},
    )
    last = p.stdout.strip().splitlines()[-1].split()
    rc, dt, rss = int(last[1]), float(last[2]), float(last[3])
    if rc != 0:
        raise SystemExit(f"failed: {' '.join(cmd)}\n{p.stdout[-3000:]}")
    return dt, rss, p.stdout


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "subsample.md"))
    a = ap.parse_args()
    from demokit.manifest import stack_versions
    from demokit.splits import merge, subsample

    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench-subsample-") as d:
        work = Path(d)
        merged = merge([PICK] * 9, work / "tiled")
        big = subsample(merged.h5, 1000, 0, work / "big", keep_duplicate_seeds=True)[0].dir / "trajectory.h5"
        small = (
            subsample(merged.h5, 100, 0, work / "small", keep_duplicate_seeds=True)[0].dir / "trajectory.h5"
        )
        size_mb = big.stat().st_size / 2**20

        def demokit_inproc(src: Path, tag: str) -> list[int]:
            return subsample(src, N, 3, work / f"dk-{tag}", force=True)[0].ids

        ids_big = demokit_inproc(big, "big")
        ids_small = demokit_inproc(small, "small")
        t_dk_big = best(lambda: demokit_inproc(big, "big"), a.repeat)
        t_dk_small = best(lambda: demokit_inproc(small, "small"), a.repeat)
        t_bare_big = best(lambda: bare_copy(big, work / "bare-big.h5", ids_big), a.repeat)
        t_bare_small = best(lambda: bare_copy(small, work / "bare-small.h5", ids_small), a.repeat)

        # processes: demokit CLI, the bare script, ManiSkill re-simulation of 25 episodes
        cli = [
            PY,
            "-m",
            "demokit",
            "subsample",
            str(big),
            "--n",
            str(N),
            "--seed",
            "3",
            "--out",
            str(work / "cli"),
            "--force",
        ]
        p_dk = [run_process(cli) for _ in range(max(1, a.repeat // 2))]
        bare_cmd = [PY, "-c", BARE, str(big), str(work / "bare-proc.h5"), ",".join(map(str, ids_big))]
        p_bare = [run_process(bare_cmd) for _ in range(max(1, a.repeat // 2))]
        ms_cmd = [
            PY,
            "-m",
            "mani_skill.trajectory.replay_trajectory",
            "--traj-path",
            str(big),
            "--count",
            str(N),
            "--save-traj",
        ]
        t_ms, rss_ms, _ = run_process(ms_cmd, cwd=work)
        t_ms_in = maniskill_inproc(big)
        t_dk_p, rss_dk = min(x[0] for x in p_dk), max(x[1] for x in p_dk)
        t_bare_p, rss_bare = min(x[0] for x in p_bare), max(x[1] for x in p_bare)
        own_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    load1 = os.getloadavg()
    v = stack_versions()
    lines = [
        "# Subsample benchmark (`bench/bench_subsample.py`)",
        "",
        f"n={N} (seed 3) from a 1,000-episode PickCube-v1 file ({size_mb:.1f} MiB .h5; the fixture tiled with "
        "`demokit merge`), vs re-simulating it with ManiSkill's replay and vs a bare h5py group copy of the "
        f"same 25 episodes. In-process: best of {a.repeat}; processes: best of {max(1, a.repeat // 2)} "
        "(ManiSkill: one run), start-up and imports included.",
        "",
        f"Machine: {os.cpu_count()} CPU cores, shared with other jobs: load average {load0[0]:.1f} before, "
        f"{load1[0]:.1f} after (1-min).",
        "",
        "| what | seconds | peak RSS (MiB) |",
        "|---|---:|---:|",
        f"| ManiSkill `replay_trajectory --count 25 --save-traj` (re-simulation, process) | {t_ms:.2f} | {rss_ms:.0f} |",
        f"| `demokit subsample --n 25` (process) | {t_dk_p:.3f} | {rss_dk:.0f} |",
        f"| bare h5py group copy (process) | {t_bare_p:.3f} | {rss_bare:.0f} |",
        f"| ManiSkill `replay_trajectory.main(count=25, save_traj=True)` (in-process) | {t_ms_in:.2f} | - |",
        f"| `demokit.splits.subsample` (in-process) | {t_dk_big:.4f} | - |",
        f"| bare h5py group copy (in-process) | {t_bare_big:.4f} | - |",
        "",
        f"- vs re-simulation: **{t_ms / t_dk_p:.0f}x** faster as processes, **{t_ms_in / t_dk_big:.0f}x** "
        "in-process (target >= 100x).",
        f"- vs bare h5py copy: **{t_dk_p / t_bare_p:.2f}x** its time as processes, **{t_dk_big / t_bare_big:.2f}x** "
        "in-process (target <= 3x). demokit also parses and checks the 1,000 records, hashes the source "
        "(SHA-256, needed for the manifest) and writes the split manifest.",
        "",
        "Scaling (in-process, same n=25):",
        "",
        "| source episodes | demokit (s) | bare copy (s) | ratio |",
        "|---:|---:|---:|---:|",
        f"| 100 | {t_dk_small:.4f} | {t_bare_small:.4f} | {t_dk_small / t_bare_small:.2f}x |",
        f"| 1,000 | {t_dk_big:.4f} | {t_bare_big:.4f} | {t_dk_big / t_bare_big:.2f}x |",
        "",
        f"Benchmark process peak RSS (building the files included): {own_rss:.0f} MiB.",
        "",
        "Versions: " + ", ".join(f"{k} {v[k]}" for k in ("python", "demokit", "mani-skill", "h5py", "numpy")),
        "",
    ]
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
