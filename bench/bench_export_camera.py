"""Camera export: `demokit export --format lerobot` vs ManiSkill's own converter, on the same rgb file.

Input: PickCube fixture episodes replayed by ManiSkill's replay tool to pd_ee_delta_pos with `rgb+state`
observations (128x128 base camera). Each case runs in its own process, side by side in one run:

- ManiSkill 3.0.1's `mani_skill/trajectory/convert_to_lerobot.py` (OpenCV `mp4v`, one video file per
  episode, qpos as the only state, fps 30 by default): at the camera's own size (`--image-size 128x128`, the
  fair comparison) and at its default (letterboxed to 640x480);
- `demokit export --format lerobot` (LeRobot's own writer, h264 through pyav, padded layout state and
  environment state, stats, manifest).

    .venv/bin/python bench/bench_export_camera.py [--episodes 20] [--input FILE.h5] [--note TEXT]

``--input`` reuses an rgb+state replay made earlier (``--keep-input DIR`` keeps the one it makes), so a
timing run can be short; ``--note`` says what else the machine was doing.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
FIXTURE = (
    ROOT / "demos" / "maniskill" / "PickCube-v1" / "motionplanning" / "trajectory.h5"
)
OBS = "rgb+state"
# runs a command; prints its wall time and the peak RSS (KiB) of its largest process
_TIMED = (
    "import resource, subprocess, sys, time; t = time.perf_counter(); "
    "p = subprocess.run(sys.argv[1:], capture_output=True, text=True); dt = time.perf_counter() - t; "
    "sys.stderr.write(p.stdout[-2000:] + p.stderr[-2000:]); "
    "print(p.returncode, dt, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)"
)


def make_input(work: Path, n: int) -> Path:
    from demokit.formats.maniskill.read import ManiSkillSource
    from demokit.formats.maniskill.write import ManiSkillWriter

    small = work / "trajectory.h5"
    with ManiSkillSource(FIXTURE) as src, ManiSkillWriter(small, src.env_info, "bench", "subset") as w:
        for ep in src.episodes(src.ids[:n]):
            w.write(ep)
    cmd = [sys.executable, "-m", "mani_skill.trajectory.replay_trajectory", "--traj-path", str(small),
           "--save-traj", "--obs-mode", OBS, "-c", "pd_ee_delta_pos", "-b", "physx_cpu", "--count", str(n)]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True, cwd=work)
    return work / f"trajectory.{OBS}.pd_ee_delta_pos.physx_cpu.h5"


def first_episode(src: Path, work: Path) -> Path:
    """The input's first episode alone, for the start-up cost of each case."""
    from demokit.formats.maniskill.read import ManiSkillSource
    from demokit.formats.maniskill.write import ManiSkillWriter

    work.mkdir(parents=True)
    one = work / src.name
    with ManiSkillSource(src) as s, ManiSkillWriter(one, s.env_info, "bench", "first episode") as w:
        for ep in s.episodes(s.ids[:1]):
            w.write(ep)
    return one


def cases(src: Path, work: Path) -> dict[str, tuple[list[str], Path]]:
    """Each case's command on ``src`` and the folder it writes, under ``work``."""
    demokit = str(Path(sys.executable).with_name("demokit"))
    converter = [sys.executable, "-m", "mani_skill.trajectory.convert_to_lerobot", "--traj-path", str(src)]
    export = [demokit, "export", str(src), "--format", "lerobot"]
    return {
        "ManiSkill convert_to_lerobot.py, --image-size 128x128": (
            [*converter, "--output-dir", str(work / "ms128"), "--image-size", "128x128"], work / "ms128"
        ),
        "ManiSkill convert_to_lerobot.py, default (640x480)": (
            [*converter, "--output-dir", str(work / "ms640")], work / "ms640"
        ),
        "demokit export --format lerobot": ([*export, "--out", str(work / "dk")], work / "dk"),
        "demokit export --format lerobot --workers 2": (
            [*export, "--workers", "2", "--out", str(work / "dk2")], work / "dk2"
        ),
    }


def timed(cmd: list[str]) -> dict:
    p = subprocess.run([sys.executable, "-c", _TIMED, *cmd], capture_output=True, text=True)
    rc, dt, rss = p.stdout.split()
    if int(rc) != 0:
        raise SystemExit(f"failed: {' '.join(cmd)}\n{p.stderr[-3000:]}")
    return {"seconds": float(dt), "peak_rss_mib": int(rss) / 1024}


