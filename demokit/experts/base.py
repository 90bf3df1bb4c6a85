"""The Expert interface every demonstrator implements, and the registry ``--expert SPEC`` resolves.

An expert drives ONE single-env CPU ManiSkill env (gymnasium API, batch size 1):

- ``control_mode``: the control mode it acts in (the generator makes the env with it);
  ``control_modes`` lists every mode it can act in (default: just ``control_mode``). The generator may set
  ``control_mode`` to another entry of ``control_modes`` before the first ``reset``.
- ``obs_mode``: the observation mode ``act`` needs, or None when it reads privileged state from
  ``env.unwrapped`` only. When the recorded obs mode differs, the generator computes the expert's obs itself
  (``state_obs``), so ``act`` always receives obs in ``obs_mode``.
- ``reset(env, seed)`` is called right after ``env.reset(seed=seed)``; ``act(env, obs)`` returns one action
  (shape (A,), float32) for the current step.
- ``episode_done()``: whether a successful episode may end at this step (default: at its first success);
  an expert that shows holding still at its goal says no until it has held there.
- ``max_episode_steps``: the step limit its episodes need, or None; when no limit is given the generator
  raises the env's own to it.
- ``failure_reason(env, info)`` may name why a finished, unsuccessful episode failed (manifest statistics).
- ``act`` raises ``ExpertFailure`` when it cannot go on with this episode (the generator records it as the
  episode's failure reason); any other exception is a bug and stops the run.

Specs are ``NAME`` or ``NAME:ARG`` (``scripted``, ``ppo:CHECKPOINT``). The registry maps NAME to a lazily
imported ``"module:callable"``; ``callable(arg: str | None, env_id: str) -> Expert``.
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any

import numpy as np

from demokit.errors import BadInput
from demokit.sim import flat_state

EXPERTS: dict[str, str] = {
    "scripted": "demokit.experts.scripted_smooth:make_scripted_expert",
    "ppo": "demokit.experts.ppo:load_ppo_expert",
}


class ExpertFailure(Exception):
    """An expert's expected failure of one episode (no plan, no grasp): recorded, not raised further."""


class Expert(ABC):
    """A demonstrator for one env id; see the module docstring for the contract."""

    name: str = "expert"
    env_id: str = ""
    control_mode: str = "pd_ee_delta_pos"
    obs_mode: str | None = None
    deterministic: bool = True
    max_episode_steps: int | None = None

    @property
    def control_modes(self) -> tuple[str, ...]:
        return (self.control_mode,)

    @abstractmethod
    def reset(self, env: Any, seed: int) -> None:
        """Prepare for a new episode; ``env`` has just been reset with ``seed``."""

    @abstractmethod
    def act(self, env: Any, obs: Any) -> np.ndarray:
        """One action (A,) for the env's current state."""

    def episode_done(self) -> bool:
        """Whether a successful episode may end after the last action (default: yes, at its first success)."""
        return True

    def failure_reason(self, env: Any, info: dict[str, Any]) -> str | None:
        """Why the finished episode failed, if the expert can tell (e.g. "grasp missed")."""
        return None

    def input_files(self) -> list[tuple[Path, str]]:
        """(file, role) of each file the expert acts from (a checkpoint): inputs of what it generates."""
        return []

    def provenance(self) -> dict[str, Any] | None:
        """The manifest of what made this expert (a trained checkpoint's), embedded as a parent of the
        generation manifest so that cards state the expert's own measured success."""
        return None

    def describe(self) -> dict[str, Any]:
        """What the generation manifest records about this expert."""
        return {
            "name": self.name,
            "env_id": self.env_id,
            "control_mode": self.control_mode,
            "obs_mode": self.obs_mode,
            "deterministic": self.deterministic,
        }


def register_expert(name: str, target: str) -> None:
    """Register ``name`` -> ``"module:callable"`` (imported only when used)."""
    if ":" not in target:
        raise ValueError(f"expert target {target!r} must be 'module:callable'")
    EXPERTS[name] = target


def parse_spec(spec: str) -> tuple[str, str | None]:
    """``"ppo:ckpt.zip"`` -> ("ppo", "ckpt.zip"); ``"scripted"`` -> ("scripted", None)."""
    spec = (spec or "").strip()
    name, sep, arg = spec.partition(":")
    if not name:
        raise BadInput(f"`expert`: empty expert spec {spec!r} (known: {', '.join(sorted(EXPERTS))})")
    return name, (arg if sep else None)


def _resolve(name: str):
    target = EXPERTS.get(name)
    if target is None:
        raise BadInput(f"`expert`: unknown expert {name!r} (known: {', '.join(sorted(EXPERTS))})")
    module_name, _, attr = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as e:
        if e.name and (module_name == e.name or module_name.startswith(e.name + ".")):
            raise BadInput(f"`expert`: expert {name!r} is not available in this build ({target})") from e
        raise
    factory = getattr(module, attr, None)
    if factory is None:
        raise BadInput(f"`expert`: expert {name!r} is not available in this build ({target} missing)")
    return factory


def make_expert(spec: str, env_id: str) -> Expert:
    """Build the expert named by ``spec`` for ``env_id`` (BadInput on an unknown name or bad argument)."""
    name, arg = parse_spec(spec)
    factory = _resolve(name)
    expert = factory(arg, env_id)
    if not isinstance(expert, Expert):
        raise BadInput(f"`expert`: {spec!r} did not produce an Expert (got {type(expert).__name__})")
    return expert


def state_obs(env: Any) -> np.ndarray:
    """The flat ``state`` observation (D,) of a single env, whatever obs mode the env was made with."""

    return flat_state(env)
