"""The output guard every writing command passes before any work.

``claim_output(out, force, inputs)``:

- refuses an ``out`` whose name is not UTF-8 (manifests record it) or whose folder cannot be written;
- refuses an ``out`` that equals, contains or lies inside an input (symlinks resolved), even with --force;
- takes an exclusive lock (``flock`` on the hidden sibling ``.<name>.lock``) held until the output is renamed
  into place (or the command ends), so a second writer of ``out`` is refused at once;
- then checks existence (--force) and remembers what ``out`` was, so that the final rename
  (demokit.atomic) replaces only that;
- removes this output's stale ``.<name>.tmp-PID`` siblings whose process is gone.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import fcntl
import functools
import glob
import os
import shutil
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, TypeVar

from demokit.errors import BadInput, DemokitError, OutputExists
from demokit.outpaths import PathLike, check_disjoint, check_path_text, real_path, shown

T = TypeVar("T")


class OutputBusy(DemokitError):
    """Another process holds the lock of this output."""


@dataclasses.dataclass
class Claim:
    """A locked output: where it is and what it was when the command started."""

    out: Path
    key: str
    fd: int
    made: list[Path]
    force: bool = False
    start: tuple | None = None


_HELD: dict[str, Claim] = {}


def state(path: Path) -> tuple | None:
    """What ``path`` is now (None: nothing there); a change of content or identity changes it."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    return (st.st_dev, st.st_ino, st.st_mode, st.st_size, st.st_mtime_ns, st.st_ctime_ns)


def _key(out: Path) -> str:
    return str(real_path(out.parent) / out.name)


def lock_path(out: Path) -> Path:
    return out.parent / f".{out.name}.lock"


def _make_parents(folder: Path, out: Path) -> list[Path]:
    """Create ``folder`` and its missing parents; returns those created (outermost first)."""
    missing = [p for p in [folder, *folder.parents] if not p.exists()][::-1]
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise BadInput(
            f"`out` {shown(out)}: cannot create its folder {shown(folder)} ({e.strerror})"
        ) from None
    return missing


