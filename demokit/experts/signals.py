"""SIGTERM / SIGINT as a clean stop of a generation run: never while an episode is copied into the output."""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from typing import Any

EXIT_SIGNAL = {signal.SIGTERM: 143, signal.SIGINT: 130}


class StopRequested(BaseException):
    """Raised by ``SignalStop`` at a safe point; not an Exception, so no episode's error handling swallows it."""


class SignalStop:
    """Turns SIGTERM/SIGINT into ``StopRequested``, deferred to the end of a ``critical_section``.

    A second signal stops at once (KeyboardInterrupt). Outside the main thread no handlers are installed.
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self.critical = False
        self._old: dict[int, Any] = {}

    @property
    def exit_code(self) -> int:
        """The exit status for the signal that stopped the run."""
        return EXIT_SIGNAL.get(self.signum, 143)

    def _handler(self, signum: int, frame: Any) -> None:
        if self.signum is not None:  # a second signal: stop now
            raise KeyboardInterrupt
        self.signum = signum
        if not self.critical:
            raise StopRequested

    def __enter__(self) -> SignalStop:
        for s in (signal.SIGTERM, signal.SIGINT):
            with contextlib.suppress(ValueError):  # not the main thread: no handlers
                self._old[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc: Any) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)

    @contextlib.contextmanager
    def critical_section(self) -> Iterator[None]:
        """Hold a signal until the block is done, then stop."""
        self.critical = True
        try:
            yield
        finally:
            self.critical = False
        if self.signum is not None:
            raise StopRequested
