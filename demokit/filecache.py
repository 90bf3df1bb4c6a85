"""Facts about unchanged files, remembered across commands (SHA-256, ``.json``/``.h5`` agreement).

A fact is stored under the identity of the files it is about (device, inode, size, modification and change
times in ns), as git's index and DVC do, so any write, rename over or truncation invalidates it. A file
changed in the last ``RACY_S`` seconds is never remembered: its timestamps could repeat after a second
write within the filesystem's timestamp granularity ("racy git"). The cache lives in
``$DEMOKIT_CACHE/facts`` (default ``~/.cache/demokit``); ``DEMOKIT_FILE_CACHE=0`` turns it off, and a cache
that cannot be read or written is ignored.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from demokit.envvars import cache_root, file_cache_on

T = TypeVar("T")

RACY_S = 2.0


def enabled() -> bool:
    return file_cache_on()


def _dir() -> Path:
    return cache_root() / "facts"


def identity(path: Path | str) -> list[Any] | None:
    """The file's identity, or None when it is missing or changed too recently to be trusted."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    if time.time() - max(st.st_mtime, st.st_ctime) < RACY_S:
        return None
    return [os.path.realpath(path), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns]


def _entry(kind: str, ids: list[list[Any]]) -> Path:
    key = hashlib.sha256(json.dumps([kind, ids]).encode()).hexdigest()
    return _dir() / key[:2] / f"{key}.json"


def identities(paths: list[Path | str]) -> list[list[Any]] | None:
    """The identities of all ``paths``, or None when any cannot be trusted (or the cache is off)."""
    if not enabled():
        return None
    ids = [identity(p) for p in paths]
    return None if any(i is None for i in ids) else ids  # type: ignore[return-value]


def lookup(kind: str, paths: list[Path | str]) -> Any | None:
    """The fact of ``kind`` remembered for these exact files, or None."""
    ids = identities(paths)
    return None if ids is None else _lookup_ids(kind, ids)


def _lookup_ids(kind: str, ids: list[list[Any]]) -> Any | None:
    try:
        data = json.loads(_entry(kind, ids).read_text())
    except (OSError, ValueError):
        return None
    return data.get("value") if data.get("ids") == ids else None


def remember(kind: str, paths: list[Path | str], value: Any, before: list[list[Any]] | None) -> None:
    """Store ``value`` for these files, learnt while their identities were ``before`` (taken with
    ``identities`` before reading them): skipped when they changed meanwhile, are racy, or the cache is
    unwritable."""
    ids = identities(paths)
    if ids is None or ids != before:
        return
    entry = _entry(kind, ids)
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        tmp = entry.with_name(f"{entry.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps({"kind": kind, "ids": ids, "value": value}))
        tmp.replace(entry)
    except OSError:
        pass


def cached(
    kind: str,
    paths: list[Path | str],
    compute: Callable[[], T],
    keep: Callable[[T], bool] = lambda _value: True,
) -> T:
    """The value of ``kind`` remembered for these unchanged files, else ``compute()`` (stored when ``keep``
    says it is worth remembering, and the files did not change while it ran)."""
    before = identities(paths)
    if before is not None:
        known = _lookup_ids(kind, before)
        if known is not None:
            return known
    value = compute()
    if before is not None and keep(value):
        remember(kind, paths, value, before)
    return value
