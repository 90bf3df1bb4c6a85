"""Exports: shared layout across tasks, round trips through both readers, the zarr format itself,
windowed sampling at episode edges, mixtures, bad input and atomic writes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from exports_helpers import (
    CONTROL_MODE,
    SHORT,
    UNION,
    base,
    state_replay,
    union_export,
    with_nan,
    with_short_episode,
)

from demokit.errors import BadInput, OutputExists
from demokit.export.plan import mixture_repeats
from demokit.export.run import export_dataset
from demokit.formats.lerobot.read import LeRobotSource
from demokit.formats.maniskill.read import ManiSkillSource
from demokit.formats.zarr.read import ZarrSource
from demokit.layout import ENV_STATE, STATE, Layout
from demokit.manifest import Manifest
from demokit.registry import open_source


def _lerobot(root: Path, **kw):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(Manifest.read(root / "manifest.json").parameters["repo_id"], root=root, **kw)


# --- a shared layout ------------------------------------------------------------------------------------
def test_pad_to_gives_identical_features_and_shared_fields(tmp_path_factory):
    from mani_skill.trajectory.utils import dict_to_list_of_dicts

    from demokit.sim import make_env

    roots = {e: union_export(tmp_path_factory, e) for e in UNION}
    ds = {e: _lerobot(r) for e, r in roots.items()}
    feats = {
        e: {k: (f["dtype"], tuple(f["shape"]), f["names"]) for k, f in d.features.items()}
        for e, d in ds.items()
    }
    assert feats["PickCube-v1"] == feats["PushCube-v1"]
    assert feats["PickCube-v1"][STATE][1] == (18,) and feats["PickCube-v1"][ENV_STATE][1] == (24,)
    assert ds["PickCube-v1"].fps == 20  # the env's control frequency
    # the same stats in both (union), so a shared field is normalized one way
    s1 = json.loads((roots["PickCube-v1"] / "meta" / "stats.json").read_text())
    s2 = json.loads((roots["PushCube-v1"] / "meta" / "stats.json").read_text())
    for key in (STATE, ENV_STATE, "action"):
        assert s1[key] == s2[key]
    layout = Layout.read(roots["PickCube-v1"] / "layout.json")
    assert layout.to_dict() == Layout.read(roots["PushCube-v1"] / "layout.json").to_dict()
    for env_id in UNION:
        src = ManiSkillSource(state_replay(tmp_path_factory, env_id))
        ep = next(iter(src))
        exp = next(iter(LeRobotSource(roots[env_id])))
        offsets = layout.tasks[env_id].offsets()
        # the env itself, set to the stored state, gives the same state_dict values at the field's indices
        env = make_env(env_id, obs_mode="state_dict", control_mode=CONTROL_MODE)
        env.reset(seed=ep.record.episode_seed)
        states = dict_to_list_of_dicts(ep.env_states)
        for t in (0, 10):
            env.unwrapped.set_state_dict(states[t])
            sd = env.unwrapped.get_obs()
            for group_name, field in (("agent", "qpos"), ("extra", "goal_pos")):
                name = f"{group_name}/{field}"
                group, sl = layout.field_slice(env_id, name)
                want = np.asarray(sd[group_name][field]).reshape(-1)
                np.testing.assert_allclose(exp.obs[group][t, sl], want, atol=1e-5)
        env.close()
        for f in layout.tasks[env_id].fields:
            group, sl = layout.field_slice(env_id, f.name)
            a, b = offsets[f.name]
            assert np.array_equal(exp.obs[group][:, sl], ep.obs[: ep.num_steps, a:b]), f.name
        # shared fields sit at the same indices in both tasks
        assert layout.field_slice(env_id, "agent/qpos") == layout.field_slice("PickCube-v1", "agent/qpos")
        assert layout.field_slice(env_id, "extra/goal_pos") == layout.field_slice(
            "PickCube-v1", "extra/goal_pos"
        )
        for group in (STATE, ENV_STATE):
            pads = layout.padded_dims(env_id, group)
            assert np.all(exp.obs[group][:, pads] == 0.0)
        assert layout.padded_dims("PushCube-v1", ENV_STATE)  # PushCube lacks PickCube's fields


# --- round trips ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("fmt", ["lerobot", "zarr"])
def test_round_trip_equal_actions_states_boundaries_dtypes(tmp_path_factory, fmt):
    root = union_export(tmp_path_factory, "PickCube-v1", fmt)
    exp = open_source(root)
    assert isinstance(exp, LeRobotSource if fmt == "lerobot" else ZarrSource)
    src = ManiSkillSource(state_replay(tmp_path_factory, "PickCube-v1"))
    assert len(exp) == len(src) and exp.env_ids == ["PickCube-v1"]
    assert list(exp.lengths()) == list(src.lengths())
    for a, b in zip(src, exp, strict=True):
        T = a.num_steps
        assert b.actions.dtype == a.actions.dtype == np.float32
        assert np.array_equal(b.actions, a.actions)
        assert b.obs[STATE].dtype == np.float32 and b.obs[STATE].shape == (T, 18)
        assert np.array_equal(exp.layout.unpack("PickCube-v1", b.obs), a.obs[:T])
        assert np.array_equal(b.success, a.success)
        assert b.extra["done"].sum() == 1 and b.extra["done"][-1]
        assert b.record.episode_id == a.record.episode_id
        assert b.record.episode_seed == a.record.episode_seed
        assert b.record.origin["sha256"] == src.sha256
    m = exp.manifest
    assert m.kind == "export" and m.results["fps"] == 20
    assert m.results["time_padding"]["terminal_observation"].startswith("dropped")
    assert m.results["tasks"]["PickCube-v1"] == "pick up the cube and move it to the goal"


def test_zarr_store_is_format_2_blosc_and_readable_without_zarr3(tmp_path_factory):
    import numcodecs

    root = union_export(tmp_path_factory, "PickCube-v1", "zarr")
    assert (root / ".zgroup").is_file() and not (root / ".zmetadata").exists()
    assert json.loads((root / ".zgroup").read_text())["zarr_format"] == 2

    def read_v2(path: Path) -> np.ndarray:  # a minimal zarr v2 reader: .zarray + numcodecs, no zarr package
        meta = json.loads((path / ".zarray").read_text())
        assert meta["zarr_format"] == 2 and meta["compressor"]["id"] == "blosc" and meta["order"] == "C"
        codec = numcodecs.get_codec(meta["compressor"])
        shape, chunks, dtype = meta["shape"], meta["chunks"], np.dtype(meta["dtype"])
        assert all(c == s for c, s in zip(chunks[1:], shape[1:], strict=True))  # chunked along time only
        out = np.full(shape, meta["fill_value"] or 0, dtype=dtype)
        sep = meta.get("dimension_separator", ".")
        for i in range(-(-shape[0] // chunks[0]) if shape[0] else 0):
            key = sep.join([str(i)] + ["0"] * (len(shape) - 1))
            raw = np.frombuffer(codec.decode((path / key).read_bytes()), dtype=dtype).reshape(chunks)
            n = min(chunks[0], shape[0] - i * chunks[0])
            out[i * chunks[0] : i * chunks[0] + n] = raw[:n]
        return out

    state, action = read_v2(root / "data" / "state"), read_v2(root / "data" / "action")
    ends = read_v2(root / "meta" / "episode_ends")
    assert ends.dtype == np.int64
    src = ManiSkillSource(state_replay(tmp_path_factory, "PickCube-v1"))
    layout = Layout.read(root / "layout.json")
    assert list(ends) == list(np.cumsum(src.lengths()))
    starts = np.concatenate([[0], ends[:-1]])
    for ep, a, b in zip(src, starts, ends, strict=True):
        T = ep.num_steps
        assert np.array_equal(action[a:b], ep.actions)
        assert np.array_equal(state[a:b], layout.pack_vector("PickCube-v1", ep.obs[:T]))


# --- windows at episode edges ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def short_exports(tmp_path_factory):
    path = with_short_episode(tmp_path_factory)
    out = {}
    for fmt in ("lerobot", "zarr"):
        out[fmt] = base(tmp_path_factory) / f"short-{fmt}"
        if not out[fmt].exists():
            export_dataset([path], fmt, out[fmt])
    return out


def test_lerobot_windows_pad_at_episode_edges_even_for_a_short_episode(short_exports):
    horizon = 16
    dt = 1 / 20
    ds = _lerobot(
        short_exports["lerobot"],
        delta_timestamps={STATE: [-dt, 0.0], "action": [(k - 1) * dt for k in range(horizon)]},
    )
    eps = ds.meta.episodes
    short = next(i for i in range(ds.meta.total_episodes) if int(eps[i]["length"]) == SHORT)
    a, b = int(eps[short]["dataset_from_index"]), int(eps[short]["dataset_to_index"])
    plain = _lerobot(short_exports["lerobot"])
    acts = np.stack([plain[i]["action"].numpy() for i in range(a, b)])
    first = ds[a]  # first frame: the previous observation and action are padding
    assert first["observation.state_is_pad"].tolist() == [True, False]
    pad = first["action_is_pad"].numpy()
    assert pad[0] and not pad[1 : 1 + SHORT].any() and pad[1 + SHORT :].all()
    np.testing.assert_array_equal(first["action"].numpy()[1 : 1 + SHORT], acts)
    np.testing.assert_array_equal(
        first["action"].numpy()[1 + SHORT :], np.repeat(acts[-1:], horizon - 1 - SHORT, 0)
    )
    last = ds[b - 1]
    assert last["action_is_pad"].numpy()[2:].all() and not last["action_is_pad"].numpy()[1]
    # no window reaches into a neighbouring episode
    for i in range(a, b):
        item = ds[i]
        assert int(item["episode_index"]) == short
        real = ~item["action_is_pad"].numpy()
        assert all(any(np.array_equal(x, y) for y in acts) for x in item["action"].numpy()[real])


def _dp_indices(ends: np.ndarray, horizon: int, pad_before: int, pad_after: int) -> np.ndarray:
    """Diffusion Policy's SequenceSampler index table (diffusion_policy/common/sampler.py create_indices)."""
    rows, start = [], 0
    for end in ends:
        length = end - start
        for idx in range(-pad_before, length - horizon + pad_after + 1):
            b0, b1 = max(idx, 0) + start, min(idx + horizon, length) + start
            s0 = b0 - (idx + start)
            s1 = horizon - (idx + horizon + start - b1)
            rows.append([b0, b1, s0, s1])
        start = end
    return np.asarray(rows, dtype=np.int64)


