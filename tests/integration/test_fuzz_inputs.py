"""Fuzz: corrupted variants of small inputs, every dataset command on each.

Each variant is one function that corrupts a copy of a five-episode input (a ManiSkill file with state
observations, or a zarr or LeRobot export of it); ``@variant`` registers it, so a new kind of damage is one
more function. For every (variant, command) pair: exit 2, exactly one stderr line naming the input, no
traceback, nothing at ``--out`` (nor a temporary sibling of it), and the input's bytes unchanged.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest
from stand_in_data import edit_json as _edit_json
from stand_in_data import state_obs_file

BAD = 2  # the damaged episode (episode 0 stays sound: it is the file's reference)
TRAJ: dict[str, Callable[[Path], None]] = {}  # damage to a ManiSkill .h5/.json pair
EXPORT: dict[str, tuple[str, Callable[[Path], None]]] = {}  # damage to an export folder: (format, edit)


def variant(name: str, fmt: str = "maniskill"):
    def register(fn):
        if fmt == "maniskill":
            TRAJ[name] = fn
        else:
            EXPORT[name] = (fmt, fn)
        return fn

    return register


# --- the inputs ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    """A sound 5-episode PushCube file with flat state observations (obs_mode state) and its two exports."""
    from demokit.export.run import export_dataset

    root = tmp_path_factory.mktemp("fuzz")
    h5 = state_obs_file(root / "traj" / "trajectory.h5")
    out = {"maniskill": h5}
    for fmt in ("zarr", "lerobot"):
        export_dataset([h5], fmt, root / f"export.{fmt}", card=False)
        out[fmt] = root / f"export.{fmt}"
    return out


def _record(h5: Path, **fields) -> None:
    _edit_json(h5, lambda m: m["episodes"][BAD].update(fields))


def _replace(h5: Path, key: str, fn: Callable[[np.ndarray], np.ndarray]) -> None:
    """Episode BAD's dataset ``key`` replaced by ``fn`` of its data."""
    with h5py.File(h5, "r+") as f:
        g = f[f"traj_{BAD}"]
        data = g[key][()]
        del g[key]
        g[key] = fn(data)


def _poke(value: float) -> Callable[[np.ndarray], np.ndarray]:
    def fn(a: np.ndarray) -> np.ndarray:
        a = a.copy()
        a.reshape(a.shape[0], -1)[min(3, a.shape[0] - 1), 0] = value
        return a

    return fn


# --- ManiSkill files: arrays --------------------------------------------------------------------------------
for _key in ("actions", "obs", "env_states/actors/cube", "rewards"):
    for _v, _label in ((np.nan, "nan"), (np.inf, "inf")):
        variant(f"{_label}-{_key.split('/')[0]}")(lambda h5, k=_key, v=_v: _replace(h5, k, _poke(v)))


ARRAY_EDITS: dict[str, tuple[str, Callable[[np.ndarray], np.ndarray]]] = {
    "actions-narrower": ("actions", lambda a: a[:, :-1]),  # (T, A-1): zero-padded by export before
    "actions-wider": ("actions", lambda a: np.concatenate([a, a[:, :2]], axis=1)),
    "actions-strings": ("actions", lambda a: np.array([b"x" * 4] * a.shape[0])),
    "actions-1d": ("actions", lambda a: a[:, 0]),
    "actions-scalar": ("actions", lambda a: np.float32(1.0)),
    "actions-3d": ("actions", lambda a: a[:, :, None]),
    "actions-int": ("actions", lambda a: a.astype(np.int32)),
    "obs-int32": ("obs", lambda a: (a * 10).astype(np.int32)),  # cast silently by export before
    "obs-1d": ("obs", lambda a: a[:, 0]),
    "obs-narrower": ("obs", lambda a: a[:, :-1]),
    "obs-short": ("obs", lambda a: a[:-1]),
    "env-states-int": ("env_states/actors/cube", lambda a: a.astype(np.int32)),
    "env-states-short": ("env_states/actors/cube", lambda a: a[:-2]),
    "env-states-wider": ("env_states/actors/cube", lambda a: np.concatenate([a, a[:, :1]], axis=1)),
    "success-float": (
        "success",
        lambda a: a.astype(np.float32),
    ),  # every frame successful in an export before
    "success-short": ("success", lambda a: a[:-1]),
    "rewards-2d": ("rewards", lambda a: np.stack([a, a], axis=1)),
}
for _name, (_key, _fn) in ARRAY_EDITS.items():
    variant(_name)(lambda h5, k=_key, f=_fn: _replace(h5, k, f))


def _delete(h5: Path, key: str) -> None:
    """Episode BAD's dataset or group ``key`` removed."""
    with h5py.File(h5, "r+") as f:
        del f[f"traj_{BAD}/{key}"]


for _key in ("obs", "env_states", "actions"):
    variant(f"{_key.replace('_', '-')}-missing")(lambda h5, k=_key: _delete(h5, k))


