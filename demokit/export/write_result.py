"""What an export writer returns, and the protocol every writer (``demokit.export.writers.WRITERS``)
follows: the base the format modules and the registry both import, so neither imports the other back."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from demokit.export.plan import ExportPlan


@dataclasses.dataclass(frozen=True)
class WriteResult:
    """What a writer wrote: its frames, and how the manifest describes the store."""

    frames: int
    store: str  # "the export folder is ..." (the manifest's ``store``)


class Writer(Protocol):
    def __call__(self, plan: ExportPlan, tmp: Path) -> WriteResult: ...