def test_diffusion_policy_sampler_sees_well_formed_episodes(short_exports):
    src = ZarrSource(short_exports["zarr"])
    ends = src.ends
    action = np.asarray(src.data["action"][:])
    horizon = 16
    starts = np.concatenate([[0], ends[:-1]])
    short = int(np.flatnonzero(np.diff(np.concatenate([[0], ends])) == SHORT)[0])
    counts = {}
    for pad_after in (7, horizon - 1):
        idx = _dp_indices(ends, horizon, pad_before=1, pad_after=pad_after)
        counts[pad_after] = 0
        for b0, b1, s0, s1 in idx:
            ep = int(np.searchsorted(ends, b0, side="right"))
            assert starts[ep] <= b0 < b1 <= ends[ep]  # never crosses an episode boundary
            seq = np.empty((horizon, action.shape[1]), np.float32)
            seq[s0:s1] = action[b0:b1]
            seq[:s0] = action[b0]  # the sampler's repeat-padding
            seq[s1:] = action[b1 - 1]
            assert np.isfinite(seq).all() and s1 - s0 == b1 - b0
            if ep == short:
                counts[pad_after] += 1
                np.testing.assert_array_equal(seq[s0:s1], action[b0:b1])
    # Diffusion Policy's own rule: an episode yields L - horizon + pad_after + 2 windows (none when shorter
    # than horizon - pad_after - 1); with full padding the short episode is sampled, padded with its edges
    assert counts[7] == max(0, SHORT - horizon + 7 + 2)
    assert counts[horizon - 1] == SHORT - horizon + horizon - 1 + 2


