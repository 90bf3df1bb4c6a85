"""Validate a ManiSkill trajectory file: its header fits ManiSkill and its data (``demokit.consistency``),
the ``.json`` and ``.h5`` agree, and every episode passes the one schema check (``demokit.schema``: dtypes,
shapes, lengths, widths, NaN/Inf). Every reader opens files through here, so each command runs the same
file-level checks ``demokit validate`` runs."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from demokit import filecache
from demokit.consistency import consistency_problems
from demokit.episode import EpisodeRecord
from demokit.formats.maniskill.read import ManiSkillSource
from demokit.problem import Problem, raise_first
from demokit.schema import episode_problems

__all__ = ["Problem", "validate"]


def structural_problems(src: ManiSkillSource, check_env: bool = True) -> list[Problem]:
    """Problems found from the ``.json`` and the ``.h5`` metadata alone (no arrays read): the file's listing
    and every episode's schema (``demokit.schema``) from its dataset headers.

    A pair of files found sound is remembered until either changes (``demokit.filecache``); the env id and
    control mode are checked every time (they depend on the installed ManiSkill, not on the files).
    """
    probs = env_problems(src) if check_env else []
    return probs + _remembered_if_sound("schema-headers", src, lambda s: _file_problems(s, data=False))


def env_problems(src: ManiSkillSource) -> list[Problem]:
    """The header against ManiSkill and the data (``demokit.consistency``: env id, control mode of the env's
    robot, seeds, state names, action bounds): every command runs it."""
    return consistency_problems(src)


def _file_problems(src: ManiSkillSource, data: bool) -> list[Problem]:
    """The listing (``_listing``) and every episode's schema, from headers or (``data``) from the arrays."""
    probs = _listing(src, records=True)
    if any(p.episode_id is None for p in probs):
        return probs
    return probs + episode_check(src, src.records, data)


def episode_check(src: ManiSkillSource, records: Iterable[EpisodeRecord], data: bool) -> list[Problem]:
    """``schema.episode_problems`` of each record's episode, arrays read where ``data`` (for NaN/Inf)."""
    f = str(src.h5_path)
    probs: list[Problem] = []
    try:
        schema = src.schema
        for rec in records:
            tree = src.read_group(rec.episode_id, data)
            if tree is None:
                probs.append(
                    Problem(f, f"in the .json but the .h5 has no group traj_{rec.episode_id}", rec.episode_id)
                )
                continue
            probs += [Problem(f, m, rec.episode_id) for m in episode_problems(schema, rec, tree)]
    except (OSError, RuntimeError) as e:  # HDF5 errors on a damaged file
        probs.append(Problem(f, f"the .h5 cannot be read, truncated or corrupt ({e})"))
    return probs


def sound_episodes_check(src: ManiSkillSource, records: list[EpisodeRecord]) -> list[Problem]:
    """``episode_check`` with the arrays read, skipping episodes of this unchanged file found sound before
    (``demokit.filecache``: the ids checked sound are remembered with the file's identity)."""

    paths: list[Path | str] = [src.h5_path, src.json_path]
    before = filecache.identities(paths)
    known = set(filecache.lookup("sound-episodes", paths) or []) if before is not None else set()
    todo = [r for r in records if r.episode_id not in known]
    probs = episode_check(src, todo, data=True)
    if not probs and todo and before is not None:
        ids = sorted(known | {r.episode_id for r in todo})
        filecache.remember("sound-episodes", paths, ids, before)
    return probs


def _listing(src: ManiSkillSource, records: bool) -> list[Problem]:
    """Unique ids in the ``.json``, each with a group in the ``.h5`` and no ``.h5`` group the ``.json`` lacks
    (with ``records``, ``episode_check`` names the missing groups instead)."""
    f = str(src.h5_path)
    probs: list[Problem] = []
    ids = src.ids
    if len(set(ids)) != len(ids):
        probs.append(Problem(f, "the .json lists an episode id more than once"))
    try:
        groups = {k for k in src.h5.keys() if k.startswith("traj_")}
    except (OSError, KeyError, RuntimeError) as e:
        return [Problem(f, f"the .h5 cannot be read, truncated or corrupt ({e})")]
    names = {src.group_name(i) for i in ids}
    for g in sorted(groups - names, key=_group_order):
        probs.append(Problem(f, f"group {g} is in the .h5 but not in the .json"))
    for rec in [] if records else src.records:
        name = src.group_name(rec.episode_id)
        if name not in groups:
            probs.append(Problem(f, f"in the .json but the .h5 has no group {name}", rec.episode_id))
    return probs


