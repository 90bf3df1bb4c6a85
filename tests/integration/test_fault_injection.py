"""Fault injection, in the spirit of SQLite's I/O-error tests: the Nth write below a command's output folder
fails with ENOSPC (and every later one: a full disk stays full), then with EIO (once), for N over the
writes the command makes on a small input. Each case must end with exit 2, one line on stderr naming a
path, no temporary sibling left, and the input and the old output (``--force`` over the first, sound run)
unchanged.

The failing write layer is ``faults/faultwrite.c``, an LD_PRELOAD library (it sees HDF5's, Arrow's,
zarr's and Python's writes alike), driven by ``faults/worker.py``, which runs one command many times in
one process. ``DEMOKIT_FAULT_EVERY_WRITE=1`` tries every N of every command (the default spreads a few N
over the slower exports).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from fixture_files import PUSH, REPO, write_subset

HERE = Path(__file__).parent / "faults"
ENOSPC, EIO = 28, 5
EVERY = os.environ.get("DEMOKIT_FAULT_EVERY_WRITE") == "1"

# name -> (argv, output, how many N per errno by default (None: every write))
COMMANDS = {
    "subsample": (["subsample", "{a}", "--n", "2", "--seed", "0", "--out", "{o}/splits", "--force"],
                  "{o}/splits/n2-seed0", None),
    "merge": (["merge", "{a}", "{a}", "--out", "{o}/merged", "--force"], "{o}/merged", 12),
    "export-zarr": (["export", "{s}", "--format", "zarr", "--out", "{o}/z", "--force"], "{o}/z", 4),
    "export-lerobot": (["export", "{s}", "--format", "lerobot", "--out", "{o}/l", "--force"], "{o}/l", 3),
    "replay": (["replay", "{a}", "-c", "pd_ee_delta_pos", "--out", "{o}/r", "--force"], "{o}/r", 2),
}  # fmt: skip


@pytest.fixture(scope="module")
def shim(tmp_path_factory) -> Path:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler for the LD_PRELOAD write layer")
    so = tmp_path_factory.mktemp("shim") / "faultwrite.so"
    subprocess.run(
        [cc, "-O2", "-shared", "-fPIC", "-o", str(so), str(HERE / "faultwrite.c"), "-ldl"], check=True
    )
    return so


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    from stand_in_data import state_obs_file

    root = tmp_path_factory.mktemp("faults-in")
    return {
        "a": write_subset(PUSH, root / "a" / "trajectory.h5", [0, 1]),
        "s": state_obs_file(root / "s" / "trajectory.h5"),
    }


def _problems(case: dict, out: Path) -> list[str]:
    """What is wrong with one failed-write case (empty: it ended as it must)."""
    lines = [ln for ln in case["stderr"].splitlines() if ln.strip()]
    probs = []
    if case["rc"] != 2:
        probs.append(f"exit {case['rc']}")
    if len(lines) != 1 or "Traceback" in case["stderr"]:
        probs.append(f"{len(lines)} stderr lines")
    elif not lines[0].startswith("demokit: error: ") or str(out.parent) not in lines[0]:
        probs.append(f"the line names no output path: {lines[0]!r}")
    if case["left"]:
        probs.append(f"left {case['left']}")
    if not case["old_unchanged"]:
        probs.append("the old output changed")
    if not case["inputs_unchanged"]:
        probs.append("an input changed")
    return probs


def _run(name: str, shim: Path, inputs: dict[str, Path], tmp_path: Path) -> None:
    argv, out, most = COMMANDS[name]
    fill = {"a": inputs["a"], "s": inputs["s"], "o": tmp_path / "out"}
    out = Path(out.format(**fill))
    out.parent.mkdir(parents=True)
    spec = {
        "argv": [a.format(**fill) for a in argv],
        "out": str(out),
        "inputs": [str(p.parent) for p in inputs.values()],
        "errnos": [ENOSPC, EIO],
        "most": None if EVERY else most,
    }
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    env = {
        **os.environ,
        "LD_PRELOAD": str(shim),
        "PYTHONPATH": os.pathsep.join([str(REPO), str(REPO / "tests" / "support")]),
    }
    proc = subprocess.run(
        [sys.executable, str(HERE / "worker.py"), str(tmp_path / "spec.json"), str(tmp_path / "res.json")],
        env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    first, *cases = json.loads((tmp_path / "res.json").read_text())
    assert first["rc"] == 0 and first["writes"] > 0, first["stderr"]
    assert len(cases) >= 2
    failures = [
        f"write {c['n']} of {first['writes']} failing with errno {c['errno']}: {'; '.join(p)}\n  {c['stderr'][-600:]}"
        for c in cases
        if (p := _problems(c, out))
    ]
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("name", [n for n in COMMANDS if n != "replay"])
def test_every_failed_write_ends_in_one_line_and_leaves_nothing(name, shim, inputs, tmp_path):
    _run(name, shim, inputs, tmp_path)


@pytest.mark.slow
def test_replay_failed_writes(shim, inputs, tmp_path):
    """Replay builds a simulator per run (about 10 s each): in the slow suite."""
    _run("replay", shim, inputs, tmp_path)