# --- mixtures -------------------------------------------------------------------------------------------
def test_mixture_repeats_target_to_the_share_and_records_origins(tmp_path_factory):
    out = base(tmp_path_factory) / "mix"
    pick, push = state_replay(tmp_path_factory, "PickCube-v1"), state_replay(tmp_path_factory, "PushCube-v1")
    # base: PickCube twice over (the same file given twice), target: PushCube
    r = export_dataset([pick, pick, push], "zarr", out, pad_to=UNION, mix=0.5, seed=3)
    src = ZarrSource(out)
    table = src.manifest.results["episode_table"]
    lengths = src.lengths()
    roles = np.asarray([e["role"] for e in table])
    target_frames = lengths[roles == "target"].sum()
    share = target_frames / lengths.sum()
    assert abs(share - 0.5) < 0.1 and r.target_share == pytest.approx(share)
    # uniform frame sampling gives the share
    rng = np.random.default_rng(0)
    frame_ep = np.repeat(np.arange(len(lengths)), lengths)
    draws = frame_ep[rng.integers(0, len(frame_ep), 20000)]
    assert abs((roles[draws] == "target").mean() - 0.5) < 0.1
    # every target episode is present, with its repeat count; base data is not cut
    tgt = [e for e in table if e["role"] == "target"]
    assert {e["episode_id"] for e in tgt} == set(ManiSkillSource(push).ids)
    assert all(e["copies"] == sum(1 for f in tgt if f["episode_id"] == e["episode_id"]) for e in tgt)
    assert sum(1 for e in table if e["role"] == "base") == 2 * len(ManiSkillSource(pick))
    assert {e["task"] for e in tgt} == {"push the cube to the goal region"}
    ep = next(e for e in src if e.record.extra["role"] == "target")
    assert ep.record.origin["file"] == f"{push.parent.name}/{push.name}"  # portable: relative to the export's folder


