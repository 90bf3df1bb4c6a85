"""The export writers, one per ``--format``, behind one protocol.

A writer gets the resolved ``ExportPlan`` and the temporary folder that becomes the export, writes its
format's data and statistics there, and returns a ``WriteResult``. ``layout.json``, ``manifest.json`` and
the card are written around it (``demokit.export.run``). Adding a format: a module with a writer function,
and one line in ``WRITERS``.
"""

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


def _lerobot(plan: ExportPlan, tmp: Path) -> WriteResult:
    from demokit.export.lerobot_format import write_lerobot

    return write_lerobot(plan, tmp)


def _zarr(plan: ExportPlan, tmp: Path) -> WriteResult:
    from demokit.export.zarr_format import write_zarr

    return write_zarr(plan, tmp)


def _maniskill(plan: ExportPlan, tmp: Path) -> WriteResult:
    from demokit.export.maniskill_format import write_maniskill

    return write_maniskill(plan, tmp)


# --format -> writer (each imports its format's libraries only when it runs)
WRITERS: dict[str, Writer] = {"lerobot": _lerobot, "zarr": _zarr}
# writers a library caller may use that `demokit export --format` does not offer
EXTRA_WRITERS: dict[str, Writer] = {"maniskill": _maniskill}
FORMATS = tuple(WRITERS)


def writer_for(fmt: str) -> Writer | None:
    """The writer of ``fmt`` (a ``--format`` or a library-only one), None when there is none."""
    return WRITERS.get(fmt) or EXTRA_WRITERS.get(fmt)