def agreement_problems(src: ManiSkillSource) -> list[Problem]:
    """Whether the ``.json`` and the ``.h5`` list the same episodes with the same number of actions.

    Reads only the ``.h5``'s group names and ``actions`` shapes (fast: readers that stream episodes call it
    on open, and check each episode they read with the full schema check). A pair of files that agreed is
    remembered until either changes (``demokit.filecache``).
    """
    return _remembered_if_sound("agreement-problems", src, _agreement_problems)


def _remembered_if_sound(kind: str, src: ManiSkillSource, check) -> list[Problem]:
    """``check(src)``, skipped for a ``.h5``/``.json`` pair that passed it unchanged before (an empty list
    is remembered; problems never are)."""

    return filecache.cached(kind, [src.h5_path, src.json_path], lambda: check(src), keep=lambda p: not p)


def listing_problems(src: ManiSkillSource) -> list[Problem]:
    """Whether the ``.json`` and the ``.h5`` list the same episodes (unique ids, one group each).

    Reads only the ``.h5``'s root group names (about 1 ms for 1,000 episodes); readers that copy episodes
    check each one they copy (``formats.maniskill.episode_copy.check_selected``).
    """
    return _listing(src, records=False)


def _agreement_problems(src: ManiSkillSource) -> list[Problem]:
    probs = _listing(src, records=False)
    if probs:
        return probs
    try:
        return length_problems(src, src.records)
    except (OSError, KeyError, RuntimeError) as e:
        return [Problem(str(src.h5_path), f"the .h5 cannot be read, truncated or corrupt ({e})")]


def length_problems(
    src: ManiSkillSource, records: Iterable[EpisodeRecord], counts: dict[int, int | None] | None = None
) -> list[Problem]:
    """Each record's episode has an ``actions`` dataset with as many actions as the record says.

    ``counts`` are ``src.action_counts`` already read for these records (read here when not given).
    """
    records = list(records)
    if counts is None:
        counts = src.action_counts(r.episode_id for r in records)
    f = str(src.h5_path)
    probs: list[Problem] = []
    for rec in records:
        t = counts[rec.episode_id]
        if t is None:
            probs.append(Problem(f, "no 'actions' dataset", rec.episode_id))
        elif rec.elapsed_steps != t:
            msg = f"the .json says {rec.elapsed_steps} steps, the .h5 has {t} actions"
            probs.append(Problem(f, msg, rec.episode_id))
    return probs


def _group_order(name: str) -> int:
    tail = name.split("_")[1]
    return int(tail) if tail.isdigit() else -1


def data_problems(src: ManiSkillSource) -> list[Problem]:
    """Every episode's schema check with its arrays read (NaN/Inf included); remembered while sound."""
    return _remembered_if_sound("schema-data", src, lambda s: _file_problems(s, data=True))


def validate(path: Path | str, check_data: bool = True) -> list[Problem]:
    """Everything ``demokit validate`` reports: the env, the listing, every episode's schema check."""
    with ManiSkillSource(path) as src:
        probs = env_problems(src)
        return probs + (data_problems(src) if check_data else structural_problems(src, check_env=False))


def open_validated(path: Path | str) -> ManiSkillSource:
    """``open_checked`` plus every episode's schema check with its arrays read (remembered while sound)."""
    src = open_checked(path)
    _raise_first(src, data_problems(src))
    return src


def open_checked(path: Path | str, check_env: bool = True) -> ManiSkillSource:
    """Open a trajectory file, raising BadInput with the first structural problem."""
    src = ManiSkillSource(path)
    _raise_first(src, structural_problems(src, check_env=check_env))
    return src


def open_consistent(path: Path | str) -> ManiSkillSource:
    """Open a trajectory file whose ``.json`` and ``.h5`` agree (``agreement_problems``), else BadInput."""
    src = ManiSkillSource(path)
    _raise_first(src, env_problems(src) or agreement_problems(src))
    return src


def open_listed(path: Path | str) -> ManiSkillSource:
    """Open a trajectory file whose ``.json`` and ``.h5`` list the same episodes (``listing_problems``) and
    whose header passes ``env_problems``."""
    src = ManiSkillSource(path)
    _raise_first(src, listing_problems(src) or env_problems(src))
    return src


def _raise_first(src: ManiSkillSource, probs: list[Problem]) -> None:
    if probs:
        src.close()
        raise_first(probs)