def test_mixture_repeats_is_deterministic_and_never_cuts():
    r1 = mixture_repeats(10000, [50, 60, 70], 0.5, seed=1)
    assert r1 == mixture_repeats(10000, [50, 60, 70], 0.5, seed=1)
    got = sum(n * L for n, L in zip(r1, [50, 60, 70], strict=True))
    assert abs(got / (got + 10000) - 0.5) < 0.01
    assert mixture_repeats(100, [500, 500], 0.2, seed=0) == [1, 1]  # target kept whole even above the share
    with pytest.raises(BadInput, match="between 0 and 1"):
        mixture_repeats(100, [5], 1.0, seed=0)


# --- bad input ------------------------------------------------------------------------------------------
def test_bad_inputs_are_refused_with_one_line(tmp_path_factory, tmp_path, run_cli):
    from fixture_files import PICK

    rc, _, err = run_cli("export", PICK, "--format", "lerobot", "--out", tmp_path / "x")
    assert rc == 2 and "demokit replay --obs-mode state" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()
    with pytest.raises(BadInput, match="NaN"):
        export_dataset([with_nan(tmp_path_factory)], "zarr", tmp_path / "nan")
    assert not (tmp_path / "nan").exists() and not list(tmp_path.glob(".nan*"))
    push_only = tmp_path / "push_layout.json"
    Layout.read(union_export(tmp_path_factory, "PushCube-v1") / "layout.json").subset(["PushCube-v1"]).write(
        push_only
    )
    with pytest.raises(BadInput, match="mismatched layout"):
        export_dataset(
            [state_replay(tmp_path_factory, "PickCube-v1")], "zarr", tmp_path / "m", layout=push_only
        )
    with pytest.raises(BadInput, match="union needs data of every task"):
        export_dataset([state_replay(tmp_path_factory, "PickCube-v1")], "zarr", tmp_path / "u", pad_to=UNION)
    existing = union_export(tmp_path_factory, "PickCube-v1", "zarr")
    with pytest.raises(OutputExists, match="`force`"):
        export_dataset([state_replay(tmp_path_factory, "PickCube-v1")], "zarr", existing)
    rc, _, err = run_cli(
        "export", state_replay(tmp_path_factory, "PickCube-v1"), "--format", "zarr", "--out", existing
    )
    assert rc == 2 and "already exists" in err


def test_killed_export_leaves_nothing_at_out(tmp_path_factory, tmp_path):
    out = tmp_path / "killed"
    src = state_replay(tmp_path_factory, "PickCube-v1")
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    cmd = [sys.executable, "-m", "demokit", "export", str(src), "--format", "lerobot", "--out", str(out)]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not list(tmp_path.glob(".killed.tmp-*")):
        time.sleep(0.05)
    assert list(tmp_path.glob(".killed.tmp-*")), "the export never started writing"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not out.exists()


