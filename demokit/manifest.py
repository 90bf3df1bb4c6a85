"""Manifests: one small schema for every artifact demokit writes, as JSON next to the data.

A manifest records what went in (paths with SHA-256), the parameters and seeds, the versions of the stack,
the exact command, the parent manifests (embedded, so a card can be rendered from one file) and results.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import platform
import shlex
import sys
from collections.abc import Sequence
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

from demokit.errors import BadInput
from demokit.hashing import sha256_path
from demokit.manifest_types.base import MANIFEST_SCHEMA, TypedManifest
from demokit.manifest_types.chain import KINDS
from demokit.names import MANIFEST_FILE

_VERSIONED = (
    "demokit",
    "mani-skill",
    "sapien",
    "lerobot",
    "torch",
    "numpy",
    "h5py",
    "zarr",
    "rerun-sdk",
    "stable-baselines3",
)


def stack_versions() -> dict[str, str]:
    """Versions of Python and the packages demokit's outputs depend on (read without importing them)."""
    return dict(_stack_versions())


@functools.cache
def _stack_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in _VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def command_text(argv: Sequence[str]) -> str:
    """A command line as a user would retype it, from its arguments after the program. The program is always
    ``demokit``: the path it was started from (a console script, ``python -m``, a script calling the
    library) is the machine's, and a shortened form of it would still name the checkout's folders."""
    return shlex.join(["demokit", *argv])


def process_command() -> str:
    """This process's own arguments as a command line (``command_text``): what a job records when its caller
    gave it no ``command`` (a script calling the library). The CLI passes each command's own line."""
    return command_text(sys.argv[1:])


def timestamp() -> str:
    """Now, as every timestamp demokit writes it (ISO 8601, UTC, seconds); ``SOURCE_DATE_EPOCH`` (the
    reproducible-builds convention: seconds since 1970) stands for now where it is set, so two runs of a
    command write the same bytes."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch is None or epoch == "":
        return datetime.now(UTC).isoformat(timespec="seconds")
    if not epoch.strip().isdigit():
        raise BadInput(
            f"SOURCE_DATE_EPOCH {epoch!r}: expected a whole number of seconds since 1970-01-01 UTC"
        )
    try:
        return datetime.fromtimestamp(int(epoch), UTC).isoformat(timespec="seconds")
    except (OverflowError, ValueError, OSError):
        raise BadInput(f"SOURCE_DATE_EPOCH {epoch!r}: out of range") from None


def file_entry(path: Path | str, role: str = "input") -> dict[str, str]:
    """A path (normalized: no ``..``) with its SHA-256 and role."""
    path = Path(os.path.normpath(path))
    return {"path": str(path), "sha256": sha256_path(path), "role": role}


@dataclasses.dataclass
class Manifest:
    """What made one artifact. ``kind`` is one of ``manifest_types.KINDS``; ``Manifest.of`` wraps a typed
    manifest."""

    kind: str
    parameters: dict[str, Any] = dataclasses.field(default_factory=dict)
    inputs: list[dict[str, str]] = dataclasses.field(default_factory=list)
    outputs: list[dict[str, str]] = dataclasses.field(default_factory=list)
    seeds: dict[str, Any] = dataclasses.field(default_factory=dict)
    results: dict[str, Any] = dataclasses.field(default_factory=dict)
    parents: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    command: str = dataclasses.field(default_factory=process_command)
    versions: dict[str, str] = dataclasses.field(default_factory=stack_versions)
    created_at: str = dataclasses.field(default_factory=lambda: timestamp())
    schema: int = MANIFEST_SCHEMA
    paths: str = ""  # what the paths in the file are relative to (demokit.portable); "" in older manifests

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown manifest kind {self.kind!r}")

    @classmethod
    def of(cls, body: TypedManifest, **envelope: Any) -> Manifest:
        """The envelope of a typed manifest (``envelope``: inputs, parents, outputs, versions, command ...)."""
        return cls(kind=body.KIND, **body.sections(), **envelope)

    def add_input(self, path: Path | str, role: str = "input") -> None:
        self.inputs.append(file_entry(path, role))

    def add_parent(self, manifest: Manifest | None) -> None:
        if manifest is not None:
            self.parents.append(manifest.to_dict())

    def to_dict(self) -> dict[str, Any]:
        # A copy of the containers (leaves are JSON scalars): like dataclasses.asdict, ~10x faster on the big
        # manifests (merges, replays) that are embedded as parents.
        return {f.name: _copy_containers(getattr(self, f.name)) for f in dataclasses.fields(self)}

    def as_parent(self) -> dict[str, Any]:
        """The fields as a dict that shares this manifest's containers, to embed a manifest just read from
        its file as a parent without copying it (a 1,000-episode merge manifest: ~10 ms less per embed).
        Neither side may be mutated afterwards; ``add_parent`` copies."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Manifest:
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in names})

    @classmethod
    def read(cls, path: Path | str) -> Manifest:
        path = Path(path)
        try:
            return cls.from_dict(json.loads(path.read_text()))
        except (OSError, json.JSONDecodeError, TypeError, ValueError) as e:
            raise BadInput(f"{path}: not a readable demokit manifest ({e})") from e

    def ancestors(self) -> list[Manifest]:
        """This manifest's parents, grandparents, ... depth first."""
        found: list[Manifest] = []
        for p in self.parents:
            m = Manifest.from_dict(p)
            found.append(m)
            found.extend(m.ancestors())
        return found

    def find(self, kind: str) -> Manifest | None:
        """The nearest manifest of ``kind``: this one or an ancestor."""
        if self.kind == kind:
            return self
        return next((m for m in self.ancestors() if m.kind == kind), None)


