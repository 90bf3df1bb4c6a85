"""The header of a ManiSkill file against ManiSkill and against its own data: the one file-level check every
command runs before it trusts a file (``demokit validate``, and every reader through
``demokit.formats.maniskill.validate``: subsample, merge, export, replay, info, audit, viz, card...). A file that
passes it can still have damaged episodes (``demokit.schema`` checks each one read); a file that fails it lies
about what it holds.

The ``.json`` alone:

- every episode record has the keys ManiSkill writes (``episode_id``, ``reset_kwargs``, ``control_mode``,
  ``elapsed_steps``), and a control mode is named (``env_kwargs`` or the records);
- every record has the keys, of the types, every other record has (``odd_ones_out``: ManiSkill writes all
  episodes alike); ``max_episode_steps`` is a whole number ManiSkill can count to;
- reset and episode seeds are whole numbers in ManiSkill's range, 0..2**32-1 (it seeds numpy's generator with
  them), and a recorded reset seed is the episode seed (ManiSkill's replay asserts it);
- the env id is ManiSkill's, its robot has the control mode and it takes the obs mode (``demokit.sim``); ``env_kwargs`` without a
  control mode (the env's default) over records of another mode is refused.

The ``.json`` against the ``.h5`` (the env's own facts, ``demokit.envfacts``: one env build, cached):

- the actors and articulations that every episode's ``env_states`` name are the env's (ManiSkill's replay
  sets each one by name): a ``.json`` that names another env over these states is refused; an episode whose
  states lack an object the env has and the other episodes name is refused (an episode naming an object the
  env lacks is left alone: tasks that build another object per episode);
- every episode's group holds what every other one holds (``actions``, ``terminated``, ``success``...);
- every episode's actions lie within the control mode's bounds (the controller's action space, with a
  margin of ``MARGIN`` of each range): actions relabelled with another controller are refused;
- the first episode's observations have the shape the obs mode records (``none``: none; ``state``: one flat
  array; ``state_dict``: a tree without cameras; camera modes: ``sensor_data``; ``pointcloud``: ``pointcloud``):
  a ``.json`` that names another obs mode over these observations is refused.

The data part is remembered per unchanged file pair and ManiSkill version while sound (``demokit.filecache``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from demokit import envfacts, filecache
from demokit.envfacts import env_facts
from demokit.envmodes import check_control_mode, env_modes, obs_listing, obs_mode_ok
from demokit.errors import BadInput
from demokit.problem import Problem
from demokit.seeds import MAX_SEED
from demokit.sim import check_env_id

SEED_MAX = MAX_SEED  # numpy's legacy seeding, which ManiSkill's reset uses: 0..2**32-1
MARGIN = 0.05  # of each action range: planners and clipping leave actions on (or just past) the bounds
CHECKS_VERSION = 3  # of the data checks below, in the remembered results' key (2: the obs mode's shape; 3:
# an episode's missing states and datasets)
REQUIRED_RECORD_KEYS = ("episode_id", "episode_seed", "reset_kwargs", "control_mode", "elapsed_steps")
_STATE_KINDS = ("actors", "articulations")


def header_problems(src: Any) -> list[Problem]:
    """What is wrong with the ``.json`` alone, against ManiSkill (no ``.h5`` read)."""
    js = str(src.json_path)
    probs = []
    if not src.control_mode:
        msg = "no control mode: neither env_info.env_kwargs nor the episode records name one"
        probs.append(Problem(js, msg))
    probs += _record_problems(src) + _seed_problems(src)
    return probs + (_env_problems(src) or _default_mode_problems(src))


def _default_mode_problems(src: Any) -> list[Problem]:
    """An ``env_kwargs`` without a control mode (or a null one: the env is made with its default) over records of another
    mode: ManiSkill's replay builds the env from ``env_kwargs`` and would step these actions through the
    default controller."""

    env_kwargs = ((src.meta.get("env_info") or {}).get("env_kwargs")) or {}
    if env_kwargs.get("control_mode") is not None or not src.control_mode:  # None: gym.make's default too
        return []
    default = (env_modes(src.env_id)["control_modes"] or [None])[0]
    if default is None or src.control_mode == default:
        return []
    msg = (f"env_info.env_kwargs names no control mode, so the env is made with {src.env_id}'s default "
           f"{default}, but the episodes were recorded under {src.control_mode}")  # fmt: skip
    return [Problem(str(src.json_path), msg)]


def _record_problems(src: Any) -> list[Problem]:
    """Each record has the keys ManiSkill writes, and those every other record has."""
    probs = []
    for rec, raw in zip(src.records, src.meta["episodes"], strict=True):
        missing = [k for k in REQUIRED_RECORD_KEYS if k not in raw]
        if missing:
            probs.append(Problem(str(src.json_path), f"record lacks {', '.join(missing)}", rec.episode_id))
    raws = dict(zip((r.episode_id for r in src.records), src.meta["episodes"], strict=True))
    typed = [(ep, {f"{k}:{type(v).__name__}" for k, v in raw.items()}) for ep, raw in raws.items()]
    odd = odd_ones_out(typed)  # with two episodes of two types each is odd: a null is the likelier damage
    for ep, lost in sorted(odd, key=lambda o: raws[o[0]].get(o[1][0].rsplit(":", 1)[0], 0) is not None)[:1]:
        key, kind = lost[0].rsplit(":", 1)
        msg = (f"record's {key} is {raws[ep][key]!r}, where the other episodes' records hold a {kind}"
               if key in raws[ep] else f"record lacks {key}, which the other episodes' records have")  # fmt: skip
        probs.append(Problem(str(src.json_path), msg, ep))
    return probs + _max_steps_problems(src)


INT32_MAX = 2**31 - 1  # ManiSkill counts an episode's steps in an int32 tensor


def _max_steps_problems(src: Any) -> list[Problem]:
    """``env_info.max_episode_steps``, where recorded, is a whole number 1..2**31-1."""
    info = src.meta.get("env_info") or {}
    if "max_episode_steps" not in info:  # ManiSkill writes it (None for an env without a limit)
        msg = "env_info has no max_episode_steps (ManiSkill writes it, and its replay reads it)"
        return [Problem(str(src.json_path), msg)]
    if info["max_episode_steps"] is None:
        return []
    v = info["max_episode_steps"]
    if _is_whole(v) and 1 <= v <= INT32_MAX:
        return []
    msg = f"env_info.max_episode_steps is {v!r}, expected a whole number 1..2**31-1 (ManiSkill's step count)"
    return [Problem(str(src.json_path), msg)]


def _is_whole(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _seed_problem(key: str, value: Any) -> str | None:
    """A recorded seed (a whole number, or a list of them) against ManiSkill's range."""
    seeds = value if isinstance(value, list) and value else [value]
    if not all(_is_whole(s) for s in seeds):
        return (
            f"{key} is {value!r}, expected a whole number 0..2**32-1: the episode's reset cannot be repeated"
        )
    bad = [s for s in seeds if not 0 <= s <= SEED_MAX]
    return f"{key} {bad[0]} is outside ManiSkill's seed range 0..2**32-1 ({SEED_MAX})" if bad else None