def test_workspace_exports_every_split_with_one_layout_and_union_stats(tmp_path_factory, tmp_path):
    import shutil

    from demokit.export.run import export_workspace
    from demokit.workspace_init import init_workspace

    ws = init_workspace(tmp_path / "ws", UNION)
    for env_id in UNION:
        src = state_replay(tmp_path_factory, env_id)
        split = ws.split_root(env_id, "replayed") / "n2-seed0"
        split.mkdir(parents=True)
        shutil.copy(src, split / "trajectory.h5")
        shutil.copy(src.with_suffix(".json"), split / "trajectory.json")
    results = export_workspace(ws, ["zarr"])
    assert [r.out for r in results] == [ws.export_dir("zarr", e, "replayed/n2-seed0") for e in UNION]
    stats = [json.loads((r.out / "stats.json").read_text()) for r in results]
    assert stats[0] == stats[1] and all(r.stats == "union" for r in results)
    assert results[0].layout.to_dict() == results[1].layout.to_dict()
    with pytest.raises(OutputExists):
        export_workspace(ws, ["zarr"])


def test_lean_save_episode_writes_the_files_lerobots_plain_save_writes(tmp_path, monkeypatch):
    """Skipping the identity embed pass, the buffer fingerprint and per-frame task lookups changes no file."""
    import contextlib

    import pyarrow.parquet as pq

    import demokit.formats.lerobot.write as lr
    from demokit.formats.export_frames import Frames
    from demokit.layout import layout_for

    layout = layout_for(["PickCube-v1"], action_dims={"PickCube-v1": 4})
    rng = np.random.default_rng(0)

    def frames(T: int, task: str) -> Frames:
        a = {
            STATE: rng.normal(size=(T, 18)).astype(np.float32),
            ENV_STATE: rng.normal(size=(T, 24)).astype(np.float32),
            "action": rng.normal(size=(T, 4)).astype(np.float32),
            "next.reward": rng.random(T).astype(np.float32),
            "next.done": np.arange(T) == T - 1,
            "next.success": rng.random(T) > 0.5,
        }
        return Frames("PickCube-v1", task, a, {}, "test")

    eps = [frames(7, "pick"), frames(5, "push"), frames(6, "pick")]
    for name, lean in (("lean", True), ("plain", False)):
        if not lean:
            monkeypatch.setattr(lr, "lean_save_episode", lambda _d, _f, _a=None: contextlib.nullcontext())
        with lr.LeRobotWriter(tmp_path / name, "t/x", 20, layout) as w:
            for f in eps:
                w.write(f)
            assert "get_task_index" not in vars(w.dataset.meta)  # the memo is gone after each episode
    lean_root, plain_root = tmp_path / "lean", tmp_path / "plain"
    files = sorted(p.relative_to(lean_root) for p in lean_root.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(plain_root) for p in plain_root.rglob("*") if p.is_file())
    assert any(f.parts[0] == "data" for f in files) and Path("meta/tasks.parquet") in files
    for rel in files:
        a, b = lean_root / rel, plain_root / rel
        if rel.suffix != ".parquet":
            assert a.read_bytes() == b.read_bytes(), rel
            continue
        ta, tb = pq.read_table(a), pq.read_table(b)
        assert ta.equals(tb) and ta.schema.equals(tb.schema, check_metadata=False), rel
        if rel.parts[0] == "data":
            meta = [json.loads(t.schema.metadata[b"huggingface"]) for t in (ta, tb)]
            meta[1].pop("fingerprint")  # the only difference: the id datasets' map() stamps on its output
            assert meta[0] == meta[1]
    tasks = pq.read_table(lean_root / "data" / "chunk-000" / "file-000.parquet").column("task_index")
    assert tasks.to_pylist() == [0] * 7 + [1] * 5 + [0] * 6


@pytest.mark.slow
def test_sharded_workers_give_the_same_dataset_as_one_writer(tmp_path_factory, tmp_path):
    src = state_replay(tmp_path_factory, "PickCube-v1")
    one = export_dataset([src, src], "lerobot", tmp_path / "one", workers=1)
    two = export_dataset([src, src], "lerobot", tmp_path / "two", workers=2)
    assert one.episodes == two.episodes == 4
    a, b = LeRobotSource(one.out), LeRobotSource(two.out)
    assert list(a.lengths()) == list(b.lengths())
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.actions, y.actions) and np.array_equal(x.obs[STATE], y.obs[STATE])
        assert x.record.origin == y.record.origin
    assert (
        json.loads((one.out / "meta" / "stats.json").read_text()).keys()
        == json.loads((two.out / "meta" / "stats.json").read_text()).keys()
    )
