"""Write outputs to a temporary sibling and rename them into place, as the last act, when complete.

Every writing command goes through here and demokit.outguard: the output is locked for the whole command,
checked against the inputs, and the final rename never replaces what another process put there; ``force``
replaces only what ``out`` was when the command claimed it.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Iterator
from pathlib import Path

from demokit.errors import DemokitError, OutputExists
from demokit.ioerrors import write_error
from demokit.outguard import (
    Claim,
    PathLike,
    check_disjoint,
    claim_output,
    held,
    release,
    remove_path,
    shown,
    state,
)
from demokit.rename import rename_noreplace


def check_writable(
    out: PathLike, force: bool, inputs: Iterable[PathLike | None] = (), allow: Iterable[PathLike] = ()
) -> None:
    """Claim ``out`` now (lock, input and existence checks), before any work; see demokit.outguard."""
    claim_output(out, force, inputs, allow)


def _replace(tmp: Path, claim: Claim) -> None:
    """Rename ``tmp`` to the claimed output, replacing only what was there at the claim."""
    out = claim.out
    now = state(out)
    if now is not None and claim.start is None:
        raise OutputExists(f"{shown(out)}: another process created it during this run; it was left as it is")
    if now is not None and now != claim.start:
        raise OutputExists(f"{shown(out)}: another process changed it during this run; it was left as it is")
    if now is None:
        try:
            rename_noreplace(tmp, out)
        except FileExistsError:
            raise OutputExists(f"{shown(out)}: another process created it during this run") from None
        return
    old = out.parent / f".{out.name}.old-{os.getpid()}"
    remove_path(old)
    rename_noreplace(out, old)
    try:
        rename_noreplace(tmp, out)
    except BaseException:
        rename_noreplace(old, out)
        raise
    remove_path(old)


@contextlib.contextmanager
def atomic_path(
    out: PathLike, force: bool = False, directory: bool = True, inputs: Iterable[PathLike | None] = ()
) -> Iterator[Path]:
    """Yield a temporary sibling of ``out``; on success it is renamed to ``out``, on error removed.

    A killed process leaves only a hidden ``.<name>.tmp-<pid>`` sibling (removed by the next run), never a
    half-written ``out``. The claim taken by ``check_writable`` at the command's start is used if held.
    """
    out, inputs = Path(out), list(inputs)
    claim = held(out)
    if claim is None:
        claim = claim_output(out, force, inputs)
    else:
        check_disjoint([out], inputs)
    tmp = out.parent / f".{out.name}.tmp-{os.getpid()}"
    try:
        remove_path(tmp)
        if directory:
            tmp.mkdir()
        try:
            with _held_unraisables() as held_back:
                yield tmp
                _replace(tmp, claim)
            held_back.replay()
        except DemokitError:
            raise
        except KeyboardInterrupt as e:  # SIGINT or SIGTERM (demokit.children): what the run started ends
            settle(e)  # first (a pool's generator the traceback kept alive), then the sibling goes
            raise
        except Exception as e:  # an I/O error of any library becomes one line naming the path
            err = write_error(e, out, tmp)
            settle(e)
            if err is None:
                raise
            raise err from None
        finally:
            remove_path(tmp)
    finally:
        release(claim)


def settle(e: BaseException) -> None:
    """Let what a failed write left behind finish now, before its temporary sibling is removed and without
    a word: objects the traceback kept alive (LeRobot's dataset writers, whose ``__del__`` writes and
    prints) are finalized with unraisable errors silenced."""
    import gc
    import sys
    import traceback

    hook, sys.unraisablehook = sys.unraisablehook, lambda _unraisable: None
    try:
        x: BaseException | None = e
        while x is not None:
            traceback.clear_frames(x.__traceback__)
            x = x.__cause__ or x.__context__
        gc.collect()
    finally:
        sys.unraisablehook = hook


class _Unraisables(list):
    """Unraisable errors (``__del__`` of third-party writers) held back while an output is written: shown
    (``replay``) when it was written, dropped when it failed (the one line says what happened)."""

    def replay(self) -> None:
        import sys

        for u in self:
            sys.unraisablehook(u)


@contextlib.contextmanager
def _held_unraisables() -> Iterator[_Unraisables]:
    import sys

    held_back, hook = _Unraisables(), sys.unraisablehook
    sys.unraisablehook = held_back.append
    try:
        yield held_back
    finally:
        sys.unraisablehook = hook


def atomic_dir(out: PathLike, force: bool = False, inputs: Iterable[PathLike | None] = ()):
    """Atomic output directory (datasets)."""
    return atomic_path(out, force=force, directory=True, inputs=inputs)


def atomic_file(out: PathLike, force: bool = False, inputs: Iterable[PathLike | None] = ()):
    """Atomic output file (cards, recordings, reports)."""
    return atomic_path(out, force=force, directory=False, inputs=inputs)
