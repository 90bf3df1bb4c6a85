"""SHA-256 of files and trees, as recorded in manifests (remembered per unchanged file: demokit.filecache)."""

from __future__ import annotations

import hashlib
import mmap
import os
from pathlib import Path
from typing import BinaryIO

from demokit import filecache


def sha256_file(path: Path | str) -> str:

    def compute() -> str:
        with open(path, "rb") as f:
            return _digest(f)

    return filecache.cached("sha256", [path], compute)


def _digest(f: BinaryIO) -> str:
    """SHA-256 of an open file in one ``update`` over a read-only memory map.

    hashlib releases the GIL for the whole call, so a hash running in a thread is not slowed by the main
    thread (``hashlib.file_digest`` takes the GIL back for every 256 KiB chunk, which under a busy main
    thread made a 25 MB hash 1.7x slower).
    """
    size = os.fstat(f.fileno()).st_size
    if size == 0:
        return hashlib.sha256().hexdigest()
    with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as m:
        return hashlib.sha256(m).hexdigest()


def sha256_tree(root: Path | str) -> str:
    """One digest over every file below ``root`` (relative paths and contents, sorted)."""
    root = Path(root)
    h = hashlib.sha256()
    for p in sorted(q for q in root.rglob("*") if q.is_file()):
        h.update(str(p.relative_to(root)).encode())
        h.update(sha256_file(p).encode())
    return h.hexdigest()


def sha256_path(path: Path | str) -> str:
    path = Path(path)
    return sha256_tree(path) if path.is_dir() else sha256_file(path)
