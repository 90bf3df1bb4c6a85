"""Layout: named fields of a task's state observation, and the union layout that pads tasks to one shape.

A task's fields come from the env's ``state_dict`` observation (never from hand-written tables): ManiSkill's
flat ``state`` observation is that dict flattened in order. ``agent/*`` fields are proprioception
(``observation.state``); everything else is task state (``observation.environment_state``).

Union alignments over several tasks:
- ``fields`` (default): each field has one place; a field two tasks share sits at the same indices for both;
  a field a task lacks is zero for it.
- ``tail``: each task's own vector followed by zeros (the reference work's zero-padding of PushCube's 35-d
  state to PickCube's 42-d).

This is the only place padding is decided. Padded dimensions are named ``pad``.

The reference work is the research demokit started from: a study of PickCube-v1 -> PushCube-v1 transfer with
Diffusion Policy (Chi et al., RSS 2023, arXiv:2303.04137) on ManiSkill3 tasks (Tao et al., arXiv:2410.00425).
The repository names no publication of it, so none is cited (README, "The reference work").
"""

from __future__ import annotations

import dataclasses
import json
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from demokit.envfacts import env_facts
from demokit.errors import BadInput

STATE = "observation.state"
ENV_STATE = "observation.environment_state"
GROUPS = (STATE, ENV_STATE)
ALIGNMENTS = ("fields", "tail")
PAD = "pad"


def group_of(field_name: str) -> str:
    return STATE if field_name.startswith("agent/") else ENV_STATE


@dataclasses.dataclass(frozen=True)
class Field:
    name: str  # e.g. "agent/qpos", "extra/goal_pos"
    size: int

    @property
    def group(self) -> str:
        return group_of(self.name)

    def dim_names(self) -> list[str]:
        return [f"{self.name}.{i}" for i in range(self.size)]


@dataclasses.dataclass(frozen=True)
class TaskFields:
    """One task's fields in the order of its flat ``state`` observation."""

    env_id: str
    fields: tuple[Field, ...]

    @property
    def size(self) -> int:
        return sum(f.size for f in self.fields)

    def offsets(self) -> dict[str, tuple[int, int]]:
        out, start = {}, 0
        for f in self.fields:
            out[f.name] = (start, start + f.size)
            start += f.size
        return out

    def group_size(self, group: str) -> int:
        return sum(f.size for f in self.fields if f.group == group)


@dataclasses.dataclass(frozen=True)
class Placement:
    """Where one field of one task goes: flat source slice -> destination group slice."""

    field: str
    src: tuple[int, int]
    group: str
    dst: tuple[int, int]


