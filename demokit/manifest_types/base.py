"""The common part of every typed manifest: fields mapped to the envelope's sections, and seed helpers."""

from __future__ import annotations

import copy
import dataclasses
import functools
from collections.abc import Iterator
from typing import Any, ClassVar, Protocol, TypeVar

from demokit.errors import BadInput

MANIFEST_SCHEMA = 2  # 2: written from the typed manifests; 1 loads the same way
Rows = list[dict[str, Any]]
T = TypeVar("T", bound="TypedManifest")


class Envelope(Protocol):
    """What a typed view reads of its envelope (``demokit.manifest.Manifest``)."""

    kind: str
    schema: int
    parameters: dict[str, Any]
    seeds: dict[str, Any]
    results: dict[str, Any]

    def ancestors(self) -> list[Any]: ...


def _field(section: str, default: Any = None, key: str | None = None, omit_none: bool = False) -> Any:
    meta = {"section": section, "key": key, "omit_none": omit_none}
    if isinstance(default, list | dict):
        return dataclasses.field(default_factory=lambda: copy.deepcopy(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


# a field of the parameters, seeds or results section:
# in_parameters(default, key=JSON key, omit_none=not written if None)
in_parameters = functools.partial(_field, "parameters")
in_seeds = functools.partial(_field, "seeds")
in_results = functools.partial(_field, "results")


def ints(obj: Any) -> Iterator[int]:
    """The integers in a seed value (an int, or a list of ints as ManiSkill allows); bools are not seeds."""
    if isinstance(obj, bool):
        return
    if isinstance(obj, int):
        yield obj
    elif isinstance(obj, list | tuple):
        for v in obj:
            yield from ints(v)


def row_seeds(rows: Any) -> Iterator[int]:
    """``episode_seed`` of each row, and of the origins it came from (a merge keeps the whole chain)."""
    for row in rows if isinstance(rows, list) else []:
        while isinstance(row, dict):
            yield from ints(row.get("episode_seed"))
            row = row.get("origin")


def table_env_ids(rows: Rows) -> list[str]:
    """The tasks of an episode table, in first-seen order."""
    rows = rows if isinstance(rows, list) else []
    return list(dict.fromkeys(str(r["env_id"]) for r in rows if isinstance(r, dict) and r.get("env_id")))


@dataclasses.dataclass(kw_only=True)
class TypedManifest:
    """The common part: how fields map to the sections of the envelope and back."""

    KIND: ClassVar[str] = ""

    def sections(self) -> dict[str, dict[str, Any]]:
        """``parameters``, ``seeds`` and ``results`` as the JSON file holds them."""
        out: dict[str, dict[str, Any]] = {"parameters": {}, "seeds": {}, "results": {}}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.metadata["omit_none"] and value is None:
                continue
            out[f.metadata["section"]][f.metadata["key"] or f.name] = value
        return out

    @classmethod
    def from_manifest(cls: type[T], m: Envelope) -> T:
        """The typed view of an envelope of this kind (any schema up to ours; missing keys: defaults)."""
        if int(m.schema or 1) > MANIFEST_SCHEMA:
            raise BadInput(f"{m.kind} manifest schema {m.schema}: written by a newer demokit")
        where = {"parameters": m.parameters, "seeds": m.seeds, "results": m.results}
        values = {}
        for f in dataclasses.fields(cls):
            section = where[f.metadata["section"]]
            key = f.metadata["key"] or f.name
            if isinstance(section, dict) and key in section:
                values[f.name] = section[key]
        return cls(**values)

    def reserved_seeds(self) -> set[int]:
        """Seeds this step used that evaluation must not reuse."""
        return set()
