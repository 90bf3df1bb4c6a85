"""A fresh bad-input sweep (issue 26): random damage, drawn from a seed, to a sound five-episode ManiSkill file
and to its zarr and LeRobot exports, each damaged copy run through every dataset command in-process.

Unlike ``tests/integration/test_fuzz_inputs.py`` (named variants, each a test), the variants here are drawn: which
episode, which array or JSON field, which damage and which value come from ``--seed``, so each seed gives
cases nobody wrote down. Every damage drawn is one the data cannot be sound with (a required array deleted,
cut or widened, a non-finite or out-of-bounds value, a wrong type, a field that lies about the data); damage
a reader cannot see by design (finite flipped floats in a file without a manifest) is not drawn.

Each (variant, command) run is one of: ``clean`` (exit 2, one stderr line naming the input, no traceback,
nothing at --out nor a temporary sibling, the input's bytes unchanged), ``accepted`` (exit 0: bad data
taken as good), ``traceback``, ``several lines``, ``unnamed`` (one line that names no input), ``left``
(something left at --out), ``damaged`` (the input changed) or ``other exit``.

    .venv/bin/python bench/sweep_bad_inputs.py [--seed 0] [--variants 40]

Writes bench/results/bad_input_sweep.md (the figures and every run that is not clean).
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "tests"), str(ROOT / "bench")]

from results_md import write_result  # noqa: E402  (bench/ and tests/ on the path first)
from test_fuzz_inputs import TRAJ_COMMANDS as FUZZ_COMMANDS  # noqa: E402  (the fuzz test's command lines)

Damage = Callable[[Path, np.random.Generator], str | None]  # damages a copy; what it did (None: no damage)
TRAJ_COMMANDS = {k: v for k, v in FUZZ_COMMANDS.items() if k != "replay"}  # replay: a simulator per run
EXPORT_COMMANDS = {k: TRAJ_COMMANDS[k] for k in ("validate", "audit", "viz", "card")}  # info reads .h5 only


# --- damage to a ManiSkill .h5/.json pair ----------------------------------------------------------------------
def _arrays(f: h5py.File, ep: int) -> list[str]:
    names: list[str] = []
    f[f"traj_{ep}"].visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
    return sorted(names)


def _pick(rng: np.random.Generator, items: list):
    return items[int(rng.integers(len(items)))]


def _rewrite(g: h5py.Group, name: str, data: np.ndarray) -> None:
    del g[name]
    g[name] = data


def h5_array(h5: Path, rng: np.random.Generator) -> str:
    """One array of one episode deleted, cut by a row, grown by a row, widened, narrowed, retyped or given a
    non-finite value."""
    with h5py.File(h5, "r+") as f:
        ep = int(rng.integers(5))
        name = _pick(rng, _arrays(f, ep))
        g, a = f[f"traj_{ep}"], f[f"traj_{ep}"][name][()]
        kinds = ["delete", "drop row", "add row", "retype"] + (
            ["add column", "drop column"] if a.ndim == 2 else []
        )
        kinds += ["nan", "inf"] if a.dtype.kind == "f" else []
        kind = _pick(rng, kinds)
        if kind == "delete":
            del g[name]
        elif kind in ("drop row", "add row"):
            _rewrite(g, name, a[:-1] if kind == "drop row" else np.concatenate([a, a[-1:]]))
        elif kind in ("add column", "drop column"):
            _rewrite(g, name, a[:, :-1] if kind == "drop column" else np.concatenate([a, a[:, -1:]], axis=1))
        elif kind == "retype":
            _rewrite(g, name, np.array([b"x"] * len(a)) if a.dtype.kind != "S" else a.astype(np.float32))
        else:
            b = a.copy()
            b.flat[int(rng.integers(b.size))] = np.nan if kind == "nan" else _pick(rng, [np.inf, -np.inf])
            _rewrite(g, name, b)
    return f"traj_{ep}/{name}: {kind}"


def h5_group(h5: Path, rng: np.random.Generator) -> str:
    """An episode's group deleted, renamed, or one more episode's group that the .json does not list."""
    ep = int(rng.integers(5))
    kind = _pick(rng, ["delete", "rename", "extra"])
    with h5py.File(h5, "r+") as f:
        if kind == "delete":
            del f[f"traj_{ep}"]
        elif kind == "rename":
            f.move(f"traj_{ep}", f"traj_{ep + 50}")
        else:
            f.copy(f[f"traj_{ep}"], "traj_5")
    return f"traj_{ep}: group {kind}"


def h5_bytes(h5: Path, rng: np.random.Generator) -> str:
    """The file cut short, or its first kilobytes (HDF5's superblock and root headers) overwritten."""
    data = bytearray(h5.read_bytes())
    if rng.random() < 0.5:
        cut = int(len(data) * rng.uniform(0.05, 0.95))
        h5.write_bytes(bytes(data[:cut]))
        return f"h5 cut at byte {cut} of {len(data)}"
    at = int(rng.integers(0, 2048))
    before = _contents(h5)
    data[at : at + 64] = rng.integers(0, 256, 64, dtype=np.uint8).tobytes()
    h5.write_bytes(bytes(data))
    if _contents(h5) == before:  # bytes HDF5 does not use (free space after its headers): no damage
        return None
    return f"h5 bytes {at}-{at + 63} overwritten"


def _contents(h5: Path) -> dict[str, bytes] | None:
    """Every dataset's name and bytes, or None when h5py cannot read the file whole."""
    out: dict[str, bytes] = {}
    try:
        with h5py.File(h5, "r") as f:
            f.visititems(
                lambda n, o: out.__setitem__(n, o[()].tobytes()) if isinstance(o, h5py.Dataset) else None
            )
    except Exception:  # noqa: BLE001  (any failure to read is damage)
        return None
    return out


_BAD_VALUES: list = [None, "x", -1, 2**64, 1.5, [], {}, True]
_EPISODE_FIELDS = [
    "episode_id",
    "episode_seed",
    "elapsed_steps",
    "control_mode",
    "success",
    "reset_kwargs.seed",
]
_INFO_FIELDS = ["env_id", "max_episode_steps", "env_kwargs.control_mode", "env_kwargs.obs_mode"]


def _set(d: dict, dotted: str, value) -> None:
    *path, last = dotted.split(".")
    for k in path:
        d = d[k]
    if value is _DELETE:
        d.pop(last, None)
    else:
        d[last] = value


_DELETE = object()


def _get(d: dict, dotted: str):
    for k in dotted.split("."):
        d = d.get(k) if isinstance(d, dict) else None
    return d


def json_field(h5: Path, rng: np.random.Generator) -> str:
    """One field of one episode's record or of env_info deleted or given a value of the wrong type or range
    (or, for env_id and the modes, another real name the data does not fit)."""
    js = h5.with_suffix(".json")
    meta = json.loads(js.read_text())
    if rng.random() < 0.5:
        ep = int(rng.integers(5))
        field, where, target = _pick(rng, _EPISODE_FIELDS), f"episodes[{ep}]", meta["episodes"][ep]
    else:
        field, where, target = _pick(rng, _INFO_FIELDS), "env_info", meta["env_info"]
    values = [_DELETE, *_BAD_VALUES]
    values += {"env_id": ["PickCube-v1", "NoSuchEnv-v1"], "env_kwargs.control_mode": ["pd_joint_delta_pos",
               "pd_ee_delta_pose"], "env_kwargs.obs_mode": ["rgb", "pointcloud"],
               "reset_kwargs.seed": [2**32, 2**63 + 1]}.get(field, [])  # fmt: skip
    # ManiSkill's replay takes a missing reset seed from episode_seed, and an env may have no step limit (None)
    optional = {"reset_kwargs.seed": _DELETE, "max_episode_steps": None}.get(field, ())
    value = _pick(rng, [v for v in values if v is not optional and (v is _DELETE or v != _get(target, field))])
    _set(target, field, value)
    js.write_text(json.dumps(meta))
    return f"{where}.{field} = {'deleted' if value is _DELETE else repr(value)}"


def json_text(h5: Path, rng: np.random.Generator) -> str:
    """The .json cut short, emptied, not an object, missing a top-level key, or missing an episode."""
    js = h5.with_suffix(".json")
    text, meta = js.read_text(), json.loads(js.read_text())
    kind = _pick(rng, ["cut", "empty", "a list", "no episodes key", "no env_info", "episode dropped"])
    if kind == "cut":
        js.write_text(text[: int(len(text) * rng.uniform(0.1, 0.9))])
    elif kind in ("empty", "a list"):
        js.write_text("" if kind == "empty" else "[]")
    else:
        if kind == "episode dropped":
            meta["episodes"].pop(int(rng.integers(5)))
        else:
            meta.pop("episodes" if kind == "no episodes key" else "env_info")
        js.write_text(json.dumps(meta))
    return f"json {kind}"


TRAJ_DAMAGE: list[Damage] = [h5_array, h5_array, h5_group, h5_bytes, json_field, json_field, json_text]


# --- damage to an export folder -----------------------------------------------------------------------------------
def export_file(root: Path, rng: np.random.Generator) -> str:
    """A file of the export deleted, cut short or emptied (the README card and the lerobot-train command and
    its arguments aside: no reader needs them)."""
    files = sorted(
        p
        for p in root.rglob("*")
        if p.is_file() and p.suffix not in (".md", ".sh") and p.name != "lerobot_train.json"
    )
    p, kind = _pick(rng, files), _pick(rng, ["delete", "cut", "empty"])
    if kind == "delete" and p.name == "manifest.json":
        return None  # the data intact, without demokit's manifest: a plain dataset of its format
    if kind == "delete":
        p.unlink()
    else:
        data = p.read_bytes()
        p.write_bytes(b"" if kind == "empty" else data[: max(1, int(len(data) * rng.uniform(0.1, 0.9)))])
    return f"{p.relative_to(root)}: {kind}"


_LEROBOT_FIELDS = [
    "codebase_version",
    "total_episodes",
    "total_frames",
    "fps",
    "data_path",
    "splits.train",
    "features.action.shape",
    "features.action.dtype",
    "features.observation.state.shape",
    "features.observation.state.dtype",
]
_ZARR_FIELDS = ["shape", "dtype", "chunks", "zarr_format", "compressor.id"]  # a format-2 array's .zarray


def _set_nested(meta: dict, field: str, value) -> None:
    """``_set`` for LeRobot's feature names, which hold dots themselves (``features.observation.state.shape``)."""
    if field.startswith("features."):
        name, _, key = field[len("features.") :].rpartition(".")
        _set(meta["features"][name], key, value)
    else:
        _set(meta, field, value)


def export_metadata(root: Path, rng: np.random.Generator) -> str:
    """One value the data depends on in the export's own metadata (LeRobot's meta/info.json; zarr's .zarray of
    one array) deleted or given a wrong value."""
    lerobot = root / "meta" / "info.json"
    if lerobot.exists():
        p, field = lerobot, _pick(rng, _LEROBOT_FIELDS)
    else:
        p, field = _pick(rng, sorted(root.glob("*/*/.zarray"))), _pick(rng, _ZARR_FIELDS)
    meta = json.loads(p.read_text())
    value = _pick(rng, [_DELETE, *_BAD_VALUES, 0, 10**9])
    _set_nested(meta, field, value)
    p.write_text(json.dumps(meta))
    return f"{p.relative_to(root)}: {field} = {'deleted' if value is _DELETE else repr(value)}"


def export_values(root: Path, rng: np.random.Generator) -> str:
    """A non-finite or far out-of-range value in the actions or states (through the format's own library)."""
    value = _pick(rng, [np.nan, np.inf, -np.inf, 1e30])
    column = _pick(rng, ["action", "observation.state"])
    if (root / "meta" / "info.json").exists():
        import pyarrow.parquet as pq

        path = _pick(rng, sorted((root / "data").rglob("*.parquet")))
        table = pq.read_table(path)
        rows = np.array(table[column].to_pylist(), dtype=np.float32)
        rows.flat[int(rng.integers(rows.size))] = value
        import pyarrow as pa

        col = pa.array(list(rows), type=table.schema.field(column).type)
        pq.write_table(table.set_column(table.schema.get_field_index(column), column, col), path)
        return f"{path.relative_to(root)}: {column} value {value}"
    import zarr

    arr = zarr.open_group(str(root), mode="r+")["data"]["action" if column == "action" else "state"]
    data = arr[:]
    data.flat[int(rng.integers(data.size))] = value
    arr[:] = data
    return f"data/{arr.basename}: value {value}"


EXPORT_DAMAGE: list[Damage] = [export_file, export_metadata, export_values]


# --- running and judging ------------------------------------------------------------------------------------------
def _digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}  # fmt: skip


