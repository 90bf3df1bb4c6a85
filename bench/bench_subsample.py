"""Benchmark: `subsample` n=25 from a 1,000-episode file vs re-simulation and vs a bare h5py group copy.

The 1,000-episode file is the PickCube fixture tiled with `demokit merge` (9 copies, 1,080 episodes) and cut to
1,000 with `subsample --keep-duplicate-seeds`. Compared, on the same 25 episodes where it applies:

- re-simulation: ManiSkill's `replay_trajectory --count 25 --save-traj` (the first 25 episodes), a process;
- a bare h5py copy: `h5py.Group.copy` of the 25 groups plus the `.json` records, nothing else (no checks,
  no hashes, no manifest), in-process and as a process;
- `demokit.splits.subsample` in-process, and `demokit subsample` as a process.

In-process timings are the best of --repeat runs (the machine is shared); process timings include Python
start-up and imports. Peak memory is each process's max RSS. Scaling: the same n=25 from 100 vs 1,000 episodes.

    .venv/bin/python bench/bench_subsample.py [--repeat 10] [--out bench/results/subsample.md]
"""

from __future__ import annotations

import argparse
import contextlib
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
PICK = REPO / "demos" / "maniskill" / "PickCube-v1" / "motionplanning" / "trajectory.h5"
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


def run_process(
    cmd: list[str], cwd: Path = REPO, env: dict[str, str] | None = None
) -> tuple[float, float, str]:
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
        env={**os.environ, "HF_HUB_OFFLINE": "1", **(env or {})},
    )
    last = p.stdout.strip().splitlines()[-1].split()
    rc, dt, rss = int(last[1]), float(last[2]), float(last[3])
    if rc != 0:
        raise SystemExit(f"failed: {' '.join(cmd)}\n{p.stdout[-3000:]}")
    return dt, rss, p.stdout


def filecache_racy_s() -> float:
    from demokit.filecache import RACY_S

    return RACY_S


