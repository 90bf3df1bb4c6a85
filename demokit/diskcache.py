"""JSON values remembered on disk under ``$DEMOKIT_CACHE`` (default ``~/.cache/demokit``).

A value is derived once and written to a temporary sibling, then renamed into place, so a reader never sees a
half-written file; a cache that cannot be read or written only costs the derivation next time.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from demokit.envvars import cache_root


def root() -> Path:
    """The folder every demokit cache lives under."""
    return cache_root()


def read_json(path: Path) -> Any | None:
    """The cached value at ``path``, or None when it is missing or unreadable."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def write_json(path: Path, value: Any) -> None:
    """Store ``value`` at ``path`` atomically; a read-only cache is ignored."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "w") as f:
            f.write(json.dumps(value))
        os.replace(tmp, path)
    except OSError:
        pass


def cached_json(path: Path, derive: Callable[[], Any]) -> Any:
    """The value at ``path``, or ``derive()`` stored there."""
    value = read_json(path)
    if value is None:
        value = derive()
        write_json(path, value)
    return value