def _run(argv: list[str]) -> tuple[int | str, str]:
    from demokit.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc: int | str = main(argv)
        except BaseException as e:  # noqa: BLE001  (an escape is what the sweep counts)
            rc = f"raised {type(e).__name__}"
            err.write(f"Traceback: {type(e).__name__}: {e}\n")
    return rc, err.getvalue()


def judge(rc: int | str, err: str, folder: Path, left: list[str], changed: bool) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if changed:
        return "damaged"
    if rc == 0:
        return "accepted"
    if "Traceback" in err or isinstance(rc, str):
        return "traceback"
    if left:
        return "left"
    if rc != 2:
        return "other exit"
    if len(lines) != 1:
        return "several lines"
    return "clean" if str(folder) in lines[0] else "unnamed"


def run_variant(target: Path, commands: dict[str, list[str]], work: Path) -> list[tuple[str, str, str]]:
    """Every command on one damaged copy: (command, verdict, stderr's first 200 characters)."""
    folder = target.parent if target.suffix == ".h5" else target
    before, rows = _digest(folder), []
    for name, argv in commands.items():
        out = work / f"out-{name}"
        rc, err = _run([a.format(**{"in": str(target), "out": str(out)}) for a in argv])
        left = [p.name for p in work.iterdir() if p.name.startswith((out.name, f".{out.name}"))]
        for p in left:
            (shutil.rmtree if (work / p).is_dir() else Path.unlink)(work / p)
        after = _digest(folder)
        rows.append(
            (name, judge(rc, err, folder, left, after != before), err.strip().replace("\n", " | ")[:200])
        )
        if after != before:
            break
    return rows


