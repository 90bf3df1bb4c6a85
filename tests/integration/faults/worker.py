"""Run one demokit command many times in this process, under the LD_PRELOAD write layer (faultwrite.c),
failing the Nth write below the output's folder with an errno; one JSON line of results per run.

Usage (by tests/integration/test_fault_injection.py): LD_PRELOAD=faultwrite.so python worker.py SPEC.json RESULTS.json
SPEC: {"argv": [...], "out": path, "inputs": [paths], "errnos": [28, 5], "most": K or null}
"""

from __future__ import annotations

import ctypes
import gc
import hashlib
import json
import os
import sys
import tempfile
from pathlib import Path


def digest(path: Path) -> str | None:
    """One hash of a file or of every file under a folder (names and bytes); None where nothing is."""
    if not path.exists():
        return None
    h = hashlib.sha256()
    files = sorted(q for q in path.rglob("*") if q.is_file()) if path.is_dir() else [path]
    for p in files:
        h.update(str(p.relative_to(path) if path.is_dir() else p.name).encode() + b"\0" + p.read_bytes())
    return h.hexdigest()


def run_captured(argv: list[str]) -> tuple[int, str]:
    """``demokit.cli.main(argv)`` with fd 2 captured (what C libraries print there too); an exception that
    escapes ``main`` is rc -1 with its traceback."""
    import traceback

    from demokit.cli import main

    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as cap:
        os.dup2(cap.fileno(), 2)
        try:
            try:
                rc = main(argv)
            except BaseException:  # noqa: BLE001 (the test reports it)
                rc = -1
                traceback.print_exc()
            gc.collect()  # finalizers of what the failed command left (LeRobot's __del__) print now
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
        cap.seek(0)
        return rc, cap.read().decode("utf-8", "replace")


def leftovers(out: Path) -> list[str]:
    return sorted(p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}."))


def picks(total: int, most: int | None) -> list[int]:
    """Every write 1..total, or ``most`` of them spread evenly (the first and the last included)."""
    if most is None or total <= most:
        return list(range(1, total + 1))
    return sorted({1 + round(i * (total - 1) / (most - 1)) for i in range(most)})


def main() -> None:
    spec = json.loads(Path(sys.argv[1]).read_text())
    lib = ctypes.CDLL(None)
    arm, count = lib.faults_arm, lib.faults_count
    arm.argtypes, count.restype = [ctypes.c_char_p, ctypes.c_long, ctypes.c_int], ctypes.c_long
    out = Path(spec["out"])
    prefix = str(out.parent.resolve()).encode() + b"/"
    arm(prefix, 0, 0)
    rc, err = run_captured(spec["argv"])
    total = int(count())
    results: list[dict] = [{"n": 0, "errno": 0, "rc": rc, "stderr": err, "writes": total}]
    old = digest(out)
    inputs = {p: digest(Path(p)) for p in spec["inputs"]}
    for errno in spec["errnos"]:
        for n in picks(total, spec.get("most")):
            arm(prefix, n, errno)
            rc, err = run_captured(spec["argv"])
            arm(b"", 0, 0)
            results.append({
                "n": n, "errno": errno, "rc": rc, "stderr": err, "left": leftovers(out),
                "old_unchanged": digest(out) == old,
                "inputs_unchanged": all(digest(Path(p)) == d for p, d in inputs.items()),
            })  # fmt: skip
    Path(sys.argv[2]).write_text(json.dumps(results))


if __name__ == "__main__":
    main()