@contextlib.contextmanager
def file_cache(on: bool):
    """demokit's remembered hashes and checks (demokit.filecache) on (warm) or off (cold)."""
    old = os.environ.get("DEMOKIT_FILE_CACHE")
    os.environ["DEMOKIT_FILE_CACHE"] = "1" if on else "0"
    try:
        yield
    finally:
        if old is None:
            del os.environ["DEMOKIT_FILE_CACHE"]
        else:
            os.environ["DEMOKIT_FILE_CACHE"] = old


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "subsample.md"))
    a = ap.parse_args()
    from demokit.manifest import stack_versions
    from demokit.splits import SplitGrid, merge, subsample

    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench-subsample-") as d:
        work = Path(d)
        os.environ["DEMOKIT_CACHE"] = str(work / "cache")  # a private, empty cache
        merged = merge([PICK] * 9, work / "tiled")
        big = (
            subsample(merged.h5, work / "big", SplitGrid.of(1000, 0, keep_duplicate_seeds=True))[0].dir
            / "trajectory.h5"
        )
        small = (
            subsample(merged.h5, work / "small", SplitGrid.of(100, 0, keep_duplicate_seeds=True))[0].dir
            / "trajectory.h5"
        )
        size_mb = big.stat().st_size / 2**20
        time.sleep(filecache_racy_s() + 0.1)  # files this new are never remembered

        def demokit_inproc(src: Path, tag: str) -> list[int]:
            return subsample(src, work / f"dk-{tag}", SplitGrid.of(N, 3), force=True)[0].ids

        t: dict[str, float] = {}
        for warm in (False, True):
            with file_cache(warm):
                ids_big = demokit_inproc(big, "big")  # warm: the first call remembers hash and checks
                ids_small = demokit_inproc(small, "small")
                t[f"big{warm}"] = best(lambda: demokit_inproc(big, "big"), a.repeat)
                t[f"small{warm}"] = best(lambda: demokit_inproc(small, "small"), a.repeat)
        t_bare_big = best(lambda: bare_copy(big, work / "bare-big.h5", ids_big), a.repeat)
        t_bare_small = best(lambda: bare_copy(small, work / "bare-small.h5", ids_small), a.repeat)

        # processes: demokit CLI, the bare script, ManiSkill re-simulation of 25 episodes
        cli = [PY, "-m", "demokit", "subsample", str(big), "--n", str(N), "--seed", "3"]
        cli += ["--out", str(work / "cli"), "--force"]
        reps = max(1, a.repeat // 2)
        p_cold = [run_process(cli, env={"DEMOKIT_FILE_CACHE": "0"}) for _ in range(reps)]
        p_warm = [run_process(cli, env={"DEMOKIT_FILE_CACHE": "1"}) for _ in range(reps)]
        bare_cmd = [PY, "-c", BARE, str(big), str(work / "bare-proc.h5"), ",".join(map(str, ids_big))]
        p_bare = [run_process(bare_cmd) for _ in range(reps)]
        ms_cmd = [PY, "-m", "mani_skill.trajectory.replay_trajectory", "--traj-path", str(big)]
        ms_cmd += ["--count", str(N), "--save-traj"]
        t_ms, rss_ms, _ = run_process(ms_cmd, cwd=work)
        t_ms_in = maniskill_inproc(big)
        t_cold_p, rss_dk = min(x[0] for x in p_cold), max(x[1] for x in p_cold + p_warm)
        t_warm_p = min(x[0] for x in p_warm)
        t_bare_p, rss_bare = min(x[0] for x in p_bare), max(x[1] for x in p_bare)
        own_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    load1 = os.getloadavg()
    v = stack_versions()
    cold, warm = t["bigFalse"], t["bigTrue"]
    lines = [
        "# Subsample benchmark (`bench/bench_subsample.py`)",
        "",
        f"n={N} (seed 3) from a 1,000-episode PickCube-v1 file ({size_mb:.1f} MiB .h5; the fixture tiled with "
        "`demokit merge`), vs re-simulating it with ManiSkill's replay and vs a bare h5py group copy of the "
        f"same 25 episodes. In-process: best of {a.repeat}; processes: best of {reps} "
        "(ManiSkill: one run), start-up and imports included.",
        "",
        "demokit hashes the source (SHA-256, for the manifest; in a thread, over a memory map), checks that its",
        "`.json` and `.h5` list the same episodes, and runs the schema check on each copied episode (dtypes,",
        "shapes, lengths, widths, NaN/Inf: its float arrays are read). The hash and the episodes found sound",
        "are remembered per unchanged file (`demokit.filecache`: keyed by device, inode, size and ns",
        "timestamps, like git's index), so the first command on a file pays them and later ones",
        "(the rest of a grid, the pipeline's other steps) do not: **cold** is with that cache off",
        "(`DEMOKIT_FILE_CACHE=0`, as on a file never seen), **warm** with it on, after one earlier command.",
        "",
        f"Machine: {os.cpu_count()} CPU cores: load average {load0[0]:.1f} before, {load1[0]:.1f} after (1-min).",
        "",
        "| what | seconds | peak RSS (MiB) |",
        "|---|---:|---:|",
        f"| ManiSkill `replay_trajectory --count 25 --save-traj` (re-simulation, process) | {t_ms:.2f} | {rss_ms:.0f} |",
        f"| `demokit subsample --n 25` (process, cold) | {t_cold_p:.3f} | {rss_dk:.0f} |",
        f"| `demokit subsample --n 25` (process, warm) | {t_warm_p:.3f} | {rss_dk:.0f} |",
        f"| bare h5py group copy (process) | {t_bare_p:.3f} | {rss_bare:.0f} |",
        f"| ManiSkill `replay_trajectory.main(count=25, save_traj=True)` (in-process) | {t_ms_in:.2f} | - |",
        f"| `demokit.splits.subsample` (in-process, cold) | {cold:.4f} | - |",
        f"| `demokit.splits.subsample` (in-process, warm) | {warm:.4f} | - |",
        f"| bare h5py group copy (in-process) | {t_bare_big:.4f} | - |",
        "",
        f"- vs re-simulation (target >= 100x): in-process **{t_ms_in / cold:.0f}x** cold, **{t_ms_in / warm:.0f}x**"
        f" warm; as processes {t_ms / t_cold_p:.0f}x cold, {t_ms / t_warm_p:.0f}x warm (Python start-up"
        f" alone, the bare script's {t_bare_p:.2f} s, caps a process at {t_ms / t_bare_p:.0f}x).",
        f"- vs bare h5py copy (target <= 3x its time): in-process **{cold / t_bare_big:.2f}x** cold, "
        f"**{warm / t_bare_big:.2f}x** warm; as processes {t_cold_p / t_bare_p:.2f}x cold, "
        f"{t_warm_p / t_bare_p:.2f}x warm. Beyond the copy demokit parses the 1,000 records, checks the"
        " episodes it copies and writes the split manifest.",
        "",
        "Scaling (in-process, same n=25):",
        "",
        "| source episodes | demokit cold (s) | demokit warm (s) | bare copy (s) | cold / warm ratio to bare |",
        "|---:|---:|---:|---:|---:|",
        f"| 100 | {t['smallFalse']:.4f} | {t['smallTrue']:.4f} | {t_bare_small:.4f} | "
        f"{t['smallFalse'] / t_bare_small:.2f}x / {t['smallTrue'] / t_bare_small:.2f}x |",
        f"| 1,000 | {cold:.4f} | {warm:.4f} | {t_bare_big:.4f} | "
        f"{cold / t_bare_big:.2f}x / {warm / t_bare_big:.2f}x |",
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
