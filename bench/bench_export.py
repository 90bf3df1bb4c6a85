"""Export throughput and peak memory, side by side in one run, each case in its own process.

- LeRobot, state-only, N episodes: demokit's export (whole-episode buffers; and --workers 2: shards joined by
  LeRobot's aggregate_datasets) vs the loop LeRobot's docs show (add_frame per frame, save_episode per
  episode) on the same packed frames.
- zarr: demokit's export vs writing the same concatenated arrays with zarr directly (same codec, chunks).

Input: a few fixture episodes replayed to state obs by ManiSkill's own replay tool, tiled to N episodes
(the write path does not care that episodes repeat). Writes bench/results/export.md.

    .venv/bin/python bench/bench_export.py [--episodes 100] [--replay 8]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = (
    ROOT.parent / "shared" / "fixtures" / "maniskill" / "PickCube-v1" / "motionplanning" / "trajectory.h5"
)
CASES = ("lerobot_docs_loop", "demokit_lerobot", "demokit_lerobot_w2", "zarr_direct", "demokit_zarr")


def make_input(work: Path, n_episodes: int, n_replay: int) -> Path:
    """A state-obs PickCube file of ``n_episodes`` episodes (``n_replay`` replayed ones, tiled)."""
    from demokit.converters.maniskill import ManiSkillWriter
    from demokit.sources.maniskill import ManiSkillSource

    small = work / "replay" / "trajectory.h5"
    small.parent.mkdir(parents=True)
    (work / "input").mkdir()
    with ManiSkillSource(FIXTURE) as src, ManiSkillWriter(small, src.env_info, "bench", "subset") as w:
        for ep in src.episodes(src.ids[:n_replay]):
            w.write(ep)
    cmd = [sys.executable, "-m", "mani_skill.trajectory.replay_trajectory", "--traj-path", str(small),
           "--save-traj", "--obs-mode", "state", "-c", "pd_ee_delta_pos", "-b", "physx_cpu",
           "--count", str(n_replay)]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True, cwd=small.parent)
    replayed = small.parent / "trajectory.state.pd_ee_delta_pos.physx_cpu.h5"
    big = work / "input" / "trajectory.h5"
    with ManiSkillSource(replayed) as src, ManiSkillWriter(big, src.env_info, "bench", "tiled") as w:
        recs = src.records
        for i in range(n_episodes):
            w.copy_from(src.h5, recs[i % len(recs)], new_id=i)
    return big


def _packed(path: Path):
    """The frames both LeRobot paths write (read + packed by the same code)."""
    from demokit.converters.frames import episode_frames, task_text
    from demokit.export import resolve_layout
    from demokit.sources.maniskill import ManiSkillSource

    src = ManiSkillSource(path)
    layout = resolve_layout([src.env_id], src.control_mode)
    for ep in src.episodes(with_states=False):
        yield layout, episode_frames(ep, src.env_id, layout, task_text(src.env_id), str(path))


def case_lerobot_docs_loop(path: Path, out: Path) -> int:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from demokit.converters.lerobot import lerobot_features
    from demokit.export import _quiet

    _quiet()
    ds, frames = None, 0
    for layout, fr in _packed(path):
        if ds is None:
            ds = LeRobotDataset.create("bench/docs", fps=20, root=out, features=lerobot_features(layout),
                                       use_videos=False)  # fmt: skip
        a = fr.arrays
        for t in range(fr.length):
            ds.add_frame({
                "observation.state": a["observation.state"][t],
                "observation.environment_state": a["observation.environment_state"][t],
                "action": a["action"][t], "next.reward": a["next.reward"][t : t + 1],
                "next.done": a["next.done"][t : t + 1], "next.success": a["next.success"][t : t + 1],
                "task": fr.task,
            })  # fmt: skip
        ds.save_episode()
        frames += fr.length
    ds.finalize()
    return frames


def case_demokit_lerobot(path: Path, out: Path, workers: int = 1) -> int:
    from demokit.export import export_dataset, quiet_env

    quiet_env()
    return export_dataset([path], "lerobot", out, workers=workers).frames


def case_zarr_direct(path: Path, out: Path) -> int:
    import numpy as np
    import zarr

    from demokit.converters.zarr_store import compressor, time_chunks

    parts: dict[str, list] = {"state": [], "action": [], "reward": [], "done": [], "success": []}
    ends = []
    for _, fr in _packed(path):
        a = fr.arrays
        parts["state"].append(np.concatenate([a["observation.state"], a["observation.environment_state"]], 1))
        parts["action"].append(a["action"])
        parts["reward"].append(a["next.reward"])
        parts["done"].append(a["next.done"])
        parts["success"].append(a["next.success"])
        ends.append(fr.length + (ends[-1] if ends else 0))
    g = zarr.open_group(str(out), mode="w", zarr_format=2)
    for k, v in parts.items():
        arr = np.concatenate(v)
        g.create_array(
            f"data/{k}", data=arr, chunks=time_chunks(arr.shape[1:], arr.dtype), compressors=compressor()
        )
    g.create_array("meta/episode_ends", data=np.asarray(ends, np.int64), compressors=compressor())
    return int(ends[-1])


def case_demokit_zarr(path: Path, out: Path) -> int:
    from demokit.export import export_dataset

    return export_dataset([path], "zarr", out).frames


def run_one(name: str, path: Path, out: Path) -> dict:
    t0 = time.perf_counter()
    if name == "demokit_lerobot_w2":
        frames = case_demokit_lerobot(path, out, workers=2)
    else:
        frames = globals()[f"case_{name}"](path, out)
    dt = time.perf_counter() - t0
    peak_self = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    peak_kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return {"case": name, "frames": frames, "seconds": dt, "fps": frames / dt,
            "peak_rss_mib": max(peak_self, peak_kids) / 1024}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--replay", type=int, default=8)
    ap.add_argument("--one", choices=CASES)
    ap.add_argument("--input", type=Path)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    if args.one:  # child process: one case, JSON on stdout
        print(json.dumps(run_one(args.one, args.input, args.out)))
        return
    work = Path(tempfile.mkdtemp(prefix="bench_export_"))
    try:
        path = make_input(work, args.episodes, args.replay)
        rows = []
        for name in CASES:
            out = work / f"out-{name}"
            r = subprocess.run([sys.executable, __file__, "--one", name, "--input", str(path), "--out", str(out)],
                               capture_output=True, text=True)  # fmt: skip
            if r.returncode != 0:
                raise SystemExit(f"{name} failed:\n{r.stderr[-3000:]}")
            rows.append(json.loads(r.stdout.strip().splitlines()[-1]))
            print(rows[-1], flush=True)
        write_report(rows, args.episodes)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def write_report(rows: list[dict], episodes: int) -> None:
    by = {r["case"]: r for r in rows}
    versions = ", ".join(
        f"{n} {metadata.version(n)}" for n in ("lerobot", "zarr", "numcodecs", "mani-skill", "numpy")
    )
    base_lr, base_z = by["lerobot_docs_loop"], by["zarr_direct"]
    lines = [
        "## Export (`demokit export`)\n",
        f"State-only PickCube export of {episodes} episodes ({base_lr['frames']} frames), each case in its own "
        f"process, one run, side by side (machine shared with other jobs: compare ratios). Versions: {versions}.\n",
        "| case | seconds | frames/s | ratio | peak RSS MiB |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, ref in (("lerobot_docs_loop", base_lr), ("demokit_lerobot", base_lr), ("demokit_lerobot_w2", base_lr),
                      ("zarr_direct", base_z), ("demokit_zarr", base_z)):  # fmt: skip
        r = by[name]
        lines.append(f"| {name} | {r['seconds']:.2f} | {r['fps']:.0f} | {r['fps'] / ref['fps']:.2f}x "
                     f"| {r['peak_rss_mib']:.0f} |")  # fmt: skip
    lines += [
        "",
        "- `lerobot_docs_loop`: LeRobot's documented loop (`add_frame` per frame, `save_episode` per episode, "
        "`finalize`) on the same packed frames; ratio column for LeRobot rows is against it.",
        "- `demokit_lerobot`: `export_dataset(..., 'lerobot')` end to end (read .h5, pack to the layout, whole-episode "
        "`save_episode` buffers, stats, manifest with input SHA-256); `_w2`: `--workers 2`, two shards written in "
        "parallel and joined by `lerobot.datasets.aggregate.aggregate_datasets`.",
        "- `zarr_direct`: the same arrays concatenated and written with `zarr.create_array` (format 2, same Blosc codec "
        "and time chunks); ratio column for zarr rows is against it (>= 0.5x meets 'within 2x').",
        "- Peak RSS includes the interpreter and imports (torch, lerobot); for `_w2` it is the larger of the parent "
        "and one worker.",
        f"- Load average when the report was written: {', '.join(f'{x:.1f}' for x in os.getloadavg())} "
        f"(on {os.cpu_count()} cores).",
        "- Where the LeRobot time goes: `save_episode` per episode. Most of it was LeRobot's per-row "
        "`embed_images` map, an identity for datasets without `image` features; demokit skips that pass (same "
        "parquet columns, values and features metadata; tests/test_export.py checks). What is left is LeRobot's "
        "`datasets.Dataset.from_dict` (fingerprint hashing) and per-episode stats, paid by both paths.",
        "",
    ]
    out = ROOT / "bench" / "results" / "export.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines))
    print(out.read_text())


if __name__ == "__main__":
    main()
