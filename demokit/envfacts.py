"""What demokit knows about one ManiSkill env under one control mode, read from one env build.

State fields (from the env's ``state_dict`` observation, whose flattening is ManiSkill's flat ``state``),
the names of the actors and articulations its env states hold (``get_state_dict``), the action space (size, bounds, the controller's parts and their names), the control frequency, the step
limit and the robot's kinematics (URDF, TCP link, degrees of freedom). They are read from the simulator,
never from hand-written tables, and cached once on disk per (env, control mode) and ManiSkill version in
``$DEMOKIT_CACHE/envfacts/``. An empty control mode means the env's default one.
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from demokit import diskcache
from demokit.episode import iter_leaves
from demokit.sim import env_spec, make_env, versioned_cache

VERSION = 2  # of the cache files' content (2: state_names); in the file name, so versions never overwrite
DEFAULT_MODE = "default"  # the file name's control mode when none was asked for


@dataclasses.dataclass(frozen=True)
class Kinematics:
    """The robot's URDF, the link whose pose is the TCP, and its number of joint positions."""

    urdf: str
    tcp: str
    dof: int


@dataclasses.dataclass(frozen=True)
class EnvFacts:
    """One env under one control mode (``control_mode`` is the active one: the env's default if none)."""

    env_id: str
    control_mode: str
    state_fields: tuple[tuple[str, int], ...]  # (name, size) in the flat ``state`` observation's order
    action_dim: int
    action_low: tuple[float, ...]
    action_high: tuple[float, ...]
    action_parts: tuple[tuple[str, int, int], ...]  # (controller part, start, end) in action order
    control_freq: float
    max_episode_steps: int | None
    kinematics: Kinematics
    # (kind, names) of the env's state dict: ("actors", ("cube", "goal_region", ...)), ("articulations", ...)
    state_names: tuple[tuple[str, tuple[str, ...]], ...] = ()

    def state_names_of(self, kind: str) -> frozenset[str]:
        """The names of ``kind`` (``actors``, ``articulations``) the env's states hold."""
        return frozenset(next((names for k, names in self.state_names if k == kind), ()))

    @property
    def action_names(self) -> list[str]:
        """What each action dimension commands (``ee.dx ee.dy ee.dz gripper`` under pd_ee_delta_pos)."""
        return action_names(self.action_parts, len(self.action_low), self.control_mode)

    def to_dict(self) -> dict[str, Any]:
        return {"version": VERSION, **dataclasses.asdict(self)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EnvFacts:
        k = d["kinematics"]
        return cls(
            env_id=str(d["env_id"]),
            control_mode=str(d["control_mode"]),
            state_fields=tuple((str(n), int(s)) for n, s in d["state_fields"]),
            action_dim=int(d["action_dim"]),
            action_low=tuple(float(x) for x in d["action_low"]),
            action_high=tuple(float(x) for x in d["action_high"]),
            action_parts=tuple((str(n), int(a), int(b)) for n, a, b in d["action_parts"]),
            control_freq=float(d["control_freq"]),
            max_episode_steps=None if d["max_episode_steps"] is None else int(d["max_episode_steps"]),
            kinematics=Kinematics(str(k["urdf"]), str(k["tcp"]), int(k["dof"])),
            state_names=tuple((str(kind), tuple(map(str, names))) for kind, names in d["state_names"]),
        )


_EE_DELTA = ("ee.dx", "ee.dy", "ee.dz", "ee.drx", "ee.dry", "ee.drz")
_EE_ABS = ("ee.x", "ee.y", "ee.z", "ee.rx", "ee.ry", "ee.rz")


def action_names(parts: tuple[tuple[str, int, int], ...], dim: int, control_mode: str) -> list[str]:
    """Per-dimension names of an action of ``dim`` dimensions, from its controller parts (``part_names``)."""
    out = [f"{i}" for i in range(dim)]
    arms = [p for p in parts if p[0] != "gripper"]
    mode = control_mode if len(arms) == 1 else ""  # one mode string for several parts: generic
    for name, a, b in parts:
        out[a:b] = part_names(name, b - a, mode)
    return out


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


def _state_fields(obs: dict[str, Any]) -> tuple[tuple[str, int], ...]:
    fields = []
    for name, value in iter_leaves(obs):
        arr = np.asarray(value.cpu() if hasattr(value, "cpu") else value)
        per_step = arr.reshape(arr.shape[0], -1) if arr.ndim > 1 else arr.reshape(1, -1)
        fields.append((name, int(per_step.shape[1])))
    return tuple(fields)


def _kinematics(agent: Any) -> Kinematics:
    links = [link.name for link in agent.robot.get_links()]
    tcp = getattr(getattr(agent, "tcp", None), "name", None)
    if tcp not in links:
        tcp = next((n for n in links if "tcp" in n or "ee" in n), links[-1])
    return Kinematics(str(agent.urdf_path), tcp, int(agent.robot.get_qpos().shape[-1]))


def _state_names(base: Any) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """(kind, sorted names) of the groups of the env's state dict (ManiSkill's recorded ``env_states``)."""
    state = base.get_state_dict()
    return tuple((str(k), tuple(sorted(map(str, v)))) for k, v in sorted(state.items()) if isinstance(v, dict))


def _derive(env_id: str, control_mode: str) -> EnvFacts:
    """Every fact from one build of the env."""
    env = make_env(env_id, obs_mode="state_dict", control_mode=control_mode or None)
    try:
        obs, _ = env.reset(seed=0)
        base, space = env.unwrapped, env.action_space
        mapping = getattr(base.agent.controller, "action_mapping", None) or {}
        return EnvFacts(
            env_id=env_id,
            control_mode=control_mode or base.control_mode,
            state_fields=_state_fields(obs),
            action_dim=int(np.prod(space.shape[-1:])),
            action_low=tuple(np.asarray(space.low, dtype=np.float64).reshape(-1).tolist()),
            action_high=tuple(np.asarray(space.high, dtype=np.float64).reshape(-1).tolist()),
            action_parts=tuple((str(k), int(v[0]), int(v[1])) for k, v in mapping.items()),
            control_freq=float(base.control_freq),
            max_episode_steps=env_spec(env_id)["max_episode_steps"],
            kinematics=_kinematics(base.agent),
            state_names=_state_names(base),
        )
    finally:
        env.close()


def cache_path(env_id: str, control_mode: str) -> Path:
    return versioned_cache("envfacts", f"{env_id}-{control_mode or DEFAULT_MODE}-v{VERSION}")


def _read(path: Path) -> EnvFacts | None:
    d = diskcache.read_json(path)
    if not isinstance(d, dict) or d.get("version") != VERSION:
        return None
    try:
        return EnvFacts.from_dict(d)
    except (KeyError, TypeError, ValueError):
        return None


@lru_cache(maxsize=64)
def env_facts(env_id: str, control_mode: str = "") -> EnvFacts:
    """The facts of ``env_id`` under ``control_mode`` ("" = the env's default), cached on disk."""
    path = cache_path(env_id, control_mode)
    facts = _read(path)
    if facts is None:
        facts = _derive(env_id, control_mode)
        diskcache.write_json(path, facts.to_dict())
        if not control_mode:  # the same facts under the default mode's own name
            diskcache.write_json(cache_path(env_id, facts.control_mode), facts.to_dict())
    return facts
