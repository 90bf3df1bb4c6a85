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

from results_md import write_result

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = ROOT / "demos" / "maniskill" / "PickCube-v1" / "motionplanning" / "trajectory.h5"
CASES = ("lerobot_docs_loop", "demokit_lerobot", "demokit_lerobot_w2", "zarr_direct", "demokit_zarr")


def make_input(work: Path, n_episodes: int, n_replay: int) -> Path:
    """A state-obs PickCube file of ``n_episodes`` episodes (``n_replay`` replayed ones, tiled)."""
    from demokit.formats.maniskill.read import ManiSkillSource
    from demokit.formats.maniskill.write import ManiSkillWriter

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
    from demokit.export.inputs import resolve_layout
    from demokit.formats.export_frames import episode_frames, task_text
    from demokit.formats.maniskill.read import ManiSkillSource

    src = ManiSkillSource(path)
    layout = resolve_layout([src.env_id], src.control_mode)
    for ep in src.episodes(with_states=False):
        yield layout, episode_frames(ep, src.env_id, layout, task_text(src.env_id), str(path))


def case_lerobot_docs_loop(path: Path, out: Path) -> int:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from demokit.export.lerobot_format import quiet_datasets
    from demokit.formats.lerobot.write import lerobot_features

    quiet_datasets()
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
    from demokit.export.run import export_dataset, quiet_env

    quiet_env()
    return export_dataset([path], "lerobot", out, workers=workers).frames


def case_zarr_direct(path: Path, out: Path) -> int:
    import numpy as np
    import zarr

    from demokit.formats.zarr.write import compressor, time_chunks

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
    from demokit.export.run import export_dataset

    return export_dataset([path], "zarr", out).frames


# what each case imports before its clock starts (both sides of a comparison import the same stack)
IMPORTS = {
    "lerobot": ["torch", "lerobot.datasets.lerobot_dataset", "lerobot.datasets.aggregate", "demokit.export",
                "demokit.formats.lerobot.write", "demokit.formats.maniskill.read"],
    "zarr": ["zarr", "numcodecs", "demokit.export", "demokit.formats.zarr.write",
             "demokit.formats.maniskill.read"],
}  # fmt: skip