def sound_inputs(root: Path) -> dict[str, Path]:
    from test_fuzz_inputs import state_obs_file

    from demokit.export.run import export_dataset

    h5 = state_obs_file(root / "sound" / "traj" / "trajectory.h5")
    out = {"maniskill": h5}
    for fmt in ("zarr", "lerobot"):
        export_dataset([h5], fmt, root / "sound" / f"export.{fmt}", card=False)
        out[fmt] = root / "sound" / f"export.{fmt}"
    return out


def _copy(kind: str, sound: Path, case: Path) -> Path:
    if kind == "maniskill":
        shutil.copytree(sound.parent, case / "in")
        return case / "in" / "trajectory.h5"
    shutil.copytree(sound, case / f"in.{kind}")
    return case / f"in.{kind}"


def sweep(seed: int, variants: int, root: Path, log) -> list[dict]:
    """``variants`` damaged copies of each input kind, every command on each."""
    rng = np.random.default_rng(seed)
    inputs, cases = sound_inputs(root), []
    for kind, sound in inputs.items():
        damage, commands = (
            (TRAJ_DAMAGE, TRAJ_COMMANDS) if kind == "maniskill" else (EXPORT_DAMAGE, EXPORT_COMMANDS)
        )
        case = root / f"{kind}-sound"  # the undamaged input first: every command must take it (exit 0)
        for command, verdict, err in run_variant(_copy(kind, sound, case), commands, case):
            cases.append(
                dict(kind=kind, variant="sound", damage="none", command=command, verdict=verdict, err=err)
            )
        shutil.rmtree(case)
        for i in range(variants):
            case = root / f"{kind}-{i}"
            target = _copy(kind, sound, case)
            what = _pick(rng, damage)(target, rng)
            log(f"{kind} {i}: {what or 'no damage drawn (skipped)'}")
            if what is None:
                shutil.rmtree(case)
                continue
            for command, verdict, err in run_variant(target, commands, case):
                cases.append(
                    dict(kind=kind, variant=i, damage=what, command=command, verdict=verdict, err=err)
                )
            shutil.rmtree(case)
    return cases