@dataclasses.dataclass
class Layout:
    """How each task's flat state maps into ``observation.state`` and ``observation.environment_state``."""

    tasks: dict[str, TaskFields]
    align: str = "fields"
    placements: dict[str, list[Placement]] = dataclasses.field(default_factory=dict)
    sizes: dict[str, int] = dataclasses.field(default_factory=dict)
    action_dims: dict[str, int] = dataclasses.field(default_factory=dict)

    # --- construction ---------------------------------------------------------------------
    @classmethod
    def build(
        cls, tasks: list[TaskFields], align: str = "fields", action_dims: dict[str, int] | None = None
    ) -> Layout:
        if align not in ALIGNMENTS:
            raise BadInput(f"unknown alignment {align!r}: choose one of {', '.join(ALIGNMENTS)}")
        if not tasks:
            raise BadInput("a layout needs at least one task")
        layout = cls(tasks={t.env_id: t for t in tasks}, align=align, action_dims=dict(action_dims or {}))
        if align == "fields":
            layout._place_by_field()
        else:
            layout._place_tail()
        return layout

    def _place_by_field(self) -> None:
        slots: dict[str, dict[str, tuple[int, int]]] = {g: {} for g in GROUPS}
        ends = dict.fromkeys(GROUPS, 0)
        for t in self.tasks.values():
            for f in t.fields:
                slot = slots[f.group].get(f.name)
                if slot is None:
                    slots[f.group][f.name] = (ends[f.group], ends[f.group] + f.size)
                    ends[f.group] += f.size
                elif slot[1] - slot[0] != f.size:
                    raise BadInput(
                        f"field {f.name} has size {f.size} in {t.env_id} but {slot[1] - slot[0]} elsewhere: "
                        "use `align` tail"
                    )
        self.sizes = ends
        for t in self.tasks.values():
            off = t.offsets()
            self.placements[t.env_id] = [
                Placement(f.name, off[f.name], f.group, slots[f.group][f.name]) for f in t.fields
            ]

    def _place_tail(self) -> None:
        self.sizes = {g: max(t.group_size(g) for t in self.tasks.values()) for g in GROUPS}
        for t in self.tasks.values():
            off, ends, places = t.offsets(), dict.fromkeys(GROUPS, 0), []
            for f in t.fields:
                places.append(
                    Placement(f.name, off[f.name], f.group, (ends[f.group], ends[f.group] + f.size))
                )
                ends[f.group] += f.size
            self.placements[t.env_id] = places

    # --- use ------------------------------------------------------------------------------
    @property
    def env_ids(self) -> list[str]:
        return list(self.tasks)

    @property
    def action_dim(self) -> int | None:
        return max(self.action_dims.values()) if self.action_dims else None

    def _task(self, env_id: str) -> list[Placement]:
        if env_id not in self.placements:
            raise BadInput(f"layout covers {', '.join(self.env_ids)}, not {env_id}")
        return self.placements[env_id]

    def pack(self, env_id: str, flat_state: np.ndarray) -> dict[str, np.ndarray]:
        """(T, D_task) flat ManiSkill state -> {group: (T, size)} padded arrays (float32, pads exactly 0)."""
        flat_state = np.asarray(flat_state)
        expected = self.tasks[env_id].size if env_id in self.tasks else None
        if flat_state.shape[-1] != expected:
            raise BadInput(f"{env_id}: state has {flat_state.shape[-1]} dims, its layout expects {expected}")
        lead = flat_state.shape[:-1]
        out = {g: np.zeros((*lead, self.sizes[g]), dtype=np.float32) for g in GROUPS}
        for p in self._task(env_id):
            out[p.group][..., p.dst[0] : p.dst[1]] = flat_state[..., p.src[0] : p.src[1]]
        return out

    def pack_vector(self, env_id: str, flat_state: np.ndarray) -> np.ndarray:
        """One padded vector: ``observation.state`` then ``observation.environment_state`` (zarr ``state``)."""
        g = self.pack(env_id, flat_state)
        return np.concatenate([g[STATE], g[ENV_STATE]], axis=-1)

    def unpack(self, env_id: str, groups: dict[str, np.ndarray]) -> np.ndarray:
        """Inverse of ``pack``: the task's own flat state from padded groups."""
        places = self._task(env_id)
        lead = groups[STATE].shape[:-1]
        flat = np.zeros((*lead, self.tasks[env_id].size), dtype=np.float32)
        for p in places:
            flat[..., p.src[0] : p.src[1]] = groups[p.group][..., p.dst[0] : p.dst[1]]
        return flat

    def pad_action(self, actions: np.ndarray) -> np.ndarray:
        """Actions zero-padded at the end to the union action size (unchanged when sizes agree)."""
        a = np.asarray(actions, dtype=np.float32)
        want = self.action_dim or a.shape[-1]
        if a.shape[-1] == want:
            return a
        out = np.zeros((*a.shape[:-1], want), dtype=np.float32)
        out[..., : a.shape[-1]] = a
        return out

    def field_slice(self, env_id: str, field_name: str) -> tuple[str, slice]:
        for p in self._task(env_id):
            if p.field == field_name:
                return p.group, slice(*p.dst)
        raise KeyError(f"{env_id} has no field {field_name}")

    def task_dim_names(self, env_id: str, group: str) -> list[str]:
        """Per-dimension names of one group as one task fills it (``pad`` where it is zero-filled)."""
        names = [PAD] * self.sizes[group]
        for p in self._task(env_id):
            if p.group == group:
                names[p.dst[0] : p.dst[1]] = Field(p.field, p.dst[1] - p.dst[0]).dim_names()
        return names

    def dim_names(self, group: str) -> list[str]:
        """Union per-dimension names; a dimension filled differently by tasks (tail) joins names with '|'."""
        per_task = [self.task_dim_names(e, group) for e in self.env_ids]
        out = []
        for i in range(self.sizes[group]):
            filled = list(dict.fromkeys(n[i] for n in per_task if n[i] != PAD))
            out.append("|".join(filled) if filled else PAD)
        return out

    def padded_dims(self, env_id: str, group: str) -> list[int]:
        return [i for i, n in enumerate(self.task_dim_names(env_id, group)) if n == PAD]

    def subset(self, env_ids: list[str]) -> Layout:
        return Layout.build([self.tasks[e] for e in env_ids], self.align, self.action_dims)

    # --- serialization ----------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "align": self.align,
            "tasks": {e: [[f.name, f.size] for f in t.fields] for e, t in self.tasks.items()},
            "action_dims": self.action_dims,
            "sizes": self.sizes,
            "names": {g: self.dim_names(g) for g in GROUPS},
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Layout:
        tasks = [TaskFields(e, tuple(Field(n, int(s)) for n, s in fs)) for e, fs in d["tasks"].items()]
        return cls.build(
            tasks, d.get("align", "fields"), {k: int(v) for k, v in d.get("action_dims", {}).items()}
        )

    def write(self, path: Path | str) -> Path:
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=2) + "\n")
        return path

    @classmethod
    def read(cls, path: Path | str) -> Layout:
        try:
            return cls.from_dict(json.loads(Path(path).read_text()))
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise BadInput(f"{path}: not a readable layout file ({e})") from e

    def table(self) -> list[tuple[str, str, str, str]]:
        """Rows (group, index range, union name, which tasks fill it) for printing."""
        rows = []
        for g in GROUPS:
            for e in self.env_ids:
                for p in self._task(e):
                    if p.group == g:
                        rows.append((g, f"{p.dst[0]}:{p.dst[1]}", p.field, e))
        merged: dict[tuple[str, str, str], list[str]] = {}
        for g, r, n, e in rows:
            merged.setdefault((g, r, n), []).append(e)
        return [(g, r, n, ", ".join(es)) for (g, r, n), es in merged.items()]


# --- a task's fields, from the simulator ------------------------------------------------------
@lru_cache(maxsize=32)
def task_fields(env_id: str) -> TaskFields:
    """A task's state fields, derived from its ``state_dict`` observation (see demokit.envfacts)."""
    facts = env_facts(env_id)
    return TaskFields(env_id, tuple(Field(n, s) for n, s in facts.state_fields))


def layout_for(
    env_ids: list[str],
    align: str = "fields",
    action_dims: dict[str, int] | None = None,
    own: dict[str, TaskFields] | None = None,
) -> Layout:
    """The (union) layout of one or more tasks; ``own`` gives the fields a task's files hold (a camera
    file's subset), the others are the env's whole ``state_dict``."""
    own = own or {}
    return Layout.build(
        [own.get(e) or task_fields(e) for e in dict.fromkeys(env_ids)], align, action_dims
    )
