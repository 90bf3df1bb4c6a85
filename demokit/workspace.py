"""The workspace: ``demokit.toml`` and its defaults (the folder tree's names are in ``demokit.names``);
``demokit.workspace_init`` creates one."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path
from typing import Any

import tomli_w

from demokit.errors import BadInput
from demokit.names import SUBDIRS, WORKSPACE_FILE
from demokit.table_check import COUNT, PATHS, TEXT, TEXTS, Keys, check_tables

# demokit.toml's tables and their keys' kinds (demokit.table_check)
WORKSPACE_TABLES: dict[str, Keys] = {
    "workspace": {"version": COUNT},
    "tasks": {"envs": TEXTS},
    "sources": PATHS,  # env id -> its recorded demo files
    "layout": {"pad_to": TEXTS, "align": TEXT},
    "defaults": None,  # WorkspaceDefaults.parse checks it
}


@dataclasses.dataclass(frozen=True)
class WorkspaceDefaults:
    """The ``[defaults]`` of ``demokit.toml``, typed and checked once when the workspace is loaded."""

    control_mode: str = "pd_ee_delta_pos"
    obs_mode: str = "state"
    align: str = "fields"
    sizes: tuple[int, ...] = (25, 50, 100)
    split_seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    formats: tuple[str, ...] = ("lerobot", "zarr")
    workers: int = 2
    executor: str = "local"  # or "ray": generate, replay and export run their workers on Ray (demokit.execution)
    pipeline: dict[str, Any] = dataclasses.field(default_factory=dict)  # the main job's (demokit.pipeline.settings)

    @classmethod
    def parse(cls, data: Any, where: Path) -> WorkspaceDefaults:
        """The defaults a ``[defaults]`` table gives, the others as above (BadInput naming ``where``)."""
        if not isinstance(data, dict):
            raise BadInput(f"{where}: [defaults] must be a table")
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(fields))
        if unknown:
            raise BadInput(f"{where}: [defaults] {', '.join(unknown)}: unknown (known: {', '.join(fields)})")
        return cls(**{k: _typed_default(k, v, fields[k].type, where) for k, v in data.items()})

    def to_dict(self) -> dict[str, Any]:
        """As ``demokit.toml`` holds it (lists for the tuples; ``pipeline`` only where it says something)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out.update({k: list(v) for k, v in out.items() if isinstance(v, tuple)})
        if not self.pipeline:
            del out["pipeline"]
        return out


def _typed_default(key: str, value: Any, kind: str, where: Path) -> Any:
    """``value`` as the field's type (``kind``, its annotation as text), or BadInput naming the key."""
    wanted = {"str": (str, "a string", "strings"), "int": (int, "a whole number", "whole numbers")}
    if kind.startswith("tuple["):
        item_type, _, nouns = wanted[kind[6:].split(",")[0]]
        if isinstance(value, list) and all(isinstance(v, item_type) and not isinstance(v, bool) for v in value):
            return tuple(value)
        raise BadInput(f"{where}: [defaults] {key} = {value!r}: expected a list of {nouns}")
    if kind.startswith("dict["):
        if isinstance(value, dict):
            return dict(value)
        raise BadInput(f"{where}: [defaults] {key}: expected a table")
    item_type, noun, _ = wanted[kind]
    if isinstance(value, item_type) and not isinstance(value, bool):
        return value
    raise BadInput(f"{where}: [defaults] {key} = {value!r}: expected {noun}")


@dataclasses.dataclass
class Workspace:
    root: Path
    tasks: list[str]
    sources: dict[str, list[str]]
    layout: dict[str, Any]
    defaults: WorkspaceDefaults = dataclasses.field(default_factory=WorkspaceDefaults)

    def dir(self, name: str) -> Path:
        if name not in SUBDIRS:
            raise ValueError(name)
        return self.root / name

    def pad_to(self) -> list[str]:
        """The tasks every export is padded to (``[layout] pad_to``, else the workspace's tasks)."""
        return list(self.layout.get("pad_to", self.tasks))

    def align(self) -> str:
        """How exports line fields up (``[layout] align``, else the default's)."""
        return str(self.layout.get("align", self.defaults.align))

    def resolve(self, path: str | Path) -> Path:
        p = Path(path)
        return p if p.is_absolute() else (self.root / p).resolve()

    def demo_dir(self, env_id: str, name: str) -> Path:
        return self.dir("demos") / env_id / name

    def split_root(self, env_id: str, name: str) -> Path:
        return self.dir("splits") / env_id / name

    def export_dir(self, fmt: str, env_id: str, split: str) -> Path:
        return self.dir("exports") / fmt / env_id / split

    def card_path(self, dataset: str) -> Path:
        return self.dir("data_cards") / f"{dataset}.md"

    def recording_path(self, dataset: str) -> Path:
        return self.dir("audits") / f"{dataset}.rrd"

    def audit_path(self, dataset: str) -> Path:
        return self.dir("audits") / f"{dataset}.json"

    def to_toml(self) -> dict[str, Any]:
        return {
            "workspace": {"version": 1},
            "tasks": {"envs": self.tasks},
            "sources": self.sources,
            "layout": self.layout,
            "defaults": self.defaults.to_dict(),
        }

    def save(self) -> None:
        (self.root / WORKSPACE_FILE).write_bytes(tomli_w.dumps(self.to_toml()).encode())


def find_workspace(start: Path | str | None = None) -> Workspace | None:
    """The workspace containing ``start`` (default: the current directory), or None.

    Only the resolve layer (``demokit.resolve``) and the commands call it: below them, jobs ask
    ``enclosing_workspace`` of the paths they are given, never of the working folder."""
    return enclosing_workspace(start or working_dir())


def enclosing_workspace(path: Path | str) -> Workspace | None:
    """The workspace whose folder tree holds ``path`` (the nearest ``demokit.toml`` at or above it), or None.

    A fact of where an output lives (its manifest's paths are written relative to that workspace, its card
    goes to that workspace's ``data_cards/``); the working folder plays no part unless ``path`` is relative."""
    here = Path(path).resolve()
    for d in (here, *here.parents):
        f = d / WORKSPACE_FILE
        if f.is_file():
            return load_workspace(d)
    return None


def working_dir() -> Path:
    """The folder the command runs in: the relative paths typed on its command line are relative to it
    (``demokit.portable`` re-bases them in the command line a manifest records)."""
    return Path.cwd()


def load_workspace(root: Path | str) -> Workspace:
    root = Path(root).resolve()
    f = root / WORKSPACE_FILE
    try:
        data = tomllib.loads(f.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise BadInput(f"{f}: not a readable workspace file ({e})") from e
    check_tables(data, WORKSPACE_TABLES, str(f))
    return Workspace(
        root=root,
        tasks=list(data.get("tasks", {}).get("envs", [])),
        sources={k: list(v) for k, v in data.get("sources", {}).items()},
        layout=dict(data.get("layout", {})),
        defaults=WorkspaceDefaults.parse(data.get("defaults", {}), f),
    )


def require_workspace() -> Workspace:
    ws = find_workspace()
    if ws is None:
        raise BadInput(f"no {WORKSPACE_FILE} here or above: give explicit paths, or run `demokit init` first")
    return ws
