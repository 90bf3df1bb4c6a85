"""Progress for long library work on stderr: a tqdm bar on a terminal; plain lines (one per tenth of the work,
at most one per 30 s otherwise) when stderr is a file or pipe and DEMOKIT_PROGRESS is set (logs, CI); else
nothing. Library modules use this, never the CLI's helpers."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

from demokit.envvars import progress_lines

T = TypeVar("T")


def progress(
    iterable: Iterable[T],
    total: int | None = None,
    desc: str = "",
    unit: str = "ep",
    postfix: Callable[[], str] | None = None,
    initial: int = 0,
) -> Iterator[T]:
    """Iterate ``iterable`` with a progress bar (see the module docstring for where it shows).

    ``postfix`` (optional) is called after each item is processed; its text is shown after the bar
    (e.g. a running success rate). ``initial`` starts the count (resumed work).
    """
    with bar(total, desc, unit, initial) as b:
        for item in iterable:
            yield item
            if postfix is not None and not b.disable:
                b.set_postfix_str(postfix(), refresh=False)
            b.update(1)


def bar(total: int | None, desc: str, unit: str, initial: int = 0):
    """A progress bar to ``update(n)`` by hand (a context manager): tqdm on a terminal, :class:`LineBar` in a
    log when DEMOKIT_PROGRESS is set, else a silent one."""
    from tqdm import tqdm

    if sys.stderr.isatty():
        return tqdm(total=total, desc=desc, unit=unit, initial=initial, dynamic_ncols=True)
    return LineBar(total, desc, unit, initial, enabled=progress_lines())


class LineBar:
    """tqdm's ``update``/``set_postfix_str`` as plain stderr lines for logs: one after the first item, one
    each time the count passes another tenth of ``total`` or 30 s after the last line, and one at the end."""

    def __init__(self, total: int | None, desc: str, unit: str, initial: int = 0, enabled: bool = True):
        self.total, self.desc, self.unit, self.n = total, desc, unit, initial
        self.disable = not enabled  # tqdm's name
        self.initial = initial
        self.postfix, self.t0 = "", time.monotonic()
        self.last_t, self.last_tenth, self.last_n = self.t0, self._tenth(), initial

    def _tenth(self) -> int:
        return self.n * 10 // self.total if self.total else 0

    def set_postfix_str(self, s: str, refresh: bool = True) -> None:
        self.postfix = s

    def update(self, n: int = 1) -> None:
        self.n += n
        now = time.monotonic()
        first = self.n - n == self.last_n == self.initial
        if first or self._tenth() > self.last_tenth or now - self.last_t >= 30:
            self._line(now)

    def _line(self, now: float) -> None:
        self.last_t, self.last_tenth, self.last_n = now, self._tenth(), self.n
        if self.disable:
            return
        of = f"/{self.total}" if self.total else ""
        pct = f" ({100 * self.n // self.total}%)" if self.total else ""
        tail = f", {self.postfix}" if self.postfix else ""
        print(f"{self.desc}: {self.n}{of} {self.unit}{pct} in {now - self.t0:.0f} s{tail}", file=sys.stderr)

    def __enter__(self) -> LineBar:
        return self

    def __exit__(self, *exc) -> None:
        if self.n != self.last_n:
            self._line(time.monotonic())