def run_one(name: str, path: Path, out: Path) -> dict:
    import importlib

    from demokit.pool import allow_fork

    allow_fork(True)  # one export per fresh process, as `demokit export` runs (its CLI allows fork)

    t_start = time.perf_counter()
    for mod in IMPORTS["zarr" if "zarr" in name else "lerobot"]:
        importlib.import_module(mod)
    t0 = time.perf_counter()
    if name == "demokit_lerobot_w2":
        frames = case_demokit_lerobot(path, out, workers=2)
    else:
        frames = globals()[f"case_{name}"](path, out)
    dt = time.perf_counter() - t0
    peak_self = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    peak_kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return {"case": name, "frames": frames, "seconds": dt, "imports_s": t0 - t_start, "fps": frames / dt,
            "peak_rss_mib": max(peak_self, peak_kids) / 1024}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, nargs="+", default=[100, 1000])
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
        runs = {}
        for n in args.episodes:
            path = make_input(work / f"n{n}", n, args.replay)
            rows = []
            for name in CASES:
                out = work / f"n{n}" / f"out-{name}"
                cmd = [sys.executable, __file__, "--one", name, "--input", str(path), "--out", str(out)]
                # cold: nothing remembered about the input (demokit.filecache), like a freshly written split
                r = subprocess.run(
                    cmd, capture_output=True, text=True, env={**os.environ, "DEMOKIT_FILE_CACHE": "0"}
                )
                if r.returncode != 0:
                    raise SystemExit(f"{name} failed:\n{r.stderr[-3000:]}")
                rows.append(json.loads(r.stdout.strip().splitlines()[-1]))
                print(n, rows[-1], flush=True)
                shutil.rmtree(out, ignore_errors=True)
            runs[n] = rows
        write_report(runs)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def write_report(runs: dict[int, list[dict]]) -> None:
    versions = ", ".join(
        f"{m} {metadata.version(m)}" for m in ("lerobot", "zarr", "numcodecs", "mani-skill", "numpy")
    )
    first = min(runs)
    by = {r["case"]: r for r in runs[first]}
    lines = [
        "## Export (`demokit export`)\n",
        f"State-only PickCube export of {first} episodes ({by['demokit_lerobot']['frames']} frames), each case in"
        f" its own process, side by side in one run. Versions: {versions}.\n",
        "Write time starts after the case's imports (torch + LeRobot, or zarr: the same for both sides of a"
        " comparison); the process total adds them. Throughput ratios are on write time.\n",
        "| case | write s | frames/s | ratio | imports s | process total s | ratio on total | peak RSS MiB |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    ref_of = {"lerobot": "lerobot_docs_loop", "zarr": "zarr_direct"}
    for name in CASES:
        r, ref = by[name], by[ref_of["zarr" if "zarr" in name else "lerobot"]]
        total, ref_total = r["seconds"] + r["imports_s"], ref["seconds"] + ref["imports_s"]
        lines.append(f"| {name} | {r['seconds']:.2f} | {r['fps']:.0f} | {r['fps'] / ref['fps']:.2f}x | "
                     f"{r['imports_s']:.1f} | {total:.2f} | {ref_total / total:.2f}x | {r['peak_rss_mib']:.0f} |")  # fmt: skip
    if len(runs) > 1:
        sizes = sorted(runs)
        lines += ["", f"Growth from {sizes[0]} to {sizes[-1]} episodes (write s; linear growth would be "
                  f"{sizes[-1] / sizes[0]:.0f}x):", "",
                  "| case | " + " | ".join(f"{n} episodes" for n in sizes) + " | growth | peak RSS MiB at "
                  f"{sizes[-1]} | ratio at {sizes[-1]} |",
                  "|---|" + "---:|" * (len(sizes) + 3)]  # fmt: skip
        last = {r["case"]: r for r in runs[sizes[-1]]}
        for name in CASES:
            t = [{r["case"]: r for r in runs[n]}[name]["seconds"] for n in sizes]
            ref = last[ref_of["zarr" if "zarr" in name else "lerobot"]]
            lines.append(f"| {name} | " + " | ".join(f"{x:.2f}" for x in t) + f" | {t[-1] / t[0]:.1f}x | "
                         f"{last[name]['peak_rss_mib']:.0f} | {last[name]['fps'] / ref['fps']:.2f}x |")  # fmt: skip
    lines += [
        "",
        "- `lerobot_docs_loop`: LeRobot's documented loop (`add_frame` per frame, `save_episode` per episode, "
        "`finalize`) on the same packed frames; ratio column for LeRobot rows is against it.",
        "- `demokit_lerobot`: `export_dataset(..., 'lerobot')` end to end (read .h5, pack to the layout, whole-episode "
        "`save_episode` buffers, stats, manifest with input SHA-256); `_w2`: `--workers 2`, two shards written in "
        "parallel (forked after the imports) and joined by `lerobot.datasets.aggregate.aggregate_datasets`.",
        "- `zarr_direct`: the same arrays concatenated and written with `zarr.create_array` (format 2, same Blosc codec "
        "and time chunks); ratio column for zarr rows is against it (>= 0.5x meets 'within 2x').",
        "- demokit runs cold (`DEMOKIT_FILE_CACHE=0`): it hashes the input and checks its structure, as on a"
        " split written moments before.",
        "- Peak RSS includes the interpreter and imports (torch, lerobot); for `_w2` it is the larger of the parent "
        "and one worker.",
        f"- Load average when the report was written: {', '.join(f'{x:.1f}' for x in os.getloadavg())} "
        f"(on {os.cpu_count()} cores).",
        "- Where the LeRobot time goes: `save_episode` per episode. demokit hands it whole-episode buffers and skips"
        " three passes whose results never reach the files (`demokit.formats.lerobot.write.lean_save_episode`: the"
        " identity `embed_images` map, `datasets`' dill fingerprint of the one-episode buffer, a pandas task"
        " lookup per frame; tests/export/test_export.py compares every file with LeRobot's plain save). What is left is"
        " LeRobot's per-episode stats (quantile histograms, about half), `datasets` encoding and the"
        " stats/info JSON LeRobot rewrites after every episode, paid by both paths.",
        "- `--workers 2` pays LeRobot's `aggregate_datasets` (it reloads each shard's metadata through"
        " `datasets`), so it only helps on large exports.",
        "",
    ]
    write_result("export", lines, end="")


if __name__ == "__main__":
    main()