def _lock(out: Path) -> int:
    """An exclusive lock on ``out``'s lock file, or OutputBusy."""
    path = lock_path(out)
    for _ in range(20):
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as e:
            raise BadInput(
                f"`out` {shown(out)}: cannot write in {shown(out.parent)} ({e.strerror})"
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise OutputBusy(
                f"{shown(out)}: another process is writing it; wait for it or choose another `out`"
            ) from None
        mine = os.fstat(fd)
        now = os.stat(path) if os.path.exists(path) else None
        if now is not None and (now.st_dev, now.st_ino) == (mine.st_dev, mine.st_ino):
            return fd
        os.close(fd)  # the holder before us removed that file as it finished: lock the new one
    raise OutputBusy(f"{shown(out)}: another process is writing it; wait for it or choose another `out`")


def claim_output(
    out: PathLike,
    force: bool = False,
    inputs: Iterable[PathLike | None] = (),
    allow: Iterable[PathLike] = (),
) -> Claim:
    """Check and lock ``out`` (see the module doc; ``allow`` as in check_disjoint); ``release`` frees it."""
    out = Path(out)
    check_path_text(out)
    check_disjoint([out], inputs, allow)
    key = _key(out)
    claim = _HELD.get(key)
    if claim is None:
        made = _make_parents(out.parent, out)
        try:
            fd = _lock(out)
        except DemokitError:
            _remove_folders(made)
            raise
        claim = _HELD[key] = Claim(out, key, fd, made)
    clean_stale(out)
    claim.force, claim.start = force, state(out)
    if claim.start is not None and not force:
        release(claim)
        raise OutputExists(f"{shown(out)}: already exists; pass `force` to replace it")
    return claim


def held(out: PathLike) -> Claim | None:
    return _HELD.get(_key(Path(out)))


def _remove_folders(made: list[Path]) -> None:
    for d in reversed(made):
        try:
            d.rmdir()
        except OSError:
            return


def release(claim: Claim) -> None:
    """Unlock (and remove the lock file, and the empty folders the claim made)."""
    if _HELD.get(claim.key) is claim:
        del _HELD[claim.key]
    if claim.fd < 0:
        return
    try:
        os.unlink(lock_path(claim.out))
    except FileNotFoundError:
        pass
    os.close(claim.fd)
    claim.fd = -1
    _remove_folders(claim.made)


def release_all() -> None:
    """Release every claim of this process (the CLI does this as a command ends)."""
    for claim in list(_HELD.values()):
        release(claim)


def guard_outputs(
    outputs: Iterable[PathLike | None],
    inputs: Iterable[PathLike | None] = (),
    force: bool = False,
    roots: Iterable[PathLike] = (),
) -> list[Claim]:
    """``check_disjoint`` over all outputs together, then ``claim_output`` of each. ``roots``: the folders
    the command was given to write them in (``--out`` of subsample's grid), held to the same rule: a root
    that is, contains or lies inside an input is refused."""
    outs = [Path(o) for o in outputs if o is not None and str(o) != ""]
    inputs = list(inputs)
    for o in outs:
        check_path_text(o)
    for r in roots:
        check_disjoint([r], inputs)
    check_disjoint(outs, inputs)
    return [claim_output(o, force, inputs) for o in outs]


@contextlib.contextmanager
def output_lock(out: PathLike, inputs: Iterable[PathLike | None] = ()) -> Iterator[Claim]:
    """Hold ``out`` (a folder a command adds to in place, e.g. a study run) for a block; checks as claim."""
    claim = claim_output(out, True, inputs)
    try:
        yield claim
    finally:
        release(claim)


def releases_claims(fn: Callable[..., T]) -> Callable[..., T]:
    """Decorate a library entry point: claims it took and still holds when it returns or raises are released
    (an error between the claim and the rename; the CLI releases every claim as a command ends anyway)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> T:
        before = set(_HELD)
        try:
            return fn(*args, **kwargs)
        finally:
            for key in set(_HELD) - before:
                release(_HELD[key])

    return wrapper


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


REMOVE_TRIES, REMOVE_PAUSE_S = 20, 0.05


def remove_path(path: Path) -> None:
    """Remove a file or folder. A folder whose files still come and go (a library's writer threads finishing
    after a failed write: zarr's ``.partial`` files, written by its own event loop) is removed again until it
    has stayed gone for one pause, so a failure neither leaves it behind nor ends in an error about a file
    that vanished mid-removal. A path that is not there costs nothing."""
    for attempt in range(REMOVE_TRIES):
        if not os.path.lexists(path):
            return
        try:
            _remove_once(path)
        except OSError as e:
            if e.errno not in (errno.ENOENT, errno.ENOTEMPTY) or attempt == REMOVE_TRIES - 1:
                raise
        time.sleep(REMOVE_PAUSE_S)
    if os.path.lexists(path):
        _remove_once(path)


def _remove_once(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif os.path.lexists(path):
        path.unlink()


def clean_stale(out: Path) -> list[Path]:
    """Remove ``.<name>.tmp-PID`` / ``.<name>.old-PID`` siblings of dead processes (call under the lock).

    An ``.old`` sibling with no ``out`` is the previous output of a run killed mid-swap: it is put back.
    """
    removed = []
    pattern = glob.escape(str(out.parent / f".{out.name}."))
    for kind in ("tmp", "old"):
        for p in map(Path, glob.glob(f"{pattern}{kind}-*")):
            pid = p.name.rpartition("-")[2]
            if not pid.isdigit() or int(pid) == os.getpid() or _alive(int(pid)):
                continue
            if kind == "old" and not os.path.lexists(out):
                os.rename(p, out)
                continue
            remove_path(p)
            removed.append(p)
    return removed
