"""Write outputs to a temporary sibling and rename them into place when complete."""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

from demokit.errors import OutputExists


def check_writable(out: Path, force: bool) -> None:
    """Refuse an existing output unless ``force``."""
    if out.exists() and not force:
        raise OutputExists(f"{out}: already exists; pass --force to replace it")


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()


@contextlib.contextmanager
def atomic_path(out: Path | str, force: bool = False, directory: bool = True) -> Iterator[Path]:
    """Yield a temporary sibling of ``out``; on success it replaces ``out``, on error it is removed.

    A killed process leaves only a hidden ``.<name>.tmp-<pid>`` sibling, never a half-written ``out``.
    """
    out = Path(out)
    check_writable(out, force)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.tmp-{os.getpid()}"
    _remove(tmp)
    if directory:
        tmp.mkdir()
    try:
        yield tmp
    except BaseException:
        _remove(tmp)
        raise
    if out.exists():
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        os.replace(out, old)
        os.replace(tmp, out)
        _remove(old)
    else:
        os.replace(tmp, out)


def atomic_dir(out: Path | str, force: bool = False):
    """Atomic output directory (datasets)."""
    return atomic_path(out, force=force, directory=True)


def atomic_file(out: Path | str, force: bool = False):
    """Atomic output file (cards, recordings, reports)."""
    return atomic_path(out, force=force, directory=False)
