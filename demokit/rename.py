"""Rename without replacing: ``renameat2(RENAME_NOREPLACE)`` where the kernel has it, else a safe fallback."""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import os
from pathlib import Path

AT_FDCWD = -100
RENAME_NOREPLACE = 1
_UNSUPPORTED = {errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP}


def _renameat2():
    """libc's ``renameat2`` (glibc 2.28+), or None."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


_RENAMEAT2 = _renameat2()


def rename_noreplace(src: Path | str, dst: Path | str, native: bool = True) -> None:
    """Move ``src`` to ``dst``; raise FileExistsError if ``dst`` exists, never replacing it.

    ``native=False`` forces the fallback (tests): ``link`` + ``unlink`` for files; for folders a check then
    ``rename``, which the caller's output lock makes safe against other demokit writers (and ``rename`` itself
    refuses a non-empty folder or a file in the way).
    """
    if native and _RENAMEAT2 is not None:
        rc = _RENAMEAT2(AT_FDCWD, os.fsencode(src), AT_FDCWD, os.fsencode(dst), RENAME_NOREPLACE)
        if rc == 0:
            return
        err = ctypes.get_errno()
        if err not in _UNSUPPORTED:
            raise OSError(err, os.strerror(err), str(dst))
    _fallback(Path(src), Path(dst))


def _fallback(src: Path, dst: Path) -> None:
    if src.is_dir() and not src.is_symlink():
        if os.path.lexists(dst):
            raise FileExistsError(errno.EEXIST, os.strerror(errno.EEXIST), str(dst))
        try:
            os.rename(src, dst)
        except OSError as e:
            if e.errno in (errno.ENOTEMPTY, errno.EEXIST, errno.ENOTDIR, errno.EISDIR):
                raise FileExistsError(errno.EEXIST, os.strerror(errno.EEXIST), str(dst)) from e
            raise
        return
    os.link(src, dst, follow_symlinks=False)  # FileExistsError when dst exists
    os.unlink(src)
