"""Writers, one interface (``write(episode)``, ``close()``), a registry keyed by ``--format``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from demokit.converters.maniskill import ManiSkillWriter

WRITERS: dict[str, Callable[..., Any]] = {"maniskill": ManiSkillWriter}


def register_writer(fmt: str, factory: Callable[..., Any]) -> None:
    WRITERS[fmt] = factory
