"""The one check of a parsed TOML table's shape (a study config, demokit.toml): every key known, every value
of its kind and range, else one line naming the file, the table and the key (``BadInput``, exit 2). A typo
(``eval_episode = 10``) or a wrong kind (``seeds = "0"``) is refused, never run with a default in its place."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from demokit.errors import BadInput
from demokit.seeds import MAX_SEED

SAME_AS_TARGET = "target"  # a study's [grid] source_sizes = ["target"]: the source has the target's size

TEXT, FLAG, SHARE = "a string", "true or false", "a number from 0 to 1"
COUNT, COUNT0, SEED = (
    "a whole number of at least 1",
    "a whole number of at least 0",
    f"a seed (0 .. {MAX_SEED})",
)
TEXTS, COUNTS, SEEDS = (
    "a list of strings",
    "a list of whole numbers of at least 1",
    "a list of distinct seeds",
)
SOURCE_SIZES = f"a list of whole numbers of at least 1 or {SAME_AS_TARGET!r}"
COUNTS0 = "a list of whole numbers of at least 0"
PER_TASK = "a whole number of at least 0 or a table of them by task"
PATHS = "a list of paths (strings)"  # may be empty


def _whole(v: Any, least: int) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= least


def _texts(v: Any) -> bool:
    return isinstance(v, list) and len(v) > 0 and all(isinstance(x, str) for x in v)


_CHECKS: dict[str, Callable[[Any], bool]] = {
    TEXT: lambda v: isinstance(v, str),
    FLAG: lambda v: isinstance(v, bool),
    SHARE: lambda v: isinstance(v, int | float) and not isinstance(v, bool) and 0 <= v <= 1,
    COUNT: lambda v: _whole(v, 1),
    COUNT0: lambda v: _whole(v, 0),
    SEED: lambda v: _whole(v, 0) and v <= MAX_SEED,
    TEXTS: _texts,
    COUNTS: lambda v: isinstance(v, list) and len(v) > 0 and all(_whole(x, 1) for x in v),
    SEEDS: lambda v: (
        isinstance(v, list)
        and len(v) > 0
        and all(_whole(x, 0) and x <= MAX_SEED for x in v)
        and len(set(v)) == len(v)
    ),
    SOURCE_SIZES: lambda v: (
        isinstance(v, list) and len(v) > 0 and all(x == SAME_AS_TARGET or _whole(x, 1) for x in v)
    ),
    PATHS: lambda v: isinstance(v, list) and all(isinstance(x, str) for x in v),
    COUNTS0: lambda v: isinstance(v, list | tuple) and len(v) > 0 and all(_whole(x, 0) for x in v),
    PER_TASK: lambda v: _whole(v, 0) or (isinstance(v, dict) and all(_whole(x, 0) for x in v.values())),
}


def fits(kind: str, value: Any) -> bool:
    """Whether ``value`` is of ``kind`` (one of this module's kinds)."""
    return _CHECKS[kind](value)


Keys = dict[str, str] | str | None  # name: kind; or one kind every value has (any names); or None: any table


def check_table(table: Any, keys: Keys, where: str) -> None:
    """``table`` has only ``keys`` (name: kind), each of its kind, or BadInput: ``WHERE KEY: ...``. ``keys``
    a kind: any names, every value of that kind; None: any table (another module checks its keys)."""
    if not isinstance(table, dict):
        raise BadInput(f"{where}: expected a table")
    if keys is None:
        return
    if isinstance(keys, str):
        keys = dict.fromkeys(table, keys)
    unknown = sorted(set(table) - set(keys))
    if unknown:
        raise BadInput(f"{where} {', '.join(unknown)}: unknown key (known: {', '.join(keys)})")
    for key, kind in keys.items():
        if key in table and not fits(kind, table[key]):
            raise BadInput(f"{where} {key} = {table[key]!r}: expected {kind}")


def check_tables(
    data: dict[str, Any], tables: dict[str, Keys], where: str, arrays: dict[str, Keys] | None = None
) -> None:
    """Every top-level name of ``data`` one of ``tables`` (each checked: ``check_table``) or of ``arrays``
    (arrays of tables, ``[[name]]``, each entry checked), or BadInput naming ``where``."""
    arrays = arrays or {}
    unknown = sorted(set(data) - set(tables) - set(arrays))
    if unknown:
        known = ", ".join([*tables, *arrays])
        raise BadInput(f"{where}: [{'], ['.join(unknown)}]: unknown table (known: {known})")
    for name, keys in tables.items():
        if name in data:
            check_table(data[name], keys, f"{where}: [{name}]")
    for name, keys in arrays.items():
        entries = data.get(name, [])
        if not isinstance(entries, list):
            raise BadInput(f"{where}: {name}: expected [[{name}]] tables")
        for i, entry in enumerate(entries):
            check_table(entry, keys, f"{where}: [[{name}]] #{i + 1}")