def _seed_problems(src: Any) -> list[Problem]:
    probs = []
    for raw in src.meta["episodes"]:
        reset = raw.get("reset_kwargs")
        recorded = (
            [("reset_kwargs.seed", reset["seed"])] if isinstance(reset, dict) and "seed" in reset else []
        )
        recorded += [("episode_seed", raw["episode_seed"])] if "episode_seed" in raw else []
        msgs = [m for key, value in recorded if (m := _seed_problem(key, value))]
        mismatch = _seed_mismatch(*[v for _, v in recorded]) if len(recorded) == 2 and not msgs else None
        probs += [Problem(str(src.json_path), m, raw.get("episode_id")) for m in [*msgs, mismatch] if m]
    return probs


def _seed_mismatch(reset_seed: Any, episode_seed: Any) -> str | None:
    """ManiSkill's replay asserts that a recorded reset seed (or a one-seed list) is the episode seed."""
    seeds = reset_seed if isinstance(reset_seed, list) else [reset_seed]
    if seeds == [episode_seed]:
        return None
    return (
        f"reset_kwargs.seed {reset_seed!r} is not the episode_seed {episode_seed!r} (ManiSkill's replay "
        "asserts they are equal)"
    )


def odd_ones_out(keys_by_episode: list[tuple[Any, set[str]]]) -> list[tuple[Any, list[str]]]:
    """(episode, keys it lacks) for each episode lacking keys the others hold (all others, or a majority of
    all): ManiSkill writes every episode alike, so such an episode lost part of its record or data."""
    n = len(keys_by_episode)
    counts: dict[str, int] = {}
    for _, keys in keys_by_episode:
        for k in keys:
            counts[k] = counts.get(k, 0) + 1
    usual = {k for k, c in counts.items() if c > n / 2 or c == n - 1}
    return [(ep, sorted(usual - keys)) for ep, keys in keys_by_episode if usual - keys]


