"""One problem of an input file, as ``demokit validate`` lists it and every command raises the first."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from demokit.errors import BadInput
from demokit.outpaths import shown


@dataclasses.dataclass(frozen=True)
class Problem:
    file: str
    message: str
    episode_id: int | None = None

    @classmethod
    def of(cls, path: Path, e: BadInput) -> Problem:
        """A reader's BadInput as a problem of ``path`` (its message names the file already)."""
        msg = str(e)
        for p in (path, path.resolve()):
            for prefix in (f"{p}: ", f"{shown(p)}: "):
                if msg.startswith(prefix):
                    return cls(str(path), msg[len(prefix) :])
        return cls("", msg)

    def line(self) -> str:
        if not self.file:
            return self.message
        where = f" episode {self.episode_id}:" if self.episode_id is not None else ""
        return f"{shown(self.file)}:{where} {self.message}"


def raise_first(probs: list[Problem], what: str = "problems") -> None:
    """BadInput with the first of ``probs`` (and how many more), if any."""
    if probs:
        more = f" (and {len(probs) - 1} more {what}; run `demokit validate`)" if len(probs) > 1 else ""
        raise BadInput(probs[0].line() + more)
