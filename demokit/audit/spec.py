"""Action spaces of (env, control mode) pairs: bounds, per-dimension names, the gripper's dimensions.

Read from the simulator's own controller (never from hand-written tables) and cached per ManiSkill version,
like the Layout's fields.
"""

from __future__ import annotations

import dataclasses
import json
from functools import lru_cache

import numpy as np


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
        """What each dimension commands (``ee.dx ee.dy ee.dz gripper`` under pd_ee_delta_pos), named from
        the controller's parts and the control mode (see ``part_names``)."""
        out = [f"{i}" for i in range(self.dim)]
        arms = [p for p in self.parts if p[0] != "gripper"]
        for name, a, b in self.parts:
            mode = self.control_mode if len(arms) == 1 else ""  # one mode string for several parts: generic
            out[a:b] = part_names(name, b - a, mode)
        return out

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


_EE_DELTA = ("ee.dx", "ee.dy", "ee.dz", "ee.drx", "ee.dry", "ee.drz")
_EE_ABS = ("ee.x", "ee.y", "ee.z", "ee.rx", "ee.ry", "ee.rz")


def part_names(part: str, n: int, control_mode: str) -> list[str]:
    """Names of the ``n`` dimensions of one controller part (ManiSkill's ``action_mapping``) under
    ``control_mode``: ``gripper``; end-effector ``ee.dx``... (delta) or ``ee.x``... (absolute; ``rx ry rz``
    axis-angle); joints ``joint0``... (target positions), ``joint0.delta``, ``joint0.vel``; else
    ``<part>.<i>``."""
    words = control_mode.split("_")
    if part == "gripper":
        return ["gripper"] if n == 1 else [f"gripper.{i}" for i in range(n)]
    if "ee" in words and n in (3, 6):
        return list((_EE_DELTA if "delta" in words else _EE_ABS)[:n])
    if "joint" in words:
        if "vel" in words and "pos" in words and n % 2 == 0:
            return [f"joint{i}" for i in range(n // 2)] + [f"joint{i}.vel" for i in range(n // 2)]
        suffix = ".delta" if "delta" in words else ".vel" if "vel" in words else ""
        return [f"joint{i}{suffix}" for i in range(n)]
    return [f"{part}.{i}" for i in range(n)]


def _derive(env_id: str, control_mode: str) -> dict:
    from demokit.sim import make_env

    env = make_env(env_id, obs_mode="none", control_mode=control_mode or None)
    try:
        space = env.action_space
        ctrl = env.unwrapped.agent.controller
        mapping = getattr(ctrl, "action_mapping", None) or {}
        parts = [[k, int(v[0]), int(v[1])] for k, v in mapping.items()]
        mode = control_mode or env.unwrapped.control_mode
        low = np.asarray(space.low, dtype=np.float64).reshape(-1)
        high = np.asarray(space.high, dtype=np.float64).reshape(-1)
    finally:
        env.close()
    return {"control_mode": mode, "low": low.tolist(), "high": high.tolist(), "parts": parts}


@lru_cache(maxsize=32)
def action_spec(env_id: str, control_mode: str) -> ActionSpec:
    """The action spec of ``env_id`` under ``control_mode`` (cached on disk per ManiSkill version)."""
    from importlib.metadata import version

    from demokit.layout import _cache_dir

    cache = (
        _cache_dir().parent / "actions" / f"{env_id}-{control_mode}-mani_skill-{version('mani-skill')}.json"
    )
    if cache.is_file():
        d = json.loads(cache.read_text())
    else:
        d = _derive(env_id, control_mode)
        cache.parent.mkdir(parents=True, exist_ok=True)
        tmp = cache.with_suffix(f".tmp{id(d)}")
        tmp.write_text(json.dumps(d))
        tmp.replace(cache)
    return ActionSpec(
        env_id,
        d["control_mode"],
        tuple(d["low"]),
        tuple(d["high"]),
        tuple((str(n), int(a), int(b)) for n, a, b in d["parts"]),
    )
