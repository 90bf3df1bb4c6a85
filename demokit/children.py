"""Every process demokit starts ends with the command that started it: on SIGINT, on SIGTERM and on SIGKILL.

A terminal's Ctrl-C reaches the whole process group, but a scheduler (SLURM, Ray, a CI runner) sends SIGTERM
to the main process only, and a SIGKILL gives it no chance to clean up. Three pieces, used by every place
demokit starts a process:

- ``stop_on_signals()`` (the CLI, around the whole command): SIGINT and SIGTERM mark the run stopped, kill
  every child started by ``popen`` and raise ``Interrupted`` (a KeyboardInterrupt naming the signal) in the
  main thread, so every ``finally`` runs: pools terminated, temporary siblings removed, locks released. The
  CLI then says ``demokit: aborted`` and exits 128 + the signal (130, 143).
- ``popen(cmd)`` / ``run(cmd)``: a child process in a process group of its own (killed whole, with whatever
  it started), registered while it runs. Once the run is stopped no child starts, and waiting for one
  raises ``Interrupted``, so a thread that waited on a killed child (a study's jobs) stops as well instead
  of reporting a failed training. A ``python -m demokit...`` child calls ``adopt()`` first.
- ``die_with_parent(parent)``, first thing in each child (``adopt()`` for ``popen``'s; pool workers,
  evaluation env workers and PPO's env workers are given their parent's pid): ``prctl(PR_SET_PDEATHSIG,
  SIGKILL)`` on Linux, so the child dies with its parent even when the parent is SIGKILLed, and a child whose
  parent is already gone ends at once. Elsewhere a daemon thread polls the parent. Linux sends the signal
  when the thread that started the child ends: demokit starts children from threads that outlive them.

Library callers (tests, notebooks) keep Python's own SIGINT: the KeyboardInterrupt stops ``popen``'s children
through their ``with`` block, and every child still dies with this process.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from typing import Any

from demokit.envvars import PARENT_PID, take_parent_pid

PARENT_ENV = PARENT_PID  # set by popen for the child's adopt()
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_PR_SET_PDEATHSIG = 1
_POLL_S = 1.0  # the watchdog's period where there is no parent-death signal

_live: set[Child] = set()
_lock = threading.Lock()
_stopped: int | None = None  # the signal that stopped this run


class Interrupted(KeyboardInterrupt):
    """The run was stopped by ``signum`` (SIGINT or SIGTERM)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


def stopped() -> int | None:
    """The signal that stopped this run, None while it runs."""
    return _stopped


def exit_code(e: BaseException | None = None) -> int:
    """128 + the stopping signal: of ``e`` (or what it was raised from), else of the run, else SIGINT's."""
    while e is not None:
        if isinstance(e, Interrupted):
            return e.exit_code
        e = e.__cause__ or e.__context__
    return 128 + (_stopped or signal.SIGINT)


def _raise_if_stopped() -> None:
    if _stopped is not None:
        raise Interrupted(_stopped)


def kill_all() -> None:
    """Kill every live child of ``popen`` with its process group (no lock: called from a signal handler)."""
    for child in tuple(_live):
        child.kill_group()


def _on_signal(signum: int, frame: Any) -> None:
    global _stopped
    if _stopped is None:
        _stopped = signum
    kill_all()
    raise Interrupted(signum)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[None]:
    """SIGINT and SIGTERM as ``Interrupted`` with every child killed, for the block (main thread only)."""
    global _stopped
    _stopped = None
    old: dict[int, Any] = {}
    for s in STOP_SIGNALS:
        with contextlib.suppress(ValueError):  # not the main thread: no handlers
            old[s] = signal.signal(s, _on_signal)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        _stopped = None


class Child(subprocess.Popen):
    """A registered child in its own process group (see the module's docstring); use it as a context
    manager: leaving the block by an exception kills its group, and it is always reaped."""

    def __init__(self, cmd: list[str], **kw: Any):
        _raise_if_stopped()
        env = dict(os.environ if kw.get("env") is None else kw["env"])
        env[PARENT_ENV] = str(os.getpid())
        kw["env"] = env
        if os.name == "posix":
            kw["process_group"] = 0
        kw.setdefault("stdin", subprocess.DEVNULL)
        super().__init__(cmd, **kw)
        with _lock:
            _live.add(self)
        if _stopped is not None:  # stopped while it started: the handler did not see it
            self.kill_group()

    def kill_group(self) -> None:
        """SIGKILL to the child's process group; nothing once it was reaped (its pid may be reused)."""
        if self.returncode is not None:
            return
        try:
            os.killpg(self.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError, AttributeError):  # AttributeError: no killpg here
            with contextlib.suppress(ProcessLookupError):
                self.kill()

    def _forget(self) -> None:
        with _lock:
            _live.discard(self)

    def wait(self, timeout: float | None = None) -> int:
        rc = super().wait(timeout)
        self._forget()
        _raise_if_stopped()
        return rc

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.kill_group()
        for f in (self.stdout, self.stderr, self.stdin):
            if f is not None:
                with contextlib.suppress(OSError):
                    f.close()
        subprocess.Popen.wait(self)
        self._forget()


def popen(cmd: list[str], **kw: Any) -> Child:
    """``subprocess.Popen(cmd, **kw)`` as a ``Child``."""
    return Child(cmd, **kw)


def run(cmd: list[str], timeout: float | None = None, **kw: Any) -> subprocess.CompletedProcess:
    """``subprocess.run(cmd, capture_output=True, text=True, ...)`` for a ``Child``: a timeout kills it
    (``subprocess.TimeoutExpired``), a stop raises ``Interrupted``."""
    kw.setdefault("stdout", subprocess.PIPE)
    kw.setdefault("stderr", subprocess.PIPE)
    kw.setdefault("text", True)
    with Child(cmd, **kw) as p:
        out, err = p.communicate(timeout=timeout)
        return subprocess.CompletedProcess(cmd, p.returncode, out, err)


def die_with_parent(parent: int) -> None:
    """End this process when ``parent`` (the pid that started it) dies; at once if it already has."""
    armed = False
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            armed = libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
        except (OSError, AttributeError):  # no prctl: the watchdog below
            armed = False
    if os.getppid() != parent:  # the parent died before the signal was armed
        os.kill(os.getpid(), signal.SIGKILL)
    if not armed:
        threading.Thread(target=_watch, args=(parent,), name="demokit-parent-watch", daemon=True).start()


def _watch(parent: int) -> None:
    import time

    while os.getppid() == parent:
        time.sleep(_POLL_S)
    os.kill(os.getpid(), signal.SIGKILL)


_FORKER = [0]  # the pid about to fork (set just before each fork, read by the child just after it)


def tie_forks() -> None:
    """Every process forked from now on in this process (and, in turn, from those) dies with the process
    that forked it: for forks demokit does not start itself, such as a PyTorch DataLoader's workers in the
    trainer, which would otherwise outlive a SIGKILLed trainer until their own watchdog notices."""
    os.register_at_fork(
        before=lambda: _FORKER.__setitem__(0, os.getpid()),
        after_in_child=lambda: die_with_parent(_FORKER[0]),
    )


def adopt() -> None:
    """In a child started by ``popen``: die with the parent named in the environment (taken out of it, so
    this child's own children are not tied to a process that is not theirs)."""
    parent = take_parent_pid()
    if parent and parent.isdigit():
        die_with_parent(int(parent))
