"""The header of a ManiSkill file against ManiSkill and against its own data: the one file-level check every
command runs before it trusts a file (``demokit validate``, and every reader through ``demokit.validation``:
subsample, merge, export, replay, info, audit, viz, card...). A file that passes it can still have damaged
episodes (``demokit.schema`` checks each one read); a file that fails it lies about what it holds.

The ``.json`` alone:

- every episode record has the keys ManiSkill writes (``episode_id``, ``reset_kwargs``, ``control_mode``,
  ``elapsed_steps``), and a control mode is named (``env_kwargs`` or the records);
- reset and episode seeds lie in ManiSkill's range, 0..2**32-1 (it seeds numpy's generator with them);
- the env id is ManiSkill's and its robot has the control mode (``demokit.sim``).

The ``.json`` against the ``.h5`` (the env's own facts, ``demokit.envfacts``: one env build, cached):

- the actors and articulations that every episode's ``env_states`` name are the env's (ManiSkill's replay
  sets each one by name): a ``.json`` that names another env over these states is refused (an object only
  some episodes name is left alone: tasks that build another object per episode);
- every episode's actions lie within the control mode's bounds (the controller's action space, with a
  margin of ``MARGIN`` of each range): actions relabelled with another controller are refused.

The data part is remembered per unchanged file pair and ManiSkill version while sound (``demokit.filecache``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from demokit.errors import BadInput
from demokit.problem import Problem
from demokit.seeds import MAX_SEED

SEED_MAX = MAX_SEED  # numpy's legacy seeding, which ManiSkill's reset uses: 0..2**32-1
MARGIN = 0.05  # of each action range: planners and clipping leave actions on (or just past) the bounds
REQUIRED_RECORD_KEYS = ("episode_id", "reset_kwargs", "control_mode", "elapsed_steps")
_STATE_KINDS = ("actors", "articulations")


def header_problems(src: Any) -> list[Problem]:
    """What is wrong with the ``.json`` alone, against ManiSkill (no ``.h5`` read)."""
    js = str(src.json_path)
    probs = []
    if not src.control_mode:
        msg = "no control mode: neither env_info.env_kwargs nor the episode records name one"
        probs.append(Problem(js, msg))
    probs += _record_problems(src) + _seed_problems(src)
    return probs + _env_problems(src)


def _record_problems(src: Any) -> list[Problem]:
    probs = []
    for rec, raw in zip(src.records, src.meta["episodes"], strict=True):
        missing = [k for k in REQUIRED_RECORD_KEYS if k not in raw]
        if missing:
            probs.append(Problem(str(src.json_path), f"record lacks {', '.join(missing)}", rec.episode_id))
    return probs


def _seeds(value: Any) -> list[int]:
    if isinstance(value, list):
        return [v for v in value if isinstance(v, int)]
    return [value] if isinstance(value, int) and not isinstance(value, bool) else []


def _seed_problems(src: Any) -> list[Problem]:
    probs = []
    for raw in src.meta["episodes"]:
        for key, value in (("reset_kwargs.seed", (raw.get("reset_kwargs") or {}).get("seed")),
                           ("episode_seed", raw.get("episode_seed"))):  # fmt: skip
            bad = [s for s in _seeds(value) if not 0 <= s <= SEED_MAX]
            if bad:
                msg = f"{key} {bad[0]} is outside ManiSkill's seed range 0..2**32-1 ({SEED_MAX})"
                probs.append(Problem(str(src.json_path), msg, raw.get("episode_id")))
    return probs


def _env_problems(src: Any) -> list[Problem]:
    """The env id is ManiSkill's, and its robot has the file's control mode (remembered per version)."""
    from demokit.sim import check_control_mode, check_env_id

    try:
        check_env_id(src.env_id)
        if src.control_mode:
            check_control_mode(src.env_id, src.control_mode)
        return []
    except BadInput as e:
        return [Problem(str(src.json_path), str(e))]


def consistency_problems(src: Any) -> list[Problem]:
    """``header_problems``, then (for a sound header) the header against the ``.h5``'s data."""
    from importlib.metadata import version

    from demokit import envfacts, filecache

    probs = header_problems(src)
    if probs:
        return probs
    kind = f"consistency-v{envfacts.VERSION}-mani_skill-{version('mani-skill')}"
    return filecache.cached(
        kind, [src.h5_path, src.json_path], lambda: data_problems(src), keep=lambda p: not p
    )


def data_problems(src: Any) -> list[Problem]:
    """The state names of the file and the first episode's actions past the bounds, against the env."""
    from demokit.envfacts import env_facts

    facts = env_facts(src.env_id, src.control_mode)
    f = str(src.h5_path)
    names: dict[str, set[str]] = {}
    bounds: Problem | None = None
    try:
        for rec in src.records:
            g = src.h5.get(src.group_name(rec.episode_id))
            if g is None or not hasattr(g, "keys"):
                continue  # the listing check names it
            for kind, held in _state_names(g).items():
                names[kind] = names[kind] & held if kind in names else held
            msg = None if bounds is not None else _action_problem(g, facts, src)
            bounds = bounds or (Problem(f, msg, rec.episode_id) if msg else None)
    except (OSError, KeyError, RuntimeError, TypeError, ValueError) as e:
        return [Problem(f, f"the .h5 cannot be read, truncated or corrupt ({e})")]
    probs = [Problem(f, m) for m in _names_problems(names, facts)]
    return probs + ([bounds] if bounds is not None else [])


def _state_names(g: Any) -> dict[str, set[str]]:
    """{kind: names} of one episode's ``env_states`` groups (``actors``, ``articulations``)."""
    states = g.get("env_states")
    if states is None or not hasattr(states, "keys"):
        return {}
    out = {}
    for kind in _STATE_KINDS:
        node = states.get(kind)
        if node is not None and hasattr(node, "keys"):
            out[kind] = set(node.keys())
    return out


def _names_problems(names: dict[str, set[str]], facts: Any) -> list[str]:
    """Names that every episode's states hold and the env lacks (tasks that build another object per
    episode name it in some episodes only: those are left to the replay)."""
    probs = []
    for kind, held in names.items():
        theirs = facts.state_names_of(kind)
        extra = sorted(held - theirs)
        if extra:
            probs.append(
                f"env_states/{kind} name {', '.join(extra)}, which {facts.env_id} does not have (its "
                f"{kind}: {', '.join(sorted(theirs)) or 'none'}): the .json's env id does not fit these states"
            )
    return probs


def _action_problem(g: Any, facts: Any, src: Any) -> str | None:
    a = g.get("actions")
    low = np.asarray(facts.action_low, dtype=np.float64)
    high = np.asarray(facts.action_high, dtype=np.float64)
    if a is None or not hasattr(a, "dtype") or a.dtype.kind != "f" or a.ndim != 2 or a.shape[1] != len(low):
        return None  # the schema check names a missing or misshapen actions dataset
    if a.shape[0] == 0:
        return None
    data = a[()]
    margin = np.where(np.isfinite(high - low), MARGIN * (high - low), 0.0)
    with np.errstate(invalid="ignore"):
        lo, hi = np.nanmin(data, axis=0), np.nanmax(data, axis=0)
    out = np.nonzero((lo < low - margin) | (hi > high + margin))[0]
    if not len(out):
        return None
    c = int(out[0])
    value = lo[c] if lo[c] < low[c] - margin[c] else hi[c]
    return (
        f"actions column {c} reaches {value:.4g}, outside {src.control_mode}'s bounds "
        f"[{low[c]:.4g}, {high[c]:.4g}] for {src.env_id}: the control mode does not fit these actions"
    )
