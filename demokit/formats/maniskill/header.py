"""A trajectory ``.json`` parsed once into typed records, with one clear line for every wrong JSON type.

ManiSkill writes ``{"env_info": {"env_id", "env_kwargs", "max_episode_steps"}, "episodes": [...]}``; every
reader takes the ``TrajectoryHeader`` built here instead of reading the dictionary with ``.get()``. The raw
dictionary is kept beside it only to be copied through unchanged (split and merge outputs).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from demokit.episode import EpisodeRecord
from demokit.errors import BadInput
from demokit.outpaths import shown

_JSON_TYPE = {dict: "an object", list: "a list", str: "a string", bool: "a boolean", type(None): "null"}


def _kind(v: Any) -> str:
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, int):
        return "an integer"
    if isinstance(v, float):
        return "a number with a fraction" if not float(v).is_integer() else "a float"
    return _JSON_TYPE.get(type(v), type(v).__name__)


def _bad(where: str, key: str, v: Any, want: str) -> BadInput:
    shown = repr(v) if len(repr(v)) <= 40 else repr(v)[:37] + "..."
    return BadInput(f"{where}: '{key}' is {_kind(v)} ({shown}), expected {want}")


def _int(where: str, key: str, v: Any, low: int = 0) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise _bad(where, key, v, "an integer")
    if v < low:
        raise BadInput(f"{where}: '{key}' is {v}, expected an integer >= {low}")
    return v


def _str(where: str, key: str, v: Any) -> str:
    if not isinstance(v, str):
        raise _bad(where, key, v, "a string")
    return v


def _seed(where: str, key: str, v: Any) -> int | list[int] | None:
    """A reset seed: an integer, a list of integers (one per sub-env of the GPU sim), or null."""
    if v is None:
        return None
    if isinstance(v, list):
        return [_int(where, f"{key}[{i}]", s) for i, s in enumerate(v)]
    return _int(where, key, v)


def _is_int(v: Any) -> bool:
    return type(v) is int and v >= 0


def _is_seed(v: Any) -> bool:
    return v is None or _is_int(v) or (type(v) is list and all(_is_int(s) for s in v))


def _record_is_typed(d: Any) -> bool:
    """The common case, cheaply: every field of its JSON type (``parse_record`` names what is not)."""
    if type(d) is not dict or not _is_int(d.get("episode_id")):
        return False
    rk = d.get("reset_kwargs")
    return (
        (rk is None or (type(rk) is dict and _is_seed(rk.get("seed"))))
        and ("elapsed_steps" not in d or _is_int(d["elapsed_steps"]))
        and ("control_mode" not in d or type(d["control_mode"]) is str)
        and ("episode_seed" not in d or _is_seed(d["episode_seed"]))
        and d.get("success") in (None, True, False)
        and type(d.get("success")) in (type(None), bool)
        and (d.get("origin") is None or type(d["origin"]) is dict)
    )


def parse_record(where: str, d: Any) -> EpisodeRecord:
    """One episode record of the ``.json``, each field of its JSON type, else BadInput naming it."""
    if _record_is_typed(d):
        return EpisodeRecord.from_json(d)
    if not isinstance(d, dict):
        raise BadInput(f"{where}: is {_kind(d)}, expected an object")
    if "episode_id" not in d:
        raise BadInput(f"{where}: has no 'episode_id'")
    eid = _int(where, "episode_id", d["episode_id"])
    where = f"{where} (episode {eid})"
    reset_kwargs = d.get("reset_kwargs")
    if reset_kwargs is not None and not isinstance(reset_kwargs, dict):
        raise _bad(where, "reset_kwargs", reset_kwargs, "an object")
    _seed(where, "reset_kwargs.seed", (reset_kwargs or {}).get("seed"))
    if "elapsed_steps" in d:
        _int(where, "elapsed_steps", d["elapsed_steps"])
    if "control_mode" in d:
        _str(where, "control_mode", d["control_mode"])
    if "episode_seed" in d:
        _seed(where, "episode_seed", d["episode_seed"])
    success = d.get("success")
    if success is not None and not isinstance(success, bool):
        raise _bad(where, "success", success, "true, false or null")
    raise _bad(where, "origin", d.get("origin"), "an object")


@dataclasses.dataclass(frozen=True)
class TrajectoryHeader:
    """What a trajectory ``.json`` says of its file and of each episode, typed."""

    json_path: Path
    env_id: str
    env_kwargs: dict[str, Any]
    max_episode_steps: int | None
    obs_mode: str
    control_mode: str  # env_kwargs' control mode, else the first record's
    sim_backend: str
    source_type: str | None
    records: tuple[EpisodeRecord, ...]


def parse_header(js: Path, data: Any) -> TrajectoryHeader:
    """The typed header of a loaded ``.json`` (BadInput naming the file, the record and the field)."""
    where = shown(js)
    if not isinstance(data, dict) or "env_info" not in data or "episodes" not in data:
        raise BadInput(f"{where}: not a ManiSkill trajectory .json (needs 'env_info' and 'episodes')")
    info = data["env_info"]
    if not isinstance(info, dict) or "env_id" not in info:
        raise BadInput(f"{where}: 'env_info' has no 'env_id'")
    env_id = _str(f"{where}: env_info", "env_id", info["env_id"])
    kwargs = info.get("env_kwargs", {})
    if not isinstance(kwargs, dict):
        raise _bad(f"{where}: env_info", "env_kwargs", kwargs, "an object")
    limit = info.get("max_episode_steps")
    if limit is not None:
        limit = _int(f"{where}: env_info", "max_episode_steps", limit, low=1)
    modes = {k: _str(f"{where}: env_kwargs", k, kwargs[k]) for k in ("obs_mode", "control_mode", "sim_backend")
             if kwargs.get(k) is not None}  # fmt: skip
    source_type = data.get("source_type")
    if source_type is not None:
        _str(where, "source_type", source_type)
    if not isinstance(data["episodes"], list):
        raise _bad(where, "episodes", data["episodes"], "a list")
    records = tuple(
        EpisodeRecord.from_json(d) if _record_is_typed(d) else parse_record(f"{where}: episode record {i}", d)
        for i, d in enumerate(data["episodes"])
    )
    control_mode = modes.get("control_mode") or (records[0].control_mode if records else "")
    return TrajectoryHeader(
        json_path=js,
        env_id=env_id,
        env_kwargs=kwargs,
        max_episode_steps=limit,
        obs_mode=modes.get("obs_mode", "none"),
        control_mode=control_mode,
        sim_backend=modes.get("sim_backend", "auto"),
        source_type=source_type,
        records=records,
    )