def report(cases: list[dict], seed: int, variants: int, seconds: float) -> list[str]:
    sound = [c for c in cases if c["variant"] == "sound"]
    cases = [c for c in cases if c["variant"] != "sound"]
    verdicts = Counter(c["verdict"] for c in cases)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    lines = [
        "# Bad-input sweep",
        "",
        f"`bench/sweep_bad_inputs.py --seed {seed} --variants {variants}` at commit {commit.stdout.strip()}, "
        f"{time.strftime('%Y-%m-%d', time.gmtime())}, {seconds / 60:.1f} min: "
        f"{len({(c['kind'], c['variant']) for c in cases})} damaged inputs, {len(cases)} command runs.",
        "",
        "| verdict | runs |",
        "|---|---:|",
        *[f"| {v} | {n} |" for v, n in sorted(verdicts.items(), key=lambda kv: -kv[1])],
        "",
        f"The sound inputs first (the baseline): {sum(c['verdict'] == 'accepted' for c in sound)} of {len(sound)} "
        "command runs exit 0"
        + "".join(
            f"; {c['kind']} {c['command']}: {c['err'][:120]}" for c in sound if c["verdict"] != "accepted"
        )
        + ".",
        "",
    ]
    bad = [c for c in cases if c["verdict"] != "clean"]
    if bad:
        lines += ["## Runs that are not clean", "", "| input | damage | command | verdict | stderr |",
                  "|---|---|---|---|---|"]  # fmt: skip
        lines += [f"| {c['kind']} {c['variant']} | {c['damage']} | {c['command']} | {c['verdict']} | "
                  f"{c['err'].replace('|', '/')} |" for c in bad]  # fmt: skip
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--variants", type=int, default=40, help="damaged copies of each input kind")
    args = ap.parse_args()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="demokit-sweep-") as tmp:
        cases = sweep(args.seed, args.variants, Path(tmp), lambda s: print(s, flush=True))
    write_result("bad_input_sweep", report(cases, args.seed, args.variants, time.perf_counter() - t0))


if __name__ == "__main__":
    main()