@variant("group-is-dataset")
def _(h5):
    with h5py.File(h5, "r+") as f:
        del f[f"traj_{BAD}"]
        f[f"traj_{BAD}"] = np.zeros(3)


@variant("obs-extra-leaf")  # widths that differ between episodes: a tree where episode 0 has an array
def _(h5):
    with h5py.File(h5, "r+") as f:
        obs = f[f"traj_{BAD}/obs"][()]
        del f[f"traj_{BAD}/obs"]
        f[f"traj_{BAD}/obs/state"] = obs


# --- ManiSkill files: the .json ------------------------------------------------------------------------------
variant("json-episode-id-string")(lambda h5: _record(h5, episode_id=str(BAD)))
variant("json-elapsed-steps-string")(lambda h5: _record(h5, elapsed_steps="10"))
variant("json-elapsed-steps-wrong")(lambda h5: _record(h5, elapsed_steps=3))
variant("json-episode-seed-float")(lambda h5: _record(h5, episode_seed=1.5))
variant("json-seed-string")(lambda h5: _record(h5, reset_kwargs={"seed": "7"}))
variant("json-success-string")(lambda h5: _record(h5, success="yes"))
variant("json-control-mode-unknown")(lambda h5: _record(h5, control_mode="pd_joint_bogus"))
variant("json-env-id-int")(lambda h5: _edit_json(h5, lambda m: m["env_info"].update(env_id=7)))
variant("json-env-id-unknown")(
    lambda h5: _edit_json(h5, lambda m: m["env_info"].update(env_id="PushCubeX-v9"))
)
variant("json-env-kwargs-list")(lambda h5: _edit_json(h5, lambda m: m["env_info"].update(env_kwargs=[1])))
variant("json-step-limit-string")(
    lambda h5: _edit_json(h5, lambda m: m["env_info"].update(max_episode_steps="50"))
)
variant("json-step-limit-fraction")(
    lambda h5: _edit_json(h5, lambda m: m["env_info"].update(max_episode_steps=50.5))
)
variant("json-file-control-mode-unknown")(
    lambda h5: _edit_json(h5, lambda m: m["env_info"]["env_kwargs"].update(control_mode="pd_bogus"))
)
variant("json-record-missing")(lambda h5: _edit_json(h5, lambda m: m["episodes"].pop(BAD)))
variant("json-not-json")(lambda h5: h5.with_suffix(".json").write_text("{not json"))


# --- exports -------------------------------------------------------------------------------------------------
def _zarr_array(root: Path, key: str, fn: Callable[[np.ndarray], np.ndarray]) -> None:
    import zarr

    g = zarr.open_group(str(root), mode="r+")
    data = fn(np.asarray(g[key][:]))
    del g[key]
    g.create_array(key, data=data, config={"write_empty_chunks": True})


@variant("zarr-chunk-deleted", "zarr")
def _(root):
    chunks = sorted(p for p in (root / "data" / "action").iterdir() if not p.name.startswith("."))
    chunks[0].unlink()


variant("zarr-episode-ends-empty", "zarr")(lambda r: _zarr_array(r, "meta/episode_ends", lambda a: a[:0]))
variant("zarr-episode-ends-decreasing", "zarr")(
    lambda r: _zarr_array(r, "meta/episode_ends", lambda a: a[::-1].copy())
)
variant("zarr-episode-ends-missing", "zarr")(lambda r: shutil.rmtree(r / "meta" / "episode_ends"))
variant("zarr-episode-ends-float", "zarr")(lambda r: _zarr_array(r, "meta/episode_ends", lambda a: a + 0.5))
variant("zarr-action-nan", "zarr")(lambda r: _zarr_array(r, "data/action", _poke(np.nan)))
variant("zarr-success-float", "zarr")(
    lambda r: _zarr_array(r, "data/success", lambda a: a.astype(np.float32))
)
variant("zarr-state-narrower", "zarr")(lambda r: _zarr_array(r, "data/state", lambda a: a[:, :-1].copy()))


def _info(root: Path, **fields) -> None:
    p = root / "meta" / "info.json"
    info = json.loads(p.read_text())
    info.update(fields)
    p.write_text(json.dumps(info, indent=4))


