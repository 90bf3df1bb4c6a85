"""What a ManiSkill env accepts, known before any simulator starts: its robot, the robot's control modes and
the env's observation modes, read from ManiSkill's classes and remembered per ManiSkill version
(``$DEMOKIT_CACHE/sim/env_modes-<env>``).

The env class names its default robot (``robot_uids``) and its observation modes (``SUPPORTED_OBS_MODES``);
the robot's agent class lists its controller configs (``_controller_configs``), which for ManiSkill's robots
is built from class attributes alone, so no env is built. An agent whose configs need a loaded robot is
read from one env build instead. ``check_modes`` is the one check every command that takes a control or
observation mode runs (replay, generate, eval, pipeline, expert train).
"""

from __future__ import annotations

import inspect
from functools import lru_cache
from typing import Any

from demokit.errors import BadInput
from demokit.sim import cached_fact, check_env_id, import_registry, make_env

# obs modes ManiSkill's parse_obs_mode_to_struct (3.0.1) takes by name; any other is textures joined by "+"
_NAMED_OBS = ("rgbd", "pointcloud", "sensor_data")
_STATE_PARTS = ("state", "state_dict", "none")


def _registry_modes(env_id: str) -> dict[str, Any]:
    import_registry()
    from mani_skill.envs.utils.observations import ALL_VISUAL_TEXTURES
    from mani_skill.utils.registration import REGISTERED_ENVS

    spec = REGISTERED_ENVS[env_id]
    robot = spec.default_kwargs.get("robot_uids")
    if robot is None:
        p = inspect.signature(spec.cls.__init__).parameters.get("robot_uids")
        robot = p.default if p is not None and p.default is not inspect.Parameter.empty else None
    modes = _class_control_modes(robot)
    if modes is None:  # the agent's configs need a loaded robot (or several agents): build the env once
        robot, modes = _built_control_modes(env_id)
    return {
        "robot": robot if isinstance(robot, str) else "+".join(map(str, robot or [])),
        "control_modes": modes,
        "obs_modes": list(spec.cls.SUPPORTED_OBS_MODES),
        "textures": list(ALL_VISUAL_TEXTURES),
    }


def _class_control_modes(robot: Any) -> list[str] | None:
    """The control modes the agent class ``robot`` lists without a robot loaded, else None."""
    from mani_skill.agents.registration import REGISTERED_AGENTS

    if not isinstance(robot, str) or robot not in REGISTERED_AGENTS:
        return None
    cls = REGISTERED_AGENTS[robot].agent_cls
    prop = inspect.getattr_static(cls, "_controller_configs", None)
    if not isinstance(prop, property) or prop.fget is None:
        return None
    try:
        return [str(k) for k in prop.fget(cls.__new__(cls))]
    except Exception:  # noqa: BLE001 (reads the robot or the scene: only a built env knows)
        return None


def _built_control_modes(env_id: str) -> tuple[Any, list[str]]:
    env = make_env(env_id, obs_mode="none")
    try:
        agent = env.unwrapped.agent
        return getattr(agent, "uid", None), [str(m) for m in getattr(agent, "supported_control_modes", [])]
    finally:
        env.close()


@lru_cache(maxsize=32)
def env_modes(env_id: str) -> dict[str, Any]:
    """``{"robot", "control_modes" (the default first), "obs_modes", "textures"}`` of ``env_id``."""
    check_env_id(env_id)
    return dict(cached_fact(f"env_modes-{env_id}", lambda: _registry_modes(env_id)))


def robot_of(env_id: str) -> str:
    """The robot ``env_id`` is made with by default (``panda`` for PickCube-v1)."""
    return str(env_modes(env_id)["robot"] or "")


def obs_mode_ok(mode: str, modes: dict[str, Any]) -> bool:
    """Whether the env takes obs mode ``mode``: one it names, or (``any_textures``) textures joined by "+",
    as ManiSkill's ``BaseEnv`` and ``parse_obs_mode_to_struct`` decide."""
    supported = modes["obs_modes"]
    if mode == "any_textures" or (mode not in supported and "any_textures" not in supported):
        return False
    if mode in _NAMED_OBS:
        return True
    allowed = {*modes["textures"], *_STATE_PARTS, "pointcloud"}
    return all(part in allowed for part in mode.split("+"))


def brief_listing(modes: list[str]) -> str:
    """Modes sharing their first two words in braces: ``pd_joint_{pos,vel}, pd_ee_{delta_pos,pose}``."""
    groups: dict[str, list[str]] = {}
    for m in modes:
        head, sep, rest = m.partition("_")
        word, sep2, tail = rest.partition("_")
        key = f"{head}_{word}_" if sep and sep2 else m
        groups.setdefault(key, []).append(tail if key != m else "")
    return ", ".join(
        key if tails == [""] else (key + tails[0] if len(tails) == 1 else f"{key}{{{','.join(tails)}}}")
        for key, tails in groups.items()
    )


def obs_listing(modes: dict[str, Any]) -> str:
    named = [m for m in modes["obs_modes"] if m != "any_textures"]
    if "any_textures" in modes["obs_modes"]:
        named += [m for m in _NAMED_OBS if m not in named]
        return f"{', '.join(named)}, or textures joined by '+' ({', '.join(modes['textures'])}; with state)"
    return ", ".join(named)


def check_modes(
    env_id: str, control_mode: str | None = None, obs_mode: str | None = None, source: str = ""
) -> None:
    """BadInput, one line, unless ``env_id``'s robot has ``control_mode`` and the env gives ``obs_mode``
    (None: not asked); ``source``: what the data are in now (``the source x.h5 is in pd_joint_pos``)."""
    modes = env_modes(env_id)
    tail = f"; {source}" if source else ""
    if control_mode is not None and control_mode not in modes["control_modes"]:
        raise BadInput(
            f"`control_mode` {control_mode!r} is not a control mode of {env_id} (robot {modes['robot']}): "
            f"{brief_listing(modes['control_modes'])}{tail}"
        )
    if obs_mode is not None and not obs_mode_ok(obs_mode, modes):
        raise BadInput(f"`obs_mode` {obs_mode!r} is not an obs mode of {env_id}: {obs_listing(modes)}{tail}")


def check_control_mode(env_id: str, mode: str, where: str = "") -> None:
    """BadInput unless ``env_id``'s robot has ``mode``, a control mode a file records (no option names it)."""
    modes = env_modes(env_id)["control_modes"]
    if mode not in modes:
        raise BadInput(
            f"{where + ': ' if where else ''}control mode {mode!r} is not one of {env_id}'s ({', '.join(modes)})"
        )
