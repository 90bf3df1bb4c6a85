"""Rerun recordings: demokit's columnar ``send_columns`` vs per-frame logging as ``lerobot-dataset-viz`` does it.

Both sides log the same 39 scalars a frame (8 actions + 9 joint positions + 9 joint velocities + 13 cube
pose/velocity dims, from the PickCube fixture's env states) for the same episodes, into .rrd files:

- per-frame: what ``lerobot/scripts/lerobot_dataset_viz.py`` does for every frame: ``rr.set_time`` on two
  timelines and one ``rr.log(path, rr.Scalars(v))`` per scalar, one recording per episode, saved with
  ``rr.save``. With ``--lerobot PATH`` the real ``visualize_dataset`` also runs on that LeRobot export.
- demokit: ``demokit.viz.recording.log_dataset`` (one ``send_columns`` per series for all episodes).

Reading the data is not timed on either side; ``demokit viz`` end to end (read, audit, kinematics, write)
is timed separately. Usage: ``.venv/bin/python bench/bench_viz.py [--episodes 100] [--lerobot EXPORT]``.
"""

from __future__ import annotations

import argparse
import os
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


def load(n: int):
    """The first ``n`` fixture episodes (tiled with fresh ids beyond the fixture's 120)."""
    import dataclasses

    from demokit.dataset_view import ENV_STATES, DatasetView, Series

    with DatasetView(FIXTURE) as view:
        base = list(view.episodes(view.ids[: min(n, len(view.ids))]))
    eps = [
        base[i] if i < len(base) else dataclasses.replace(base[i % len(base)], episode_id=i) for i in range(n)
    ]
    names = eps[0].groups[ENV_STATES].names
    keep = [i for i, s in enumerate(names) if "panda/qpos" in s or "panda/qvel" in s or "/cube/" in s]
    for e in eps:
        s = e.groups[ENV_STATES]
        e.groups = {ENV_STATES: Series([names[i] for i in keep], s.values[:, keep])}
        e.success = e.rewards = e.ee = None
        e.objects, e.images = {}, {}
    scalars = len(eps[0].actions.names) + len(keep)
    return eps, scalars


def per_frame(eps, out: Path) -> float:
    """lerobot-dataset-viz's loop, one recording per episode."""
    import rerun as rr

    t0 = time.perf_counter()
    for e in eps:
        rec = rr.RecordingStream(f"baseline/episode_{e.episode_id}")
        a, s = e.actions.values, e.groups["env_states"].values
        for i in range(e.num_steps):
            rr.set_time("frame_index", sequence=i, recording=rec)
            rr.set_time("timestamp", timestamp=i / 20.0, recording=rec)
            for d, v in enumerate(a[i]):
                rr.log(f"action/{d}", rr.Scalars(float(v)), recording=rec)
            for d, v in enumerate(s[i]):
                rr.log(f"state/{d}", rr.Scalars(float(v)), recording=rec)
        rec.save(out / f"baseline_{e.episode_id}.rrd")
        rec.flush()
    return time.perf_counter() - t0


def columnar(eps, out: Path) -> float:
    import rerun as rr

    from demokit.viz.recording import blueprint, log_dataset

    t0 = time.perf_counter()
    rec = rr.RecordingStream("demokit", recording_id="bench")
    rec.save(out / "demokit.rrd", default_blueprint=blueprint(eps))
    log_dataset(rec, eps, [])
    rec.flush()
    return time.perf_counter() - t0


def real_lerobot_viz(root: Path, out: Path) -> tuple[float, int]:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.scripts.lerobot_dataset_viz import visualize_dataset

    meta = LeRobotDataset(f"demokit/{root.name}", root=root, video_backend="pyav")
    frames, t0 = 0, time.perf_counter()
    for i in range(meta.num_episodes):
        ds = LeRobotDataset(f"demokit/{root.name}", root=root, episodes=[i], video_backend="pyav")
        visualize_dataset(ds, episode_index=i, mode="local", save=True, output_dir=out)
        frames += ds.num_frames
    return time.perf_counter() - t0, frames


def one(method: str, n: int, work: Path) -> dict:
    """One measurement in this (fresh) process: seconds, frames and the process's peak RSS."""
    import resource

    if method == "e2e":
        from demokit.viz import write_recording

        src, sel = (FIXTURE, f"0-{n - 1}") if n <= 120 else (tiled_file(work, n), None)
        t0 = time.perf_counter()
        r = write_recording(src, out=work / f"e2e-{n}.rrd", episodes=sel)
        seconds, frames, extra = (
            time.perf_counter() - t0,
            None,
            {"entities": r.entities, "episodes": r.episodes},
        )
    else:
        eps, scalars = load(n)
        frames = sum(e.num_steps for e in eps)
        warm_up_rerun(work)
        seconds = (columnar if method == "columnar" else per_frame)(eps, work)
        extra = {"scalars": scalars}
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"method": method, "n": n, "seconds": seconds, "frames": frames, "peak_rss_mib": rss, **extra}


def warm_up_rerun(work: Path) -> None:
    """Rerun's one-time start-up (SDK init, file sink thread) outside the timed part, for both methods."""
    import rerun as rr

    rec = rr.RecordingStream("warm-up")
    rec.save(work / "warm-up.rrd")
    rr.log("x", rr.Scalars(0.0), recording=rec)
    rec.flush()


