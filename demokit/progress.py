"""Progress for long library work: a bar on stderr (tqdm) when stderr is a terminal or DEMOKIT_PROGRESS is
set, else nothing. Library modules use this, never the CLI's helpers."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")


def progress(
    iterable: Iterable[T],
    total: int | None = None,
    desc: str = "",
    unit: str = "ep",
    postfix: Callable[[], str] | None = None,
    initial: int = 0,
) -> Iterator[T]:
    """A progress bar on stderr (tqdm), quiet when stderr is not a terminal and DEMOKIT_PROGRESS is unset.

    ``postfix`` (optional) is called after each item is processed; its text is shown after the bar
    (e.g. a running success rate). ``initial`` starts the count (resumed work).
    """
    from tqdm import tqdm

    disable = not (sys.stderr.isatty() or os.environ.get("DEMOKIT_PROGRESS"))
    kw = {"total": total, "desc": desc, "unit": unit, "disable": disable, "initial": initial}
    with tqdm(iterable, dynamic_ncols=True, **kw) as bar:
        for item in bar:
            yield item
            if postfix is not None and not disable:
                bar.set_postfix_str(postfix())
