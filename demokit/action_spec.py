"""Action spaces of (env, control mode) pairs: bounds, per-dimension names, the gripper's dimensions.

Read from the simulator's own controller (never from hand-written tables) through demokit.envfacts.
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache

import numpy as np

from demokit.envfacts import action_names, env_facts, part_names

__all__ = ["ActionSpec", "action_spec", "part_names"]


@dataclasses.dataclass(frozen=True)
class ActionSpec:
    """What one env's controller takes: bounds, names like ``ee.dx`` / ``gripper``, the gripper slice."""

    env_id: str
    control_mode: str
    low: tuple[float, ...]
    high: tuple[float, ...]
    parts: tuple[tuple[str, int, int], ...]  # (controller name, start, end) in action order

    @property
    def dim(self) -> int:
        return len(self.low)

    @property
    def names(self) -> list[str]:
        """What each dimension commands (``ee.dx ee.dy ee.dz gripper`` under pd_ee_delta_pos)."""
        return action_names(self.parts, self.dim, self.control_mode)

    @property
    def gripper(self) -> slice | None:
        for name, a, b in self.parts:
            if name == "gripper":
                return slice(a, b)
        return None

    def arm_dims(self) -> np.ndarray:
        """Indices of every dimension that is not the gripper."""
        keep = np.ones(self.dim, dtype=bool)
        if self.gripper is not None:
            keep[self.gripper] = False
        return np.flatnonzero(keep)

    @property
    def is_delta(self) -> bool:
        """Delta controllers: a zero action means 'do not move'; absolute ones hold the last target."""
        return "delta" in self.control_mode or "vel" in self.control_mode


@lru_cache(maxsize=32)
def action_spec(env_id: str, control_mode: str) -> ActionSpec:
    """The action spec of ``env_id`` under ``control_mode`` (see demokit.envfacts)."""
    f = env_facts(env_id, control_mode)
    return ActionSpec(env_id, f.control_mode, f.action_low, f.action_high, f.action_parts)
