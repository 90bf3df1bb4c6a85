"""The parameters of one generation run, resolved once from the flags and, on resume, the earlier run.

``GenerationRequest`` is what was asked (None: not given); ``resolve_params`` fills the defaults and, on
resume, takes the unset parameters from the earlier run's manifest (``PreviousRun``), refusing the ones that
differ (``n`` and ``max_attempts`` may grow). The expert is built once here, which settles the control and
obs modes and reports a bad expert before any worker starts.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from demokit.envmodes import check_modes
from demokit.errors import BadInput
from demokit.experts.base import Expert, make_expert
from demokit.experts.generation_worker import LoggedAttempt
from demokit.manifest import Manifest
from demokit.manifest_types import GenerationManifest
from demokit.names import MANIFEST_FILE
from demokit.seeds import GENERATION_SEED_BASE
from demokit.sim import check_env_id, env_spec

# parameters that must match when resuming (n and max_attempts may grow)
RESUME_FIXED = ("env_id", "expert", "seed", "control_mode", "obs_mode", "max_episode_steps", "keep_failed")


def default_max_attempts(n: int) -> int:
    return max(3 * n, n + 10)


def env_default_steps(env_id: str) -> int | None:

    return env_spec(env_id)["max_episode_steps"]


@dataclasses.dataclass(frozen=True)
class GenerationRequest:
    """The generation parameters as given (None: not given, a default or the earlier run's applies)."""

    env_id: str | None = None
    expert: str | None = None
    n: int | None = None
    seed: int | None = None
    control_mode: str | None = None
    obs_mode: str | None = None
    max_episode_steps: int | None = None
    max_attempts: int | None = None
    keep_failed: bool | None = None


@dataclasses.dataclass(frozen=True)
class GenerationParams:
    """The resolved parameters of a run (what the manifest records)."""

    env_id: str
    expert: str
    n: int
    seed: int
    control_mode: str
    obs_mode: str
    max_episode_steps: int
    max_episode_steps_is_env_default: bool
    env_max_episode_steps: int | None
    max_attempts: int
    keep_failed: bool

    @property
    def source_type(self) -> str:
        """RecordEpisode's ``source_type`` for this expert."""
        return "rl" if self.expert.startswith("ppo") else self.expert.split(":")[0]


@dataclasses.dataclass(frozen=True)
class PreviousRun:
    """What a resumed run takes from the earlier run's manifest."""

    parameters: dict[str, Any]
    attempt_log: tuple[LoggedAttempt, ...]
    wall_time_s: float

    @classmethod
    def read(cls, out: Path) -> PreviousRun | None:
        """The earlier run in ``out``, or None when nothing was written there."""

        mpath = out / MANIFEST_FILE
        if not out.exists():
            return None
        if not mpath.is_file():
            raise BadInput(f"{out}: `resume` needs {MANIFEST_FILE} from an earlier `demokit generate` there")
        m = Manifest.read(mpath)
        if m.kind != "generation":
            raise BadInput(f"{mpath}: a {m.kind} manifest, not a generation manifest; cannot `resume`")
        run = GenerationManifest.from_manifest(m)
        log = tuple(LoggedAttempt.from_dict(a) for a in run.attempt_log)
        return cls(dict(m.parameters), log, float(run.wall_time_s))

    @property
    def successes(self) -> int:
        return sum(1 for a in self.attempt_log if a.success)

    @property
    def steps_were_env_default(self) -> bool | None:
        """The earlier run's own answer (None in manifests written before it was recorded)."""
        value = self.parameters.get("max_episode_steps_is_env_default")
        return None if value is None else bool(value)


def _merge_previous(req: GenerationRequest, prev: PreviousRun) -> GenerationRequest:
    """The request with its unset parameters taken from the earlier run; a set one must agree with it."""
    p = prev.parameters
    fixed: dict[str, Any] = {}
    for k in RESUME_FIXED:
        given = getattr(req, k)
        if given is not None and given != p[k]:
            raise BadInput(
                f"`resume`: {k} {given!r} differs from the earlier run's {p[k]!r} (use `force` to start over)"
            )
        fixed[k] = p[k]
    max_attempts = req.max_attempts
    if max_attempts is None:  # the earlier limit, raised to the default for a larger n
        max_attempts = p["max_attempts"]
        if req.n is not None and int(req.n) > int(p["n"]):
            max_attempts = max(int(p["max_attempts"]), default_max_attempts(int(req.n)))
    n = p["n"] if req.n is None else req.n
    return dataclasses.replace(req, **fixed, n=n, max_attempts=max_attempts)


def _steps_default(req: GenerationRequest, prev: PreviousRun | None) -> bool:
    """Whether the step limit is the env's default (on resume: the earlier run's answer)."""
    default = req.max_episode_steps is None
    if prev is None:
        return default
    earlier = prev.steps_were_env_default
    same = req.max_episode_steps is None or req.max_episode_steps == prev.parameters["max_episode_steps"]
    return bool(default if earlier is None else earlier) and same


def _check_counts(req: GenerationRequest) -> tuple[int, int, int]:
    """(n, seed, max_attempts), checked and with their defaults."""

    if req.n is None or int(req.n) < 1:
        raise BadInput(f"`n` must be at least 1 (got {req.n})")
    n = int(req.n)
    seed = GENERATION_SEED_BASE if req.seed is None else int(req.seed)
    if seed < 0:
        raise BadInput(f"`seed` must be >= 0 (got {seed})")
    max_attempts = default_max_attempts(n) if req.max_attempts is None else int(req.max_attempts)
    if max_attempts < n:
        raise BadInput(f"`max_attempts` {max_attempts} is below `n` {n}: `n` can never be reached")
    return n, seed, max_attempts


def _step_limit(env_id: str, given: int | None, needed: int | None = None) -> tuple[int, int | None]:
    """(the step limit, the env's registered one); without ``given``, the env's raised to the expert's
    ``needed``."""
    env_steps = env_default_steps(env_id)
    if given is None:
        if env_steps is None and needed is None:
            raise BadInput(f"{env_id} has no registered step limit: give `max_episode_steps`")
        return max(int(env_steps or 0), int(needed or 0)), env_steps
    if int(given) < 1:
        raise BadInput(f"`max_episode_steps` must be at least 1 (got {given})")
    return int(given), env_steps


def _settle_modes(ex: Expert, req: GenerationRequest) -> tuple[str, str]:
    """(control mode, obs mode): the given ones if the expert can act in them, else the expert's own."""
    control_mode = req.control_mode
    if control_mode is None:
        control_mode = ex.control_mode
    elif control_mode not in ex.control_modes:
        raise BadInput(
            f"`control_mode` {control_mode}: expert {req.expert!r} acts in {', '.join(ex.control_modes)}"
        )
    ex.control_mode = control_mode
    obs_mode = req.obs_mode if req.obs_mode is not None else ex.obs_mode or "state"
    if ex.obs_mode not in (None, obs_mode, "state"):
        raise BadInput(f"`obs_mode` {obs_mode}: expert {req.expert!r} needs obs mode {ex.obs_mode}")
    return control_mode, obs_mode


def resolve_params(req: GenerationRequest, prev: PreviousRun | None) -> tuple[GenerationParams, Expert]:
    """The run's parameters and its expert (built once here: bad input fails before any worker starts)."""

    steps_default = _steps_default(req, prev)
    if prev is not None:
        req = _merge_previous(req, prev)
    if not req.env_id:
        raise BadInput("`env_id` is required")
    if not req.expert:
        raise BadInput("`expert` is required (scripted or ppo:CHECKPOINT)")
    check_env_id(req.env_id, "`env_id`")
    n, seed, max_attempts = _check_counts(req)
    check_modes(req.env_id, req.control_mode, req.obs_mode)  # before the expert is loaded
    ex = make_expert(req.expert, req.env_id)
    max_steps, env_steps = _step_limit(req.env_id, req.max_episode_steps, ex.max_episode_steps)
    steps_default = steps_default and max_steps == env_steps  # an expert's longer need is no env default
    control_mode, obs_mode = _settle_modes(ex, req)
    check_modes(req.env_id, control_mode, obs_mode)  # the expert's own, where none was given
    params = GenerationParams(
        env_id=req.env_id,
        expert=req.expert,
        n=n,
        seed=seed,
        control_mode=control_mode,
        obs_mode=obs_mode,
        max_episode_steps=max_steps,
        max_episode_steps_is_env_default=steps_default,
        env_max_episode_steps=env_steps,
        max_attempts=max_attempts,
        keep_failed=bool(req.keep_failed),
    )
    return params, ex