def _lerobot_column(root: Path, column: str, fn: Callable[[np.ndarray], np.ndarray]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = sorted(root.glob("data/**/*.parquet"))[0]
    table = pq.read_table(path)
    values = np.stack(table.column(column).to_numpy(zero_copy_only=False))
    new = fn(values)
    arr = pa.array(list(new), type=table.schema.field(column).type)
    pq.write_table(table.set_column(table.schema.get_field_index(column), column, arr), path)


variant("lerobot-total-frames", "lerobot")(lambda r: _info(r, total_frames=999))
variant("lerobot-total-episodes", "lerobot")(lambda r: _info(r, total_episodes=9))
variant("lerobot-fps-string", "lerobot")(lambda r: _info(r, fps="20"))
variant("lerobot-data-deleted", "lerobot")(lambda r: [p.unlink() for p in r.glob("data/**/*.parquet")])


def _episodes_column(root: Path, column: str, fn: Callable[[list], list]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = sorted(root.glob("meta/episodes/**/*.parquet"))[0]
    table = pq.read_table(path)
    i = table.schema.get_field_index(column)
    values = fn(table.column(column).to_pylist())
    pq.write_table(table.set_column(i, column, pa.array(values, type=table.schema.field(column).type)), path)


def _shift(values: list) -> list:
    return [v + 1 if i == BAD else v for i, v in enumerate(values)]


variant("lerobot-episode-from-index", "lerobot")(lambda r: _episodes_column(r, "dataset_from_index", _shift))
variant("lerobot-episode-length", "lerobot")(lambda r: _episodes_column(r, "length", _shift))
variant("lerobot-action-nan", "lerobot")(lambda r: _lerobot_column(r, "action", _poke(np.nan)))


# --- the commands ---------------------------------------------------------------------------------------------
TRAJ_COMMANDS = {
    "validate": ["validate", "{in}"],
    "info": ["info", "{in}"],
    "subsample": ["subsample", "{in}", "--n", "5", "--seed", "0", "--include-failed", "--keep-duplicate-seeds",
                  "--out", "{out}"],
    "merge": ["merge", "{in}", "{in}", "--out", "{out}"],
    "export-zarr": ["export", "{in}", "--format", "zarr", "--out", "{out}"],
    "export-lerobot": ["export", "{in}", "--format", "lerobot", "--out", "{out}"],
    "audit": ["audit", "{in}", "--out", "{out}"],
    "viz": ["viz", "{in}", "--out", "{out}.rrd"],
    "card": ["card", "{in}", "--out", "{out}.md"],
    "replay": ["replay", "{in}", "-c", "pd_joint_pos", "--out", "{out}"],
}  # fmt: skip
EXPORT_COMMANDS = {k: TRAJ_COMMANDS[k] for k in ("validate", "audit", "viz", "card")}


def _digest(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def _run_all(run_cli, tmp_path: Path, target: Path, commands: dict[str, list[str]]) -> list[str]:
    """Every command on ``target``; the failures of the bad-input standard, one line each."""
    folder = target.parent if target.suffix == ".h5" else target
    before = _digest(folder)
    failures = []
    for name, argv in commands.items():
        out = tmp_path / f"out-{name}"
        args = [a.format(**{"in": str(target), "out": str(out)}) for a in argv]
        try:
            rc, _, err = run_cli(*args)
        except BaseException as e:  # noqa: BLE001  (an escaped exception is the failure being tested)
            failures.append(f"{name}: raised {type(e).__name__}: {e}")
            continue
        lines = [ln for ln in err.splitlines() if ln.strip()]
        left = [p.name for p in tmp_path.iterdir() if p.name.startswith((out.name, f".{out.name}"))]
        named = bool(lines) and str(folder) in lines[0]  # the line names the file (or export folder)
        if rc != 2 or len(lines) != 1 or "Traceback" in err or left or not named:
            failures.append(f"{name}: exit {rc}, left {left}, stderr {err.strip()[:300]!r}")
        if _digest(folder) != before:
            failures.append(f"{name}: changed the input")
            break
    return failures


@pytest.mark.parametrize("name", sorted(TRAJ))
def test_corrupt_trajectory(inputs, tmp_path, run_cli, name):
    h5 = tmp_path / "in" / "trajectory.h5"
    shutil.copytree(inputs["maniskill"].parent, h5.parent)
    TRAJ[name](h5)
    failures = _run_all(run_cli, tmp_path, h5, TRAJ_COMMANDS)
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("name", sorted(EXPORT))
def test_corrupt_export(inputs, tmp_path, run_cli, name):
    fmt, edit = EXPORT[name]
    root = tmp_path / f"in.{fmt}"
    shutil.copytree(inputs[fmt], root)
    edit(root)
    failures = _run_all(run_cli, tmp_path, root, EXPORT_COMMANDS)
    assert not failures, "\n".join(failures)


def test_another_actor_in_one_episode_is_sound(inputs, tmp_path, run_cli):
    """Tasks that build another object per episode store other env-state actors: not a width mismatch."""
    h5 = tmp_path / "in" / "trajectory.h5"
    shutil.copytree(inputs["maniskill"].parent, h5.parent)
    with h5py.File(h5, "r+") as f:
        f.move(f"traj_{BAD}/env_states/actors/cube", f"traj_{BAD}/env_states/actors/ycb_object")
    rc, _, err = run_cli("validate", h5)
    assert rc == 0, err


def test_sound_inputs_pass_every_check(inputs, run_cli):
    """The undamaged inputs are valid (so each variant fails for its damage, not for the base)."""
    for path in inputs.values():
        rc, out, err = run_cli("validate", path)
        assert rc == 0, err
