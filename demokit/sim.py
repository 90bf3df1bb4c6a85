"""Making ManiSkill environments the same way everywhere (CPU sim, state obs, no window)."""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path
from typing import Any

from demokit import diskcache
from demokit.errors import BadInput

ENV_BUILT = False  # set by make_env: a process holding a simulator must not be forked


def quiet_imports() -> None:
    """Silence ManiSkill/SAPIEN start-up chatter that is not actionable for users."""
    os.environ.setdefault("SAPIEN_NO_DISPLAY", "1")
    import logging

    logging.getLogger("mani_skill").setLevel(logging.ERROR)
    # ManiSkill 3.0.1's logger is named "mani_skill " (trailing space) and set to INFO on import
    from mani_skill.utils.logging_utils import logger

    logger.setLevel(logging.ERROR)


def cached_fact(name: str, derive) -> Any:
    """``derive()``, remembered on disk per installed ManiSkill version (``$DEMOKIT_CACHE/sim/``)."""
    return diskcache.cached_json(versioned_cache("sim", name), derive)


def versioned_cache(folder: str, name: str) -> Path:
    """``$DEMOKIT_CACHE/<folder>/<name>-mani_skill-<version>.json``: a fact valid for this ManiSkill only."""
    from importlib.metadata import version

    return diskcache.root() / folder / f"{name}-mani_skill-{version('mani-skill')}.json"


def import_registry() -> list[str]:
    quiet_imports()
    import mani_skill.envs  # noqa: F401  (registers the envs)
    from mani_skill.utils.registration import REGISTERED_ENVS

    return sorted(REGISTERED_ENVS)


@lru_cache(maxsize=1)
def registered_envs() -> frozenset[str]:
    """ManiSkill's env ids (importing ManiSkill takes seconds: the list is remembered per version)."""
    return frozenset(cached_fact("registered_envs", import_registry))


def check_env_id(env_id: str, where: str = "") -> None:
    if env_id not in registered_envs():
        near = sorted(e for e in registered_envs() if e.split("-")[0].lower() in env_id.lower())[:3]
        hint = f" (did you mean {', '.join(near)}?)" if near else ""
        raise BadInput(f"{where + ': ' if where else ''}unknown ManiSkill env id {env_id!r}{hint}")


def env_spec(env_id: str) -> dict[str, Any]:
    """max_episode_steps and control frequency of a registered env (no sim created)."""
    check_env_id(env_id)

    def derive() -> dict[str, Any]:
        import_registry()
        from mani_skill.utils.registration import REGISTERED_ENVS

        return {"max_episode_steps": REGISTERED_ENVS[env_id].max_episode_steps}

    return cached_fact(f"env_spec-{env_id}", derive)


def make_env(
    env_id: str,
    obs_mode: str = "state",
    control_mode: str | None = None,
    sim_backend: str = "physx_cpu",
    max_episode_steps: int | None = None,
    render_mode: str | None = None,
    **kwargs: Any,
):
    """A single CPU ManiSkill env (gymnasium API), raising BadInput on an unknown id or mode."""
    check_env_id(env_id)
    import_registry()  # registers ManiSkill's envs with gymnasium
    import gymnasium as gym

    kw: dict[str, Any] = {
        "obs_mode": obs_mode,
        "sim_backend": sim_backend,
        "render_mode": render_mode,
        **kwargs,
    }
    if control_mode:
        kw["control_mode"] = control_mode
    if max_episode_steps is not None:
        kw["max_episode_steps"] = max_episode_steps
    global ENV_BUILT
    ENV_BUILT = True  # this process now holds SAPIEN state: demokit.pool will not fork it
    try:
        return gym.make(env_id, **kw)
    except (AssertionError, KeyError, ValueError) as e:
        raise BadInput(f"{env_id}: cannot make env with {kw} ({e})") from e
    except RuntimeError as e:
        if "vulkan" in str(e).lower() or "render" in str(e).lower():
            raise BadInput(
                f"{env_id}: SAPIEN found no Vulkan device ({e}); run scripts/setup.sh (Mesa >= 24.3 lavapipe)"
            ) from e
        raise


def control_freq(env) -> float:
    """Control frequency in Hz (steps per second of the policy)."""
    return float(env.unwrapped.control_freq)


def flat_state(env: Any) -> Any:
    """The flat ``state`` observation (D,) of a single env, whatever obs mode it was made with.

    Tasks add privileged object state (goal, object pose) to their observation only in state obs modes, so
    the env's obs-mode structure is switched to ``state`` while the state dict is read.
    """
    import numpy as np
    from mani_skill.envs.utils.observations import parse_obs_mode_to_struct
    from mani_skill.utils import common

    base = env.unwrapped
    saved = base.obs_mode_struct
    base.obs_mode_struct = parse_obs_mode_to_struct("state")
    try:
        flat = common.flatten_state_dict(base._get_obs_state_dict(base.get_info()), use_torch=True)
    finally:
        base.obs_mode_struct = saved
    return np.asarray(flat.cpu().numpy().reshape(-1), dtype=np.float32)