def _env_problems(src: Any) -> list[Problem]:
    """The env id is ManiSkill's, and its robot has the file's control mode (remembered per version)."""

    try:
        check_env_id(src.env_id)
        if src.control_mode:
            check_control_mode(src.env_id, src.control_mode)
        modes = env_modes(src.env_id)
        if src.obs_mode and not obs_mode_ok(src.obs_mode, modes):  # the env cannot have recorded it
            msg = f"env_kwargs.obs_mode {src.obs_mode!r} is not an obs mode of {src.env_id}: {obs_listing(modes)}"
            return [Problem(str(src.json_path), msg)]
        return []
    except BadInput as e:
        return [Problem(str(src.json_path), str(e))]


def consistency_problems(src: Any) -> list[Problem]:
    """``header_problems``, then (for a sound header) the header against the ``.h5``'s data."""
    from importlib.metadata import version

    probs = header_problems(src)
    if probs:
        return probs
    kind = f"consistency-v{envfacts.VERSION}.{CHECKS_VERSION}-mani_skill-{version('mani-skill')}"
    return filecache.cached(
        kind, [src.h5_path, src.json_path], lambda: data_problems(src), keep=lambda p: not p
    )


def data_problems(src: Any) -> list[Problem]:
    """The state names of the file and the first episode's actions past the bounds, against the env (HDF5's
    low-level calls)."""

    facts = env_facts(src.env_id, src.control_mode)
    low, high = np.asarray(facts.action_low), np.asarray(facts.action_high)
    margin = np.where(np.isfinite(high - low), MARGIN * (high - low), 0.0)
    f, fid = str(src.h5_path), src.h5.id
    per_episode: list[tuple[int, dict[str, set[str]]]] = []
    members: list[tuple[int, set[str]]] = []
    bounds: Problem | None = None
    try:
        for rec in src.records:
            group = src.group_name(rec.episode_id)
            per_episode.append((rec.episode_id, _state_names(fid, group)))
            held = _member_names(fid, group)
            members += [(rec.episode_id, held)] if held is not None else []
            if bounds is None:
                msg = _action_problem(_actions(fid, group, len(low)), low, high, margin, src)
                bounds = Problem(f, msg, rec.episode_id) if msg else None
    except (OSError, RuntimeError) as e:
        return [Problem(f, f"the .h5 cannot be read, truncated or corrupt ({e})")]
    probs = [Problem(f, m) for m in _names_problems(_common_names(per_episode), facts)]
    probs += [Problem(f, m, ep) for ep, m in _missing_names(per_episode, facts)][:1]
    probs += [Problem(f, f"holds no {', '.join(lost)}, which the other episodes hold", ep)
              for ep, lost in odd_ones_out(members)][:1]  # fmt: skip
    obs = _obs_problem(src)
    return probs + ([bounds] if bounds is not None else []) + ([Problem(f, obs)] if obs else [])


def _common_names(per_episode: list[tuple[int, dict[str, set[str]]]]) -> dict[str, set[str]]:
    """{kind: the names every episode's states hold} (kinds no episode holds are absent)."""
    names: dict[str, set[str]] = {}
    for _, held_by_kind in per_episode:
        for kind, held in held_by_kind.items():
            names[kind] = names[kind] & held if kind in names else set(held)
    return names


def _missing_names(per_episode: list[tuple[int, dict[str, set[str]]]], facts: Any) -> list[tuple[int, str]]:
    """(episode, message) for each episode whose states lack an object the env has and the other episodes
    name (``odd_ones_out``): its states were lost, and the replay would leave that object where the reset put
    it. An episode naming an object the env lacks is one of a task that builds another object per episode: it
    is left alone."""
    found = []
    for kind in _STATE_KINDS:
        theirs = facts.state_names_of(kind)
        held = {ep: names[kind] for ep, names in per_episode if kind in names}
        for ep, lost in odd_ones_out(list(held.items())):
            lost = [x for x in lost if x in theirs]
            if lost and not held[ep] - theirs:
                found.append((ep, f"env_states/{kind} lack {', '.join(lost)}, which {facts.env_id} has and the "
                                  f"other episodes' states name: this episode's states are incomplete"))  # fmt: skip
    return found


