"""Shared storage, checked before any work: every node must see the folders the driver writes into.

The driver writes a probe file holding a fresh token in each output's parent folder; a task on every node reads
it back (the node sees the driver's filesystem, not a local folder of the same name), then writes and removes a
probe of its own (it may write there), and finds each input file the tasks read with the size and modification
time the driver sees. Outputs on a disk only the driver sees would otherwise give a half dataset.
"""

from __future__ import annotations

import contextlib
import os
import socket
import uuid
from collections.abc import Iterable, Iterator
from pathlib import Path

PROBE = ".demokit-probe-"
SHARED_HINT = "outputs must be on a filesystem every Ray node sees (NFS, a cluster's shared disk)"


def file_stamp(path: Path | str) -> tuple[int, int]:
    st = os.stat(path)
    return st.st_size, st.st_mtime_ns


def probe_folders(
    folders: list[str], token: str, files: dict[str, tuple[int, int]] | None = None
) -> str | None:
    """On a node: None when each folder holds the driver's probe and takes a file of ours, and each input file
    has the driver's (size, mtime); else why not."""
    for f, stamp in (files or {}).items():
        try:
            if file_stamp(f) != tuple(stamp):
                return f"{f}: the input file differs from the driver's"
        except OSError as e:
            return f"{f}: cannot see the input file ({e.strerror or e})"
    for f in folders:
        theirs = Path(f) / f"{PROBE}{token}"
        try:
            seen = theirs.read_text()
        except OSError as e:
            return f"{f}: cannot see the driver's probe file ({e.strerror or e})"
        if seen != token:
            return f"{f}: the driver's probe file holds something else"
        mine = Path(f) / f"{PROBE}{token}-{socket.gethostname()}-{os.getpid()}"
        try:
            mine.write_text(token)
            mine.unlink()
        except OSError as e:
            return f"{f}: cannot write there ({e.strerror or e})"
    return None


@contextlib.contextmanager
def driver_probes(folders: Iterable[Path]) -> Iterator[tuple[list[str], str]]:
    """Write the driver's probe in each folder (made if missing); yield (folders, token); remove them."""
    token = uuid.uuid4().hex
    paths = sorted({str(Path(f).resolve()) for f in folders})
    written: list[Path] = []
    try:
        for f in paths:
            Path(f).mkdir(parents=True, exist_ok=True)
            p = Path(f) / f"{PROBE}{token}"
            p.write_text(token)
            written.append(p)
        yield paths, token
    finally:
        for p in written:
            p.unlink(missing_ok=True)
