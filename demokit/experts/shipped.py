"""The trained experts that ship with demokit (``--expert ppo:PushCube-v1`` on a bare clone).

Each is a ``demokit expert train`` folder under ``demokit/experts/trained/<ENV_ID>/`` (model.zip, layout.json,
manifest.json, curve and final evaluation), exactly as training wrote it; its README says how it was trained
and what it scores over unseen seeds. A path that exists wins over a shipped name.
"""

from __future__ import annotations

from pathlib import Path

TRAINED_DIR = Path(__file__).with_name("trained")


def shipped_experts() -> list[str]:
    """The env ids that have a shipped expert, in name order."""
    if not TRAINED_DIR.is_dir():
        return []
    return sorted(p.name for p in TRAINED_DIR.iterdir() if (p / "model.zip").is_file())


def expert_location(arg: str) -> Path:
    """The expert folder or checkpoint ``ppo:ARG`` names: ARG itself where it exists, else the shipped
    expert of that env id, else ARG (whose absence the reader reports)."""
    given = Path(arg)
    if given.exists() or given.is_absolute():
        return given
    shipped = TRAINED_DIR / arg
    return shipped if arg in shipped_experts() else given