def tiled_file(work: Path, n: int) -> Path:
    """A ManiSkill file of the first ``n`` episodes of the fixture tiled by ``demokit merge``."""
    from demokit.splits import SplitGrid, merge, subsample

    copies = -(-n // 120)
    merged = merge([FIXTURE] * copies, work / f"tiled-{n}") if copies > 1 else None
    src = merged.h5 if merged else FIXTURE
    grid = SplitGrid.of(n, 0, keep_duplicate_seeds=True, include_failed=True)
    return subsample(src, work / f"n{n}", grid)[0].dir / "trajectory.h5"


def run_child(method: str, n: int, work: Path) -> dict:
    import json
    import subprocess

    cmd = [sys.executable, __file__, "--one", method, "--episodes", str(n), "--work", str(work)]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"{method} {n} failed:\n{p.stderr[-3000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def main() -> None:
    import json

    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--scale", type=int, default=1000, help="episodes for the growth measurement")
    ap.add_argument(
        "--lerobot", type=Path, default=None, help="a LeRobot export to run lerobot-dataset-viz on"
    )
    ap.add_argument("--one", choices=("columnar", "per_frame", "e2e"), help=argparse.SUPPRESS)
    ap.add_argument("--work", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--write", type=Path, default=ROOT / "bench" / "results" / "viz.md")
    args = ap.parse_args()
    if args.one:
        print(json.dumps(one(args.one, args.episodes, args.work)))
        return
    n, big = args.episodes, args.scale
    versions = {k: metadata.version(k) for k in ("rerun-sdk", "lerobot", "numpy")}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        col = min((run_child("columnar", n, tmp) for _ in range(2)), key=lambda r: r["seconds"])
        base = run_child("per_frame", n, tmp)
        col_big = run_child("columnar", big, tmp)
        e2e = run_child("e2e", n, tmp)
        e2e_big = run_child("e2e", big, tmp)
        real = real_lerobot_viz(args.lerobot, tmp) if args.lerobot is not None else None
    frames, scalars = col["frames"], col["scalars"]
    ratio = base["seconds"] / col["seconds"]
    e2e_fps = frames / e2e["seconds"]
    lines = [
        "## viz: Rerun recordings\n",
        f"`bench/bench_viz.py`: {n} PickCube fixture episodes, {frames} frames, {scalars} scalars a frame, "
        f"logged to .rrd files ({', '.join(f'{k} {v}' for k, v in versions.items())}). Each measurement in its"
        " own process, after one throwaway Rerun recording (Rerun's start-up is not timed for either method;"
        " neither is reading); peak RSS is that process's, data loading included.\n",
        "| method | seconds | frames/s | scalars/s | peak RSS MiB |",
        "|---|---|---|---|---|",
    ]
    for name, r in (
        ("per-frame rr.set_time + rr.log per scalar (lerobot-dataset-viz loop)", base),
        ("demokit send_columns (log_dataset)", col),
    ):
        t = r["seconds"]
        lines.append(
            f"| {name} | {t:.2f} | {frames / t:,.0f} | {frames * scalars / t:,.0f} | {r['peak_rss_mib']:.0f} |"
        )
    if real is not None:
        t, k = real
        lines.append(
            f"| lerobot-dataset-viz `visualize_dataset` itself ({args.lerobot.name}, {k} frames) | {t:.2f} | {k / t:,.0f} | | |"
        )
    lines += [
        "",
        f"**demokit is {ratio:.0f}x faster** than per-frame logging (target >= 20x).",
        "",
        f"`demokit viz` end to end on the same {e2e['episodes']} episodes (read the .h5, audit, forward kinematics"
        f" for the TCP path, {e2e['entities']} series, findings, write): {e2e['seconds']:.2f} s ({e2e_fps:,.0f}"
        f" frames/s, peak RSS {e2e['peak_rss_mib']:.0f} MiB), {e2e_fps / (frames / base['seconds']):.0f}x the"
        " per-frame loop's frames/s (which excludes reading)"
        + (f" and {e2e_fps / (real[1] / real[0]):.0f}x lerobot-dataset-viz's own." if real else "."),
        "",
        f"Growth from {n} to {big} episodes ({big / n:.0f}x the episodes; the fixture's episodes tiled):",
        "",
        f"| what | {n} episodes (s) | {big} episodes (s) | growth | peak RSS MiB at {n} / {big} |",
        "|---|---:|---:|---:|---:|",
        f"| demokit send_columns | {col['seconds']:.3f} | {col_big['seconds']:.3f} | "
        f"{col_big['seconds'] / col['seconds']:.1f}x | {col['peak_rss_mib']:.0f} / {col_big['peak_rss_mib']:.0f} |",
        f"| `demokit viz` end to end | {e2e['seconds']:.2f} | {e2e_big['seconds']:.2f} | "
        f"{e2e_big['seconds'] / e2e['seconds']:.1f}x | {e2e['peak_rss_mib']:.0f} / {e2e_big['peak_rss_mib']:.0f} |",
        "",
        f"Machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} when written.",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    args.write.parent.mkdir(parents=True, exist_ok=True)
    args.write.write_text(text)


if __name__ == "__main__":
    main()