_CAMERA_WORDS = ("rgb", "depth", "sensor_data")


def obs_kind(node: Any) -> str:
    """What an episode's ``obs`` node holds: "none", "flat", "pointcloud", "cameras" or "tree"."""
    import h5py

    if node is None or (isinstance(node, h5py.Group) and len(node) == 0):
        return "none"
    if isinstance(node, h5py.Dataset):
        return "flat"
    return "pointcloud" if "pointcloud" in node else "cameras" if "sensor_data" in node else "tree"


def expected_obs_kinds(obs_mode: str) -> tuple[str, ...] | None:
    """The ``obs_kind``s ManiSkill records for ``obs_mode`` (None: a mode this check does not know)."""
    if obs_mode == "none":
        return ("none",)
    if obs_mode == "state":
        return ("flat",)
    if obs_mode == "state_dict":
        return ("tree",)
    if "pointcloud" in obs_mode:
        return ("pointcloud",)
    if any(w in obs_mode for w in _CAMERA_WORDS):
        return ("cameras",)
    return None


def _obs_problem(src: Any) -> str | None:
    """The first episode's observations against the obs mode the header names."""
    wanted = expected_obs_kinds(src.obs_mode)
    if wanted is None or not src.records:
        return None
    group = src.h5.get(src.group_name(src.records[0].episode_id))
    kind = obs_kind(group.get("obs") if group is not None else None)
    if kind in wanted:
        return None
    return (f"env_kwargs.obs_mode is {src.obs_mode!r}, but episode {src.records[0].episode_id}'s obs holds "
            f"{'no observations' if kind == 'none' else kind + ' observations'} (not what that mode records)")  # fmt: skip


def _member_names(fid: Any, group: str) -> set[str] | None:
    """The names in one episode's group (``actions``, ``obs``, ``terminated``...); None where it is absent."""
    import h5py

    try:
        return {n.decode() for n in h5py.h5g.open(fid, group.encode())}
    except (KeyError, ValueError, TypeError):  # no such group: the schema check names it
        return None


def _state_names(fid: Any, group: str) -> dict[str, set[str]]:
    """{kind: names} of one episode's ``env_states`` groups (``actors``, ``articulations``)."""
    import h5py

    out = {}
    for kind in _STATE_KINDS:
        try:
            gid = h5py.h5g.open(fid, f"{group}/env_states/{kind}".encode())
        except (KeyError, ValueError, TypeError):  # absent, or not a group: the schema check names it
            continue
        out[kind] = {n.decode() for n in gid}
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


def _actions(fid: Any, group: str, width: int) -> np.ndarray | None:
    """An episode's (T, width) float actions, None where they are absent or misshapen (the schema check
    names those)."""
    import h5py

    try:
        d = h5py.h5d.open(fid, f"{group}/actions".encode())
    except (KeyError, ValueError, TypeError):
        return None
    if d.dtype.kind != "f" or len(d.shape) != 2 or d.shape[1] != width or d.shape[0] == 0:
        return None
    arr = np.empty(d.shape, dtype=d.dtype)
    d.read(h5py.h5s.ALL, h5py.h5s.ALL, arr)
    return arr


def _action_problem(
    data: np.ndarray | None, low: np.ndarray, high: np.ndarray, margin: np.ndarray, src: Any
) -> str | None:
    if data is None:
        return None
    lo, hi = data.min(axis=0), data.max(axis=0)  # NaN compares false: the schema check names it
    out = np.nonzero((lo < low - margin) | (hi > high + margin))[0]
    if not len(out):
        return None
    c = int(out[0])
    value = lo[c] if lo[c] < low[c] - margin[c] else hi[c]
    return (
        f"actions column {c} reaches {value:.4g}, outside {src.control_mode}'s bounds "
        f"[{low[c]:.4g}, {high[c]:.4g}] for {src.env_id}: the control mode does not fit these actions"
    )
