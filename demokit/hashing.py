"""SHA-256 of files and trees, as recorded in manifests (remembered per unchanged file: demokit.filecache)."""

from __future__ import annotations

import hashlib
from pathlib import Path


def sha256_file(path: Path | str) -> str:
    from demokit import filecache

    def compute() -> str:
        with open(path, "rb") as f:
            return hashlib.file_digest(f, "sha256").hexdigest()

    return filecache.cached("sha256", [path], compute)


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
