"""The export writers, one per ``--format``, behind one protocol.

A writer gets the resolved ``ExportPlan`` and the temporary folder that becomes the export, writes its
format's data and statistics there, and returns a ``WriteResult``. ``layout.json``, ``manifest.json`` and
the card are written around it (``demokit.export.run``). Adding a format: a module with a writer function
returning ``write_result.WriteResult``, and one line in ``WRITERS``.
"""

from __future__ import annotations

from demokit.export.lerobot_format import write_lerobot
from demokit.export.maniskill_format import write_maniskill
from demokit.export.write_result import Writer, WriteResult
from demokit.export.zarr_format import write_zarr

__all__ = ["EXTRA_WRITERS", "FORMATS", "WRITERS", "WriteResult", "Writer", "writer_for"]

# --format -> writer (each imports its format's libraries only when it runs)
WRITERS: dict[str, Writer] = {"lerobot": write_lerobot, "zarr": write_zarr}
# writers a library caller may use that `demokit export --format` does not offer
EXTRA_WRITERS: dict[str, Writer] = {"maniskill": write_maniskill}
FORMATS = tuple(WRITERS)


def writer_for(fmt: str) -> Writer | None:
    """The writer of ``fmt`` (a ``--format`` or a library-only one), None when there is none."""
    return WRITERS.get(fmt) or EXTRA_WRITERS.get(fmt)
