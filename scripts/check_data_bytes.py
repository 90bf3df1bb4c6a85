"""Print the SHA-256 of the data files demokit writes, so a refactor can be checked for unchanged bytes.

Run it before and after a change and compare the outputs (``diff``): every line is ``sha256  case/file``.
Each case is one ``demokit`` command line run in a fresh folder (generate, replay, subsample, export to
both formats); to cover more, append cases to ``CASES``. An argument may name an earlier case's output
folder as ``{case_name}`` (the case's name with ``-`` as ``_``); a data file ``**`` stands for every file
the case wrote except its manifests and cards (``NOT_DATA``). JSON files are hashed after dropping the top-level
keys in ``VOLATILE_JSON_KEYS`` (none today: ManiSkill's trajectory.json holds no timestamp); manifests
and cards are not data and are not hashed.

Usage: python scripts/check_data_bytes.py [--work DIR] [--only NAME ...] [--reuse DIR]
``--reuse DIR``: a case ``--only`` leaves out is read from ``DIR/<case>`` (an earlier run's ``--work``) when
a later case names it, so the exports can be rechecked without replaying again.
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

FIXTURES = Path(__file__).resolve().parents[1] / "demos" / "maniskill"
TRAJECTORY_FILES = ["trajectory.h5", "trajectory.json", "failed/trajectory.h5", "failed/trajectory.json"]
NOT_DATA = ("manifest.json", "README.md")  # file names that are not data (manifests, cards)
ALL_FILES = "**"


def generate_case(
    env: str, workers: int, *flags: str, tag: str = "", expert: str = "scripted"
) -> tuple[str, list[str], list[str]]:
    """A scripted ``demokit generate`` case from seed 4200 that keeps its failures."""
    args = ["generate", "--env", env, "--expert", expert, "--seed", "4200", "--keep-failed", *flags]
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
    # the fast profile (the scripted default before the smooth one): its trajectory.h5 holds the bytes
    # `--expert scripted` wrote before (its trajectory.json differs only in source_desc, which names the spec)
    *(generate_case(env, 1, "--n", "3", tag="-fast", expert="scripted:fast") for env in ("PushCube-v1", "PickCube-v1")),
    # a step limit the attempts miss: episodes in failed/, and a run stopped at --max-attempts (exit 1)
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
    ("replay-PushCube-v1-w2", ["replay", str(FIXTURES / "PushCube-v1" / "motionplanning" / "trajectory.h5"),
                            "--control-mode", "pd_ee_delta_pos", "--obs-mode", "state", "--count", "3",
                            "--workers", "2", "--out", "{out}"], TRAJECTORY_FILES[:2]),
]  # fmt: skip


def fixture(env: str) -> str:
    """The embedded motion-planning demos of ``env`` (``DEMOKIT_FIXTURES`` overrides their folder)."""
    root = Path(os.environ.get("DEMOKIT_FIXTURES", FIXTURES))
    return str(root / env / "motionplanning" / "trajectory.h5")


def replay_case(env: str, *flags: str, tag: str = "") -> tuple[str, list[str], list[str]]:
    """``demokit replay`` of the first few fixture episodes of ``env`` to state observations."""
    args = ["replay", fixture(env), "--obs-mode", "state", "--count", "4", *flags, "--out", "{out}"]
    return f"replay-{env}{tag}", args, TRAJECTORY_FILES[:2]


def export_case(name: str, fmt: str, inputs: list[str], *flags: str) -> tuple[str, list[str], list[str]]:
    """``demokit export --format fmt`` of earlier cases' trajectories (``{case}/trajectory.h5``)."""
    paths = [f"{{{i}}}/trajectory.h5" for i in inputs]
    return f"export-{fmt}-{name}", ["export", *paths, "--format", fmt, *flags, "--out", "{out}"], [ALL_FILES]


CASES += [
    replay_case("PushCube-v1"),
    replay_case("PickCube-v1", "--workers", "2", "--record-rewards", tag="-w2"),
    replay_case("PickCube-v1", "--control-mode", "pd_ee_delta_pos", tag="-ee"),
    (
        "subsample-PushCube-v1",
        ["subsample", "{replay_PushCube_v1}/trajectory.h5", "--sizes", "1,2", "--seeds", "0,1", "--val", "1"]
        + ["--out", "{out}"],
        [f"n{n}-seed{s}/{f}" for n in (1, 2) for s in (0, 1) for f in TRAJECTORY_FILES[:2]]
        + [f"val-seed{s}/{f}" for s in (0, 1) for f in TRAJECTORY_FILES[:2]],
    ),
    export_case("own", "lerobot", ["replay_PushCube_v1"]),
    export_case("own", "zarr", ["replay_PushCube_v1"]),
    export_case("w2", "lerobot", ["replay_PickCube_v1_w2"], "--workers", "2", "--task", "pick it"),
    *(
        export_case(
            "union",
            fmt,
            ["replay_PushCube_v1", "replay_PickCube_v1_w2"],
            "--pad-to",
            "PickCube-v1,PushCube-v1",
        )
        for fmt in ("lerobot", "zarr")
    ),
    export_case(
        "mix",
        "zarr",
        ["replay_PushCube_v1", "replay_PickCube_v1_w2"],
        "--pad-to",
        "PickCube-v1,PushCube-v1",
        "--align",
        "tail",
        "--mix",
        "0.6",
        "--seed",
        "3",
    ),  # fmt: skip
]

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


def expand(out: Path, files: list[str]) -> list[str]:
    """The case's data files, ``**`` expanded to every file under ``out`` but manifests and cards."""
    found: list[str] = []
    for f in files:
        if f != ALL_FILES:  # a name or a glob pattern (a missing name is reported as "missing")
            found.extend(sorted(p.relative_to(out).as_posix() for p in out.glob(f)) or [f])
            continue
        every = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
        found.extend(p for p in every if Path(p).name not in NOT_DATA)
    return found


def run_case(name: str, args: list[str], work: Path, done: dict[str, Path]) -> Path:
    """Run one case's command into ``work/name``; exit with its stderr when it fails."""
    out = work / name
    filled = [a.format(out=out, **{k.replace("-", "_"): v for k, v in done.items()}) for a in args]
    proc = subprocess.run(  # cwd: the work folder, so PYTHONPATH (not this tree) picks demokit
        [sys.executable, "-m", "demokit", *filled], capture_output=True, text=True, cwd=work
    )
    if proc.returncode not in (0, 1):  # 1: generate stopped short of --n; its output is still written
        sys.exit(f"{name}: demokit exited {proc.returncode}: {proc.stderr.strip()[-2000:]}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, help="folder for the outputs (default: a temporary one)")
    ap.add_argument("--only", nargs="*", help="case names to run (default: all)")
    ap.add_argument("--reuse", type=Path, help="an earlier --work: outputs of the cases --only leaves out")
    a = ap.parse_args()
    import demokit

    print(f"# demokit from {Path(demokit.__file__).parent}", file=sys.stderr)
    work = a.work or Path(tempfile.mkdtemp(prefix="data-bytes-"))
    work.mkdir(parents=True, exist_ok=True)
    os.environ.pop("DEMOKIT_PROGRESS", None)  # no progress bars in the captured stderr
    done: dict[str, Path] = {}
    for name, args, files in CASES:
        if a.only and name not in a.only:
            if a.reuse is not None and (a.reuse / name).is_dir():
                done[name] = a.reuse / name
            continue
        done[name] = run_case(name, args, work, done)
        for f in expand(done[name], files):
            print(f"{file_digest(done[name] / f)}  {name}/{f}", flush=True)


if __name__ == "__main__":
    main()
