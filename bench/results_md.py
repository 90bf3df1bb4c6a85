"""A bench script's result page: ``bench/results/<name>.md`` written from its lines, then echoed."""

from __future__ import annotations

from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def write_result(name: str, lines: list[str], end: str = "\n") -> Path:
    """``bench/results/<name>.md`` holding ``lines`` (joined by newlines, then ``end``), printed."""
    out = RESULTS / f"{name}.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + end)
    print(out.read_text())
    return out
