"""I/O errors as one line that names the path and the operation:
``writing OUT/trajectory.h5: no space left on device (12 MB free)``.

Libraries report a failed write in their own ways: Python and Arrow raise OSError; HDF5 (through h5py)
raises RuntimeError or OSError with ``errno = 28`` and ``filename = '...'`` in its text; Hugging Face
``datasets`` wraps the OSError in its own exception. ``io_errno`` and ``io_filename`` find them anywhere in
the exception's chain. ``demokit.atomic`` turns every such error raised while an output is written into
one BadInput (paths inside the temporary sibling named by their final path); the CLI's handler does the
same for any other OSError.
"""

from __future__ import annotations

import errno as errnos
import os
import re
import shutil
from collections.abc import Iterable, Iterator
from pathlib import Path

from demokit.errors import BadInput
from demokit.outpaths import shown

_ERRNO = re.compile(r"\[errno (\d+)\]|errno = (\d+)|errno (\d+)", re.IGNORECASE)
_FILENAME = re.compile(r"filename = '([^']+)'")
_FULL = (errnos.ENOSPC, errnos.EDQUOT)


def _chain(e: BaseException) -> Iterator[BaseException]:
    seen: set[int] = set()
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        yield e
        e = e.__cause__ or e.__context__  # type: ignore[assignment]


def io_errno(e: BaseException) -> int | None:
    """The errno of an I/O error anywhere in ``e``'s chain (an OSError's, or one a library wrote in its
    message), None where the chain holds none."""
    for x in _chain(e):
        if isinstance(x, OSError) and x.errno:
            return int(x.errno)
        m = _ERRNO.search(str(x))
        if m:
            return int(next(g for g in m.groups() if g))
    return None


def io_filename(e: BaseException) -> str | None:
    """The file an I/O error names anywhere in ``e``'s chain, if any."""
    for x in _chain(e):
        if isinstance(x, OSError) and x.filename:
            return os.fsdecode(x.filename)
        m = _FILENAME.search(str(x))
        if m:
            return m.group(1)
    return None


def _existing(path: Path | str) -> Path:
    p = Path(path)
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def free_space(path: Path | str) -> str:
    """`` (N MB free)`` on the filesystem that holds ``path`` (its nearest existing folder)."""
    try:
        return f" ({shutil.disk_usage(_existing(path)).free // 1_000_000} MB free)"
    except OSError:
        return ""


def megabytes(n: int) -> str:
    """``0.4 MB``, ``12 MB``: one decimal below 10 MB."""
    mb = n / 1_000_000
    return f"{mb:.1f} MB" if mb < 10 else f"{mb:.0f} MB"


def check_space(outputs: Iterable[tuple[Path | str, int]]) -> None:
    """Refuse, before anything is written, outputs of about so many bytes each where their disk has less
    free: one line naming the (first) output, the estimate and the free space. Outputs on one disk add up;
    a disk whose free space cannot be read is not checked."""
    disks: dict[int, tuple[Path | str, int, int]] = {}
    for out, need in outputs:
        where = _existing(Path(out).absolute().parent)
        try:
            dev, free = os.stat(where).st_dev, shutil.disk_usage(where).free
        except OSError:
            continue
        first, total, _ = disks.get(dev, (out, 0, free))
        disks[dev] = (first, total + need, free)
    for out, need, free in disks.values():
        if free < need:
            raise BadInput(
                f"{shown(out)}: needs about {megabytes(need)} and its disk has {megabytes(free)} free; "
                "free some space or write it elsewhere"
            )


def reason(code: int, where: Path | str) -> str:
    """``no space left on device (12 MB free)``: the errno's text, with the free space where it is full."""
    text = os.strerror(code)
    text = text[:1].lower() + text[1:]
    return text + (free_space(where) if code in _FULL else "")


def final_path(path: str, tmp: Path | None, out: Path | None) -> str:
    """``path`` with the temporary sibling ``tmp`` it lies in shown as the output ``out`` it becomes."""
    if tmp is None or out is None:
        return path
    for t in dict.fromkeys((str(tmp), os.path.realpath(tmp))):
        if path == t or path.startswith(t + os.sep):
            return str(out) + path[len(t) :]
    return path


def output_of(tmp: Path) -> Path:
    """The output a temporary sibling ``.NAME.tmp-PID`` (demokit.atomic) becomes."""
    m = re.fullmatch(r"\.(.+)\.tmp-\d+", tmp.name)
    return tmp.parent / m.group(1) if m else tmp


def write_error(e: BaseException, out: Path, tmp: Path | None = None) -> BadInput | None:
    """The one-line BadInput of an I/O error raised while ``out`` was written into ``tmp``; None where
    ``e`` is no I/O error."""
    code = io_errno(e)
    if code is None:
        return None
    name = io_filename(e)
    target = final_path(name, tmp, out) if name else str(out)
    inside = name is None or target == str(out) or target.startswith(str(out) + os.sep)
    op = "writing" if inside else "reading or writing"
    return BadInput(f"{op} {shown(target)}: {reason(code, tmp if tmp is not None else out)}")


def os_error_line(e: OSError) -> str:
    """An OSError raised outside any output's writing, as one line naming its path(s) where it has them."""
    code = e.errno or io_errno(e)
    text = reason(code, e.filename or ".") if code else str(e.strerror or e)
    paths = [os.fsdecode(p) for p in (e.filename, e.filename2) if p]
    name = paths[0] if paths else io_filename(e)
    if name is None:
        return f"I/O error: {text}"
    return f"{shown(name)}{' -> ' + shown(paths[1]) if len(paths) > 1 else ''}: {text}"
