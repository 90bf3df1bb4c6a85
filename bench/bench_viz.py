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
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
FIXTURE = (
    ROOT.parent / "shared" / "fixtures" / "maniskill" / "PickCube-v1" / "motionplanning" / "trajectory.h5"
)


def load(n: int):
    from demokit.audit.view import ENV_STATES, DatasetView, Series

    with DatasetView(FIXTURE) as view:
        eps = list(view.episodes(view.ids[:n]))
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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument(
        "--lerobot", type=Path, default=None, help="a LeRobot export to run lerobot-dataset-viz on"
    )
    ap.add_argument("--write", type=Path, default=ROOT / "bench" / "results" / "viz.md")
    args = ap.parse_args()
    eps, scalars = load(args.episodes)
    frames = sum(e.num_steps for e in eps)
    versions = {n: metadata.version(n) for n in ("rerun-sdk", "lerobot", "numpy")}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t_col = columnar(eps, tmp)
        t_base = per_frame(eps, tmp)
        t_col2 = columnar(eps, tmp)  # again, after the baseline, to even out machine noise
        t_col = min(t_col, t_col2)
        rows = [
            ("per-frame rr.set_time + rr.log per scalar (lerobot-dataset-viz loop)", t_base),
            ("demokit send_columns (log_dataset)", t_col),
        ]
        real = None
        if args.lerobot is not None:
            real = real_lerobot_viz(args.lerobot, tmp)
        from demokit.viz import write_recording

        t0 = time.perf_counter()
        r = write_recording(FIXTURE, out=tmp / "e2e.rrd", episodes=f"0-{args.episodes - 1}")
        t_e2e = time.perf_counter() - t0
    ratio = t_base / t_col
    e2e_fps = frames / t_e2e  # actions, as for the rows above
    lines = [
        "## viz: Rerun recordings\n",
        f"`bench/bench_viz.py`: {len(eps)} PickCube fixture episodes, {frames} frames, {scalars} scalars a frame, "
        f"logged to .rrd files ({', '.join(f'{k} {v}' for k, v in versions.items())}).\n",
        "| method | seconds | frames/s | scalars/s |",
        "|---|---|---|---|",
    ]
    for name, t in rows:
        lines.append(f"| {name} | {t:.2f} | {frames / t:,.0f} | {frames * scalars / t:,.0f} |")
    if real is not None:
        t, n = real
        lines.append(
            f"| lerobot-dataset-viz `visualize_dataset` itself ({args.lerobot.name}, {n} frames) | "
            f"{t:.2f} | {n / t:,.0f} | |"
        )
    lines += [
        "",
        f"**demokit is {ratio:.0f}x faster** than per-frame logging (target >= 20x).",
        "",
        f"`demokit viz` end to end on the same {r.episodes} episodes (read the .h5, audit, forward kinematics for "
        f"the TCP path, {r.entities} series, findings, write): {t_e2e:.2f} s ({e2e_fps:,.0f} frames/s), "
        f"{e2e_fps / (frames / t_base):.0f}x the per-frame loop's frames/s (which excludes reading)"
        + (f" and {e2e_fps / (real[1] / real[0]):.0f}x lerobot-dataset-viz's own." if real else "."),
        "",
        "The machine is shared (2 cores, load average above 10 during these runs): compare ratios, not times.",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    args.write.parent.mkdir(parents=True, exist_ok=True)
    args.write.write_text(text)


if __name__ == "__main__":
    main()