def frames_and_size(path: Path) -> tuple[int, float]:
    info = json.loads((path / "meta" / "info.json").read_text())
    size = sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) / 2**20
    return int(info["total_frames"]), size


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--input", help="an rgb+state replay to reuse (default: replay --episodes fixture episodes)")
    ap.add_argument("--keep-input", help="replay into this folder and keep it")
    ap.add_argument("--note", default="", help="what else the machine was doing")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "export_camera.md"))
    a = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench_camera_"))
    try:
        if a.input:
            src = Path(a.input)
        else:
            keep = Path(a.keep_input) if a.keep_input else work
            keep.mkdir(parents=True, exist_ok=True)
            src = make_input(keep, a.episodes)
        from demokit.formats.maniskill.read import ManiSkillSource

        with ManiSkillSource(src) as s:
            a.episodes = len(s)
        one = first_episode(src, work / "one")
        rows = []
        for name, (cmd, out) in cases(src, work).items():
            r = timed(cmd)
            frames, size = frames_and_size(out)
            start = timed(cases(one, work / "one")[name][0])["seconds"]
            rows.append({"case": name, **r, "frames": frames, "size_mib": size, "start_s": start})
            print(rows[-1], flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    ref = rows[0]
    versions = ", ".join(
        f"{m} {metadata.version(m)}" for m in ("mani-skill", "lerobot", "av", "opencv-python")
    )
    lines = [
        "## Camera export: demokit vs ManiSkill's converter\n",
        f"{a.episodes} PickCube episodes replayed to pd_ee_delta_pos with `{OBS}` observations (one 128x128 rgb"
        f" camera), each case one process (imports included), side by side in one run on {os.cpu_count()} cores"
        f" (load {os.getloadavg()[0]:.1f}{'; ' + a.note if a.note else ''})."
        f" Measured {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}."
        f" Versions: {versions}.\n",
        "| case | seconds | frames | frames/s | vs converter at 128x128 | start-up (1 episode), s |"
        " beyond start-up: seconds, vs converter | output MiB | peak RSS MiB |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['seconds']:.2f} | {r['frames']} | {r['frames'] / r['seconds']:.0f} | "
            f"{ref['seconds'] / r['seconds']:.2f}x | {r['start_s']:.2f} | {r['seconds'] - r['start_s']:.2f}, "
            f"{(ref['seconds'] - ref['start_s']) / (r['seconds'] - r['start_s']):.2f}x | {r['size_mib']:.1f} | "
            f"{r['peak_rss_mib']:.0f} |"
        )
    lines += [
        "",
        "- What each writes: ManiSkill's converter keeps the actions and `qpos` only, writes fps 30 whatever the"
        " env's control frequency (20 Hz here), encodes with OpenCV's `mp4v` and writes its own parquet and"
        " metadata files. demokit writes through LeRobot's own `LeRobotDataset` (h264 via pyav, decodable with"
        ' `video_backend="pyav"`), with the padded layout\'s state and environment state, reward/done/success,'
        " fps 20, LeRobot stats and a manifest.",
        "- Start-up: the same command on the input's first episode alone (imports, env and writer set-up, one"
        " episode's work); \"beyond start-up\" subtracts it, the part that grows with the episode count.",
        "- Frame counts differ by design: demokit keeps T frames per episode (one per action).",
        "- How demokit writes: each episode goes to LeRobot's `save_episode` as whole arrays; its camera"
        " frames are read and encoded ahead in a thread (h264 with LeRobot's settings, yuv420p, GOP 2, CRF 30,"
        " plus x264 `veryfast` on one thread; pyav), each camera's video file is concatenated once at the end"
        " (LeRobot re-muxes the whole file per episode), and the image statistics are exact per-channel 256-bin"
        " histograms over every pixel. ManiSkill's converter takes mean, std, min and max over at most 50,000"
        " sampled pixels an episode (no quantiles). `--workers 2` writes two shards in parallel (forked after"
        " the imports) and joins them with LeRobot's `aggregate_datasets`. See BENCHMARKS.md for the profile.",
        "",
    ]
    Path(a.out).write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
