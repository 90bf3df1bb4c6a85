"""The bad-input standard across commands: one line on stderr naming the file and the problem, exit 2,
no traceback, nothing at --out. Each row is a bad input a sweep of every command found mishandled."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import h5py
import pytest
from fixture_files import PUSH, write_subset


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> Path:
    """A three-episode PushCube copy, written once; each case edits its own copy of it."""
    return write_subset(PUSH, tmp_path_factory.mktemp("sweep") / "base" / "trajectory.h5", [0, 1, 2])


def _edit_json(h5: Path, fn: Callable[[dict], None]) -> None:
    js = h5.with_suffix(".json")
    meta = json.loads(js.read_text())
    fn(meta)
    js.write_text(json.dumps(meta))


def json_misses_episode(h5: Path) -> None:
    _edit_json(h5, lambda m: m.update(episodes=m["episodes"][:2]))


def json_length_changed(h5: Path) -> None:
    _edit_json(h5, lambda m: m["episodes"][1].update(elapsed_steps=m["episodes"][1]["elapsed_steps"] + 5))


def h5_misses_episode(h5: Path) -> None:
    with h5py.File(h5, "a") as f:
        del f["traj_1"]


def truncated(h5: Path) -> None:
    data = h5.read_bytes()
    h5.write_bytes(data[: len(data) // 2])


def corrupt(h5: Path) -> None:
    h5.write_bytes(b"\x00not hdf5" * 1000)


def claims_state_obs(h5: Path) -> None:
    """The .json says obs_mode state, with stand-in (T+1, 1) observations (export's checks of its options run
    before any observation is read)."""
    import numpy as np

    _edit_json(
        h5, lambda m: m["env_info"]["env_kwargs"].update(obs_mode="state", control_mode="pd_joint_pos")
    )
    with h5py.File(h5, "r+") as f:
        for name in [k for k in f if k.startswith("traj_")]:
            del f[f"{name}/obs"]
            f[f"{name}/obs"] = np.zeros((f[f"{name}/actions"].shape[0] + 1, 1), dtype=np.float32)


def broken_zarr(h5: Path) -> None:
    """Beside the trajectory, a zarr replay buffer (as demokit exports) whose data/state metadata is damaged."""
    import numpy as np
    import zarr

    z = h5.parent / "export.zarr"
    root = zarr.open_group(str(z), mode="w", zarr_format=2)
    root.create_array("meta/episode_ends", data=np.array([2, 4], dtype=np.int64))
    root.create_array("data/action", data=np.zeros((4, 3), dtype=np.float32))
    root.create_array("data/state", data=np.zeros((4, 5), dtype=np.float32))
    (z / "data" / "state" / ".zarray").write_text("{junk")


def lerobot_without_data(h5: Path) -> None:
    """Beside the trajectory, a LeRobot folder with its meta/info.json but no episode or data parquet files."""
    meta = h5.parent / "export.lerobot" / "meta"
    meta.mkdir(parents=True)
    feats = {"observation.state": [18], "observation.environment_state": [24], "action": [4]}
    info = {"codebase_version": "v3.0", "fps": 20, "features": {k: {"shape": v} for k, v in feats.items()}}
    (meta / "info.json").write_text(json.dumps(info))
    (meta / "tasks.parquet").write_bytes(b"")


# (id, edit of the input copy or None, argv with {h5} and {out}, fragments the one line must hold, out)
CASES = [
    # click usage errors were three lines (Usage / Try / Error)
    ("export-unknown-format", None, ["export", "{h5}", "--format", "parquet", "--out", "{out}"],
     ["demokit export", "--format", "'parquet'"], "{out}"),
    ("subsample-n-not-int", None, ["subsample", "{h5}", "--n", "x", "--out", "{out}"],
     ["demokit subsample", "--n", "'x'"], "{out}"),
    ("replay-workers-0", None, ["replay", "{h5}", "-c", "pd_ee_delta_pos", "--workers", "0", "--out", "{out}"],
     ["--workers", "0"], "{out}"),
    ("expert-missing-subcommand", None, ["expert", "frobnicate"], ["No such command", "frobnicate"], None),
    # subsample / merge copied from a .json that disagrees with its .h5 (--n 3 copies every episode)
    ("subsample-json-length", json_length_changed, ["subsample", "{h5}", "--n", "3", "--seed", "0", "--out", "{out}"],
     ["{h5}", "episode 1", "the .json says"], "{out}"),
    ("subsample-json-misses-episode", json_misses_episode,
     ["subsample", "{h5}", "--n", "1", "--seed", "0", "--out", "{out}"],
     ["{h5}", "traj_2 is in the .h5 but not in the .json"], "{out}"),
    ("merge-json-misses-episode", json_misses_episode, ["merge", "{h5}", "{h5}", "--out", "{out}"],
     ["{h5}", "traj_2 is in the .h5 but not in the .json"], "{out}"),
    # viz / audit read a .json that disagrees with its .h5
    ("viz-json-length", json_length_changed, ["viz", "{h5}", "--out", "{out}.rrd"],
     ["{h5}", "episode 1", "the .json says"], "{out}.rrd"),
    ("viz-json-misses-episode", json_misses_episode, ["viz", "{h5}", "--out", "{out}.rrd"],
     ["{h5}", "traj_2"], "{out}.rrd"),
    ("audit-json-length", json_length_changed, ["audit", "{h5}", "--out", "{out}.json"],
     ["{h5}", "episode 1", "the .json says"], "{out}.json"),
    ("audit-json-misses-episode", json_misses_episode, ["audit", "{h5}", "--out", "{out}.json"],
     ["{h5}", "traj_2"], "{out}.json"),
    # init registered sources it never opened, and tasks that do not exist
    ("init-unknown-env", None, ["init", "{out}", "--env", "PushCubeX-v9"],
     ["unknown ManiSkill env id 'PushCubeX-v9'"], "{out}"),
    ("init-corrupt-source", corrupt, ["init", "{out}", "--source", "{h5}"], ["{h5}", "truncated or corrupt"], "{out}"),
    ("init-truncated-source", truncated, ["init", "{out}", "--source", "{h5}"], ["{h5}", "truncated or corrupt"],
     "{out}"),
    ("init-source-h5-misses-episode", h5_misses_episode, ["init", "{out}", "--source", "{h5}"],
     ["{h5}", "episode 1", "no group traj_1"], "{out}"),
    ("init-source-json-length", json_length_changed, ["init", "{out}", "--source", "{h5}"],
     ["{h5}", "episode 1"], "{out}"),
    # export ignored --task ENV=TEXT for an env that is not in the export
    ("export-task-unknown-env", claims_state_obs,
     ["export", "{h5}", "--format", "zarr", "--task", "PushCubeX-v9=push", "--out", "{out}"],
     ["--task PushCubeX-v9", "not a task of this export"], "{out}"),
    # a damaged zarr export: tracebacks from zarr (JSONDecodeError, blosc RuntimeError); card rendered it
    ("viz-broken-zarr", broken_zarr, ["viz", "{dir}/export.zarr", "--out", "{out}.rrd"],
     ["export.zarr", "unreadable zarr store"], "{out}.rrd"),
    ("audit-broken-zarr", broken_zarr, ["audit", "{dir}/export.zarr", "--out", "{out}.json"],
     ["export.zarr", "unreadable zarr store"], "{out}.json"),
    ("card-broken-zarr", broken_zarr, ["card", "{dir}/export.zarr", "--out", "{out}.md"],
     ["export.zarr", "unreadable zarr store"], "{out}.md"),
    # layout --out replaced an existing file without --force
    ("layout-existing-out", None, ["layout", "PushCube-v1", "--out", "{h5}"], ["{h5}", "already exists"], None),
    # SB3's AssertionError traceback on a batch of 1; viz --serve on an impossible port served anyway
    ("expert-batch-size-1", None,
     ["expert", "train", "--env", "PushCube-v1", "--timesteps", "10", "--batch-size", "1", "--out", "{out}"],
     ["--batch-size", "at least 2"], "{out}"),
    ("viz-impossible-port", None, ["viz", "{h5}", "--serve", "--web-port", "-1"], ["--web-port", "-1"], None),
    # an incomplete LeRobot folder: LeRobot asked the Hub for the missing files ("Cannot reach huggingface.co")
    ("viz-lerobot-without-data", lerobot_without_data, ["viz", "{dir}/export.lerobot", "--out", "{out}.rrd"],
     ["export.lerobot", "incomplete LeRobot dataset (no meta/episodes/*.parquet)"], "{out}.rrd"),
    ("train-lerobot-without-data", lerobot_without_data,
     ["train", "--dataset", "{dir}/export.lerobot", "--steps", "1", "--out", "{out}"],
     ["export.lerobot", "incomplete LeRobot dataset"], "{out}"),
    # a negative seed reached LeRobot (ValueError traceback in eval, a failed lerobot-train in train)
    ("train-negative-seed", None, ["train", "--dataset", "{dir}", "--steps", "1", "--seed", "-1", "--out", "{out}"],
     ["--seed -1", "between 0 and 4294967295"], "{out}"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("edit", "argv", "fragments", "out"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_bad_input_is_one_line_and_writes_nothing(base, tmp_path, run_cli, edit, argv, fragments, out):
    h5 = tmp_path / "in" / "trajectory.h5"
    shutil.copytree(base.parent, h5.parent)
    if edit is not None:
        edit(h5)
    fill = {"h5": str(h5), "dir": str(h5.parent), "out": str(tmp_path / "out")}
    rc, stdout, err = run_cli(*[a.format(**fill) for a in argv])
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, (rc, stdout, err)
    assert len(lines) == 1 and "Traceback" not in err, err
    for frag in fragments:
        assert frag.format(**fill) in lines[0], lines[0]
    if out is not None:
        assert not Path(out.format(**fill)).exists()


def test_eval_and_generate_seeds_are_checked_where_they_are_drawn():
    from demokit.errors import BadInput
    from demokit.seeds import MAX_SEED, eval_seeds, take_seeds

    with pytest.raises(BadInput, match=r"`seed` -1: reset seeds must be between 0 and 4294967295"):
        eval_seeds(3, start=-1)
    with pytest.raises(BadInput, match="pass 4294967295"):
        take_seeds(MAX_SEED - 1, 3)
    assert take_seeds(MAX_SEED - 2, 3) == [MAX_SEED - 2, MAX_SEED - 1, MAX_SEED]