_LEAVES = (str, int, float, bool, type(None))


def _copy_containers(x: Any) -> Any:
    if type(x) in _LEAVES:
        return x
    if isinstance(x, dict):
        return {k: _copy_containers(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return type(x)(_copy_containers(v) for v in x)
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return dataclasses.asdict(x)
    return x


def dumps_readable(obj: Any, depth: int = 3, _indent: str = "") -> str:
    """JSON indented for its first ``depth`` levels, deeper values (and lists of scalars) on one line each.

    Manifests embed their parents' manifests, with id lists and logs; fully indented they were 4x larger and
    took Python's pure-Python indenting encoder 0.1 s per 1,000-episode split. Values below ``depth`` go
    through the C encoder.
    """
    flat = isinstance(obj, list | tuple) and all(type(v) in _LEAVES for v in obj)  # ids, seeds: one line
    empty = isinstance(obj, dict | list | tuple) and not obj
    if depth == 0 or not isinstance(obj, dict | list | tuple) or empty or flat:
        return json.dumps(obj, default=json_default)
    inner = _indent + "  "
    if isinstance(obj, dict):
        items = [
            f"{inner}{json.dumps(str(k))}: {dumps_readable(v, depth - 1, inner)}" for k, v in obj.items()
        ]
        return "{\n" + ",\n".join(items) + "\n" + _indent + "}"
    items = [inner + dumps_readable(v, depth - 1, inner) for v in obj]
    return "[\n" + ",\n".join(items) + "\n" + _indent + "]"


def json_default(obj: Any) -> Any:
    try:
        import numpy as np

        if isinstance(obj, np.integer):
            return int(obj)
        if isinstance(obj, np.floating):
            return float(obj)
        if isinstance(obj, np.ndarray):
            return obj.tolist()
    except ImportError:  # pragma: no cover
        pass
    if isinstance(obj, Path):
        return str(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def manifest_beside(data_path: Path | str) -> Manifest | None:
    """The manifest written next to a dataset (``manifest.json`` in its folder), if any."""
    p = Path(data_path)
    folder = p if p.is_dir() else p.parent
    m = folder / MANIFEST_FILE
    return Manifest.read(m) if m.is_file() else None
