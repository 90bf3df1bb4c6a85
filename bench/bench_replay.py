"""Benchmark: `demokit replay --workers 2` vs ManiSkill's replay CLI at -n 1 and -n 2, on the same file.

Each tool runs as its own process, one after the other, timed from the shell's point of view (imports and
worker start-up included), converting the embedded PushCube demos to pd_ee_delta_pos + state obs.

    .venv/bin/python bench/bench_replay.py [--count 120] [--out bench/results/replay.md]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PUSH = REPO / "demos" / "maniskill" / "PushCube-v1" / "motionplanning" / "trajectory.h5"
PY = sys.executable
CONTROL, OBS = "pd_ee_delta_pos", "state"
DROPPED: dict[int, list[int]] = {}  # ManiSkill -n -> episode ids it reported as not replayed successfully


PEAK_RSS: dict[str, float] = {}  # command label -> peak RSS (MiB) of its largest process
# runs a command and appends the peak RSS (KiB) of its largest process (itself or a worker) to its stderr
_LAUNCHER = (
    "import resource, subprocess, sys; p = subprocess.run(sys.argv[1:], capture_output=True, text=True); "
    "sys.stdout.write(p.stdout); sys.stderr.write(p.stderr); "
    "sys.stderr.write(f'\\n@@rss {resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}\\n'); "
    "sys.exit(p.returncode)"
)


def _run(cmd: list[str], cwd: Path, label: str = "") -> tuple[float, str]:
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    t0 = time.perf_counter()
    p = subprocess.run([PY, "-c", _LAUNCHER, *cmd], cwd=cwd, env=env, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr[-2000:]}")
    m = re.search(r"@@rss (\d+)", p.stderr)
    if m and label:
        PEAK_RSS[label] = int(m.group(1)) / 1024
    return dt, p.stdout + p.stderr


def _subset(src: Path, dst: Path, count: int) -> Path:
    """The first ``count`` episodes of the fixture as a file of their own (so both tools read the same file)."""
    sys.path.insert(0, str(REPO))
    from demokit.formats.maniskill.episode_copy import copy_episodes
    from demokit.formats.maniskill.read import ManiSkillSource

    dst.mkdir(parents=True, exist_ok=True)
    with ManiSkillSource(src) as s:
        recs = s.records[:count]
        return copy_episodes(dst, s.env_info, ((s.h5, r, None) for r in recs), "motionplanning", "bench")


def _maniskill(traj: Path, procs: int, work: Path) -> tuple[float, int]:
    cmd = [PY, "-m", "mani_skill.trajectory.replay_trajectory", "--traj-path", str(traj)]
    cmd += ["-c", CONTROL, "-o", OBS, "--save-traj", "-n", str(procs)]
    dt, log = _run(cmd, work, f"ManiSkill replay_trajectory -n {procs}")
    m = re.search(r"Replayed (\d+) episodes, (\d+)/(\d+)", log)
    kept = int(m.group(2)) if m else -1
    DROPPED[procs] = sorted(int(x) for x in re.findall(r"Episode (\d+) is not replayed successfully", log))
    for p in traj.parent.glob(f"{traj.stem}.{OBS}.{CONTROL}.*"):
        p.unlink()
    return dt, kept


def _demokit(traj: Path, workers: int, work: Path, tag: str = "") -> tuple[float, int, dict]:
    out = work / f"demokit-w{workers}{tag}"
    cmd = [PY, "-m", "demokit", "replay", str(traj), "--control-mode", CONTROL, "--obs-mode", OBS]
    cmd += ["--workers", str(workers), "--out", str(out), "--force"]
    dt, _ = _run(cmd, REPO, f"demokit replay --workers {workers}{tag}")
    m = json.loads((out / "manifest.json").read_text())
    return dt, m["results"]["converted"], m


def big_growth(a: argparse.Namespace) -> None:
    """demokit --workers 2 on ``a.big`` episodes (the fixture tiled by `demokit merge`); appends to ``a.out``."""
    from demokit.splits import SplitGrid, merge, subsample

    with tempfile.TemporaryDirectory(prefix="bench-replay-big-") as d:
        work = Path(d)
        merged = merge([PUSH] * -(-a.big // 120), work / "tiled")
        big = subsample(
            merged.h5, work / "big", SplitGrid.of(a.big, 0, keep_duplicate_seeds=True, include_failed=True)
        )
        src = big[0].dir / "trajectory.h5"
        t, kept, _ = _demokit(src, 2, work, "-big")
    rss = PEAK_RSS.get("demokit replay --workers 2-big")
    out = Path(a.out)
    text = out.read_text().rstrip("\n") if out.exists() else ""
    m = re.search(r"\| demokit replay --workers 2 \| ([0-9.]+) \|", text)
    base = f", {t / float(m.group(1)):.1f}x the time of the {a.count}-episode run" if m else ""
    out.write_text(
        text + f"\n\nGrowth to {a.big} episodes (the fixture tiled; demokit --workers 2 only): {t:.1f} s, "
        f"{kept}/{a.big} kept{base} for {a.big / a.count:.1f}x the episodes; peak RSS {rss:.0f} MiB.\n"
    )
    print(out.read_text())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--count", type=int, default=120)
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "replay.md"))
    ap.add_argument("--skip-demokit-w1", action="store_true")
    ap.add_argument("--small", type=int, default=30, help="episodes of the growth comparison (0: skip)")
    ap.add_argument(
        "--big", type=int, default=0, help="also replay this many (the fixture tiled) with demokit"
    )
    ap.add_argument("--only-big", action="store_true", help="run only the --big replay, append to --out")
    a = ap.parse_args()
    sys.path.insert(0, str(REPO))
    from demokit.hashing import sha256_file
    from demokit.manifest import stack_versions

    if a.only_big:
        big_growth(a)
        return
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench-replay-") as d:
        work = Path(d)
        traj = _subset(PUSH, work / "src", a.count)
        rows = []
        t_ms1, kept_ms1 = _maniskill(traj, 1, work)
        rows.append(("ManiSkill replay_trajectory -n 1", t_ms1, kept_ms1))
        t_ms2, kept_ms2 = _maniskill(traj, 2, work)
        rows.append(("ManiSkill replay_trajectory -n 2", t_ms2, kept_ms2))
        t_dk2, kept_dk2, man = _demokit(traj, 2, work)
        rows.append(("demokit replay --workers 2", t_dk2, kept_dk2))
        same = None
        if not a.skip_demokit_w1:
            t_dk1, kept_dk1, _ = _demokit(traj, 1, work)
            rows.append(("demokit replay --workers 1", t_dk1, kept_dk1))
            h1 = sha256_file(work / "demokit-w1" / "trajectory.h5")
            h2 = sha256_file(work / "demokit-w2" / "trajectory.h5")
            same = h1 == h2
        small = None
        if a.small:
            t_small, kept_small, _ = _demokit(_subset(PUSH, work / "small", a.small), 2, work, f"-{a.small}")
            small = (t_small, kept_small)
    load1 = os.getloadavg()
    v = stack_versions()
    dropped = man["results"]["dropped"]
    lines = [
        "# Replay benchmark (`bench/bench_replay.py`)",
        "",
        f"{a.count} PushCube-v1 motion-planning episodes (embedded demos), pd_joint_pos -> {CONTROL}, "
        f"obs {OBS}, CPU sim. Wall-clock seconds per process, imports and worker start-up included, "
        "run one after the other on the same file.",
        "",
        f"Machine: {os.cpu_count()} CPU cores: load average "
        f"{load0[0]:.1f} before, {load1[0]:.1f} after (1-min).",
        "",
        "| tool | seconds | episodes kept | episodes/s | vs ManiSkill -n 1 | peak RSS MiB (largest process) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name, t, kept in rows:
        rss = PEAK_RSS.get(name)
        lines.append(
            f"| {name} | {t:.1f} | {kept}/{a.count} | {a.count / t:.2f} | {t_ms1 / t:.2f}x | "
            f"{f'{rss:.0f}' if rss else '-'} |"
        )
    lines += [
        "",
        f"- demokit --workers 2 vs ManiSkill -n 1: **{t_ms1 / t_dk2:.2f}x** (target >= 1.5x); "
        f"vs ManiSkill -n 2: **{t_ms2 / t_dk2:.2f}x** (target >= 1.0x).",
    ]
    if same is not None:
        lines.append(f"- demokit output SHA-256 equal for --workers 1 and 2: **{same}**.")
    if small is not None:
        t_small = small[0]
        lines.append(
            f"- growth: demokit --workers 2 took {t_small:.1f} s for the first {a.small} episodes and {t_dk2:.1f} s"
            f" for {a.count} ({t_dk2 / t_small:.1f}x the time for {a.count / a.small:.0f}x the episodes; start-up"
            " is paid once). `--big 1000 --only-big` adds the 1,000-episode point (demokit only: about 6"
            " minutes)."
        )
    lines.append(
        "- dropped by demokit (ManiSkill's rule: the converted replay must end in success): "
        + (
            ", ".join(f"episode {d['source_id']} (seed {d['episode_seed']}): {d['reason']}" for d in dropped)
            or "none"
        )
    )
    lines += [
        "",
        "Versions: "
        + ", ".join(f"{k} {v[k]}" for k in ("python", "mani-skill", "sapien", "torch", "numpy", "h5py")),
        "",
    ]
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    lines += _earlier_growth(out)
    out.write_text("\n".join(lines))
    print("\n".join(lines))


def _earlier_growth(out: Path) -> list[str]:
    """The previous file's ``--big`` paragraph, kept (and labelled as earlier) when the main run rewrites it."""
    if not out.exists():
        return []
    found = re.search(r"^Growth to \d+ episodes \(.*$", out.read_text(), flags=re.M)
    if found is None:
        return []
    line = found.group(0)
    if "an earlier run" not in line:
        line = line.replace("demokit --workers 2 only", "demokit --workers 2 only; from an earlier run", 1)
    return ["", line, ""]


if __name__ == "__main__":
    main()
