"""Print the SHA-256 of the data files demokit writes, so a refactor can be checked for unchanged bytes.

Run it before and after a change and compare the outputs (``diff``): every line is ``sha256  case/file``.
Each case is one ``demokit`` command line run in a fresh folder. To cover more commands (replay,
subsample, export), append cases to ``CASES``; an argument may name an earlier case's output folder as
``{case_name}`` (the case's name with ``-`` as ``_``). JSON files are hashed after dropping the top-level
keys in ``VOLATILE_JSON_KEYS`` (none today: ManiSkill's trajectory.json holds no timestamp); manifests
and cards are not data and are not hashed.

Usage: python scripts/check_data_bytes.py [--work DIR] [--only NAME ...]
``PYTHONPATH`` picks the demokit tree under test (each case runs as ``python -m demokit``), e.g.
    git worktree add /tmp/base 3710755
    PYTHONPATH=/tmp/base python scripts/check_data_bytes.py > before.txt
    PYTHONPATH=. python scripts/check_data_bytes.py > after.txt && diff before.txt after.txt
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

FIXTURES = (
    Path(os.environ.get("DEMOKIT_SHARED", Path(__file__).resolve().parents[2] / "shared"))
    / "fixtures"
    / "maniskill"
)
TRAJECTORY_FILES = ["trajectory.h5", "trajectory.json", "failed/trajectory.h5", "failed/trajectory.json"]


def generate_case(env: str, workers: int, *flags: str, tag: str = "") -> tuple[str, list[str], list[str]]:
    """A scripted ``demokit generate`` case from seed 4200 that keeps its failures."""
    args = ["generate", "--env", env, "--expert", "scripted", "--seed", "4200", "--keep-failed", *flags]
    return (
        f"generate-{env}{tag}-w{workers}",
        [*args, "--workers", str(workers), "--out", "{out}"],
        TRAJECTORY_FILES,
    )


# data files of an export (glob patterns: every file that matches is hashed)
EXPORT_FILES = {
    "lerobot": ["data/**/*.parquet", "meta/info.json", "meta/stats.json", "meta/tasks.parquet",
                "meta/episodes/**/*.parquet", "videos/**/*.mp4"],
    "zarr": ["data/*/[0-9]*", "meta/episode_ends/[0-9]*", "stats.json", "layout.json"],
}  # fmt: skip

# (case name, demokit arguments ({out}: this case's folder, {case_name}: an earlier case's), data files)
CASES: list[tuple[str, list[str], list[str]]] = [
    *(generate_case(env, w, "--n", "3") for env in ("PushCube-v1", "PickCube-v1") for w in (1, 2)),
    # a step limit most attempts miss: episodes in failed/, and a run stopped at --max-attempts (exit 1)
    *(
        generate_case(
            "PickCube-v1", w, "--n", "2", "--max-attempts", "4", "--max-episode-steps", "12", tag="-short"
        )
        for w in (1, 2)
    ),
    # exports of a generated state file and of an rgb+state one (cameras: LeRobot video, zarr uint8)
    (
        "generate-PickCube-v1-rgb",
        ["generate", "--env", "PickCube-v1", "--expert", "scripted", "--seed", "4200", "--n", "2",
         "--obs-mode", "rgb+state", "--out", "{out}"],
        TRAJECTORY_FILES[:2],
    ),  # fmt: skip
    *(
        (f"export-{fmt}-{src}", ["export", f"{{{src.replace('-', '_')}}}/trajectory.h5", "--format", fmt,
                                 "--out", "{out}"], EXPORT_FILES[fmt])
        for src in ("generate-PickCube-v1-w1", "generate-PickCube-v1-rgb")
        for fmt in ("lerobot", "zarr")
    ),  # fmt: skip
    ("merge-PushCube-v1", ["merge", "{generate_PushCube_v1_w1}/trajectory.h5",
                           "{generate_PushCube_v1_w2}/trajectory.h5", "--out", "{out}"],
     ["trajectory.h5"]),  # its .json names the inputs' absolute paths (origins), which differ between runs
    ("replay-PushCube-v1", ["replay", str(FIXTURES / "PushCube-v1" / "motionplanning" / "trajectory.h5"),
                            "--control-mode", "pd_ee_delta_pos", "--obs-mode", "state", "--count", "3",
                            "--workers", "2", "--out", "{out}"], TRAJECTORY_FILES[:2]),
]  # fmt: skip

VOLATILE_JSON_KEYS: tuple[str, ...] = ()  # top-level keys dropped before a .json data file is hashed


def file_digest(path: Path) -> str:
    """SHA-256 of a data file (JSON without its volatile keys); "missing" when the case did not write it."""
    if not path.is_file():
        return "missing"
    data = path.read_bytes()
    if path.suffix == ".json" and VOLATILE_JSON_KEYS:
        doc = json.loads(data)
        for key in VOLATILE_JSON_KEYS:
            doc.pop(key, None)
        data = json.dumps(doc, sort_keys=True).encode()
    return hashlib.sha256(data).hexdigest()


def run_case(name: str, args: list[str], work: Path, done: dict[str, Path]) -> Path:
    """Run one case's command into ``work/name``; exit with its stderr when it fails."""
    out = work / name
    filled = [a.format(out=out, **{k.replace("-", "_"): v for k, v in done.items()}) for a in args]
    proc = subprocess.run([sys.executable, "-m", "demokit", *filled], capture_output=True, text=True)
    if proc.returncode not in (0, 1):  # 1: generate stopped short of --n; its output is still written
        sys.exit(f"{name}: demokit exited {proc.returncode}: {proc.stderr.strip()[-2000:]}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, help="folder for the outputs (default: a temporary one)")
    ap.add_argument("--only", nargs="*", help="case names to run (default: all)")
    a = ap.parse_args()
    import demokit

    print(f"# demokit from {Path(demokit.__file__).parent}", file=sys.stderr)
    work = a.work or Path(tempfile.mkdtemp(prefix="data-bytes-"))
    work.mkdir(parents=True, exist_ok=True)
    os.environ.pop("DEMOKIT_PROGRESS", None)  # no progress bars in the captured stderr
    done: dict[str, Path] = {}
    for name, args, files in CASES:
        if a.only and name not in a.only:
            continue
        done[name] = run_case(name, args, work, done)
        for f in files:
            for path in sorted(done[name].glob(f)) or [done[name] / f]:
                print(f"{file_digest(path)}  {name}/{path.relative_to(done[name])}", flush=True)


if __name__ == "__main__":
    main()
