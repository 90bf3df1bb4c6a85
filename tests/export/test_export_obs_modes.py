"""ManiSkill files of any observation mode, exported as they are (no re-simulation).

The slow tests replay two PickCube fixture episodes with ManiSkill's own ``replay_trajectory`` to each obs
mode (cached in pytest's cache folder across sessions), export them to LeRobot and zarr and read them back.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from exports_helpers import CONTROL_MODE, base, state_replay
from fixture_files import FIXTURE, write_subset

from demokit.formats.lerobot.video import image_stats
from demokit.formats.maniskill.obs_fields import obs_contents, ordered_fields
from demokit.layout import ENV_STATE, STATE, Field, TaskFields
from demokit.schema import Leaf

IDS = [0, 2]
CAM = "base_camera"
CAMERA_MODES = {"rgb": False, "rgbd": True, "sensor_data": True}  # mode -> has depth
PICK_STATE = TaskFields(
    "PickCube-v1",
    tuple(
        Field(n, s)
        for n, s in [
            ("agent/qpos", 9),
            ("agent/qvel", 9),
            ("extra/is_grasped", 1),
            ("extra/tcp_pose", 7),
            ("extra/goal_pos", 3),
            ("extra/obj_pose", 7),
            ("extra/tcp_to_obj_pos", 3),
            ("extra/obj_to_goal_pos", 3),
        ]
    ),
)


def _leaf(*shape: int, dtype=np.float32) -> Leaf:
    return Leaf(tuple(shape), np.dtype(dtype))


def test_rgb_headers_name_the_fields_present_in_the_envs_order():
    obs = {  # h5py lists members alphabetically: goal_pos before tcp_pose
        "agent": {"qpos": _leaf(5, 9), "qvel": _leaf(5, 9)},
        "extra": {"goal_pos": _leaf(5, 3), "is_grasped": _leaf(5, dtype=bool), "tcp_pose": _leaf(5, 7)},
        "sensor_data": {
            CAM: {"rgb": _leaf(5, 8, 8, 3, dtype=np.uint8), "depth": _leaf(5, 8, 8, 1, dtype=np.int16)}
        },
        "sensor_param": {CAM: {"intrinsic_cv": _leaf(5, 3, 3)}},
    }
    got = obs_contents(obs)
    assert got.rgb == {CAM: (8, 8, 3)} and got.depth == {CAM: (8, 8, 1)}
    tf = ordered_fields(got.fields, PICK_STATE)
    assert [f.name for f in tf.fields] == [
        "agent/qpos",
        "agent/qvel",
        "extra/is_grasped",
        "extra/tcp_pose",
        "extra/goal_pos",
    ]
    assert tf.size == 29
    flat = obs_contents({"state": _leaf(5, 42), "sensor_data": {CAM: {"rgb": _leaf(5, 8, 8, 3)}}})
    assert flat.fields is None and flat.rgb == {CAM: (8, 8, 3)}  # split by the env's own structure


def test_image_stats_are_exact_over_every_pixel():
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 200, size=(7, 9, 11, 3), dtype=np.uint8)
    frames[..., 2] //= 3
    got = image_stats(frames)
    pixels = frames.reshape(-1, 3).astype(np.float64)
    assert np.array_equal(got["min"], pixels.min(axis=0)) and np.array_equal(got["max"], pixels.max(axis=0))
    assert np.allclose(got["mean"], pixels.mean(axis=0)) and np.allclose(got["std"], pixels.std(axis=0))
    for key, q in (("q01", 0.01), ("q10", 0.1), ("q50", 0.5), ("q90", 0.9), ("q99", 0.99)):
        assert np.allclose(got[key], np.quantile(pixels, q, axis=0)), key
    assert got["count"].tolist() == [7]


# --- real files, replayed by ManiSkill ------------------------------------------------------------------
def _replay(cache: Path, mode: str) -> Path:
    out = cache / f"trajectory.{mode}.{CONTROL_MODE}.physx_cpu.h5"
    if out.is_file() and out.with_suffix(".json").is_file():
        return out
    src = write_subset(FIXTURE["PickCube-v1"], cache / "trajectory.h5", IDS)
    cmd = [
        sys.executable, "-m", "mani_skill.trajectory.replay_trajectory", "--traj-path", str(src),
        "--save-traj", "--obs-mode", mode, "-c", CONTROL_MODE, "-b", "physx_cpu", "--count", str(len(IDS)),
    ]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True, cwd=cache)
    return out


@pytest.fixture(scope="module")
def replayed(request):
    cache = request.config.cache
    return lambda mode: _replay(cache.mkdir(f"demokit-obs-{mode}"), mode)


def _file_fields(ep) -> dict[str, np.ndarray]:
    """{field: (T, size)} of an episode's own observations (outside sensor_data/sensor_param)."""
    from demokit.episode import iter_leaves

    out = {}
    for name, a in iter_leaves(ep.obs):
        if not name.startswith(("sensor_data/", "sensor_param/")):
            a = np.asarray(a)
            out[name] = a.reshape(a.shape[0], -1)[: ep.num_steps].astype(np.float32)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["rgb", "rgbd", "sensor_data", "state_dict", "state"])
def test_each_obs_mode_exports_as_it_is(replayed, tmp_path, mode):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from demokit.export.run import export_dataset
    from demokit.formats.lerobot.read import LeRobotSource
    from demokit.formats.maniskill.read import ManiSkillSource
    from demokit.formats.zarr.read import ZarrSource

    path = replayed(mode)
    with ManiSkillSource(path) as src:
        eps = list(src.episodes())
    z = export_dataset([path], "zarr", tmp_path / "zarr")
    lr = export_dataset([path], "lerobot", tmp_path / "lerobot")
    lay = lr.layout
    names = [f.name for f in lay.tasks["PickCube-v1"].fields]
    if mode == "state":  # a flat vector: named by the env's own state_dict structure
        assert names[:2] == ["agent/qpos", "agent/qvel"] and lay.tasks["PickCube-v1"].size == 42
    else:
        own = _file_fields(eps[0])
        assert sorted(names) == sorted(own)  # exactly the fields the file holds
    if mode in CAMERA_MODES:
        assert "extra/obj_pose" not in names and {"extra/tcp_pose", "extra/goal_pos"} <= set(names)
    zsrc, lsrc = ZarrSource(z.out), LeRobotSource(lr.out)
    for ep, zb, lb in zip(eps, zsrc, lsrc, strict=True):
        T = ep.num_steps
        if mode != "state":
            for name, values in _file_fields(ep).items():
                group, sl = lay.field_slice("PickCube-v1", name)
                assert np.array_equal(zb.obs[group][:, sl], values), name
                assert np.array_equal(lb.obs[group][:, sl], values), name
        assert np.array_equal(lb.actions, ep.actions)
        cam = ep.obs["sensor_data"][CAM] if mode in CAMERA_MODES else {}
        if mode == "sensor_data":  # raw textures, turned into rgb and depth as ManiSkill's shaders do
            cam = {
                "rgb": (np.asarray(cam["Color"])[..., :3] * 255).astype(np.uint8),
                "depth": -(np.asarray(cam["Position"])[..., 2:3] * 1000).astype(np.int16),
            }
        if mode in CAMERA_MODES:
            rgb = np.asarray(cam["rgb"])[:T]
            assert np.array_equal(zb.obs[f"observation.images.{CAM}"], rgb)
            video = lb.obs[f"observation.images.{CAM}"]
            assert video.shape == rgb.shape and np.abs(video.astype(np.int16) - rgb).mean() < 8
        if CAMERA_MODES.get(mode):
            depth = np.asarray(cam["depth"])[:T]
            zd = zb.obs[f"observation.images.{CAM}_depth"]
            assert zd.dtype == np.int16 and np.array_equal(zd, depth)  # lossless
            assert np.array_equal(lb.obs[f"observation.depth.{CAM}"], depth)
    ds = LeRobotDataset(lr.manifest.parameters["repo_id"], root=lr.out, video_backend="pyav")
    assert ds.meta.total_frames == sum(e.num_steps for e in eps)
    item = ds[len(ds) - 1]
    assert tuple(item[STATE].shape) == (lay.sizes[STATE],) and tuple(item[ENV_STATE].shape) == (
        lay.sizes[ENV_STATE],
    )
    assert ds.features[ENV_STATE]["names"] == lay.dim_names(ENV_STATE)
    if mode in CAMERA_MODES:
        assert tuple(item[f"observation.images.{CAM}"].shape) == (3, 128, 128)
        stats = ds.meta.stats[f"observation.images.{CAM}"]
        assert np.asarray(stats["q50"]).shape == (3, 1, 1) and 0 < float(np.asarray(stats["mean"]).min()) < 1


@pytest.mark.slow
def test_rgb_file_in_a_union_layout_pads_the_fields_it_lacks(replayed, tmp_path_factory):
    from demokit.export.run import export_dataset

    push = state_replay(tmp_path_factory, "PushCube-v1")
    out = base(tmp_path_factory) / "rgb-union"
    r = export_dataset(
        [replayed("rgb")], "zarr", out, pad_to=["PickCube-v1", "PushCube-v1"], stats_from=[push]
    )
    lay = r.layout
    assert "extra/obj_pose" in [f.name for f in lay.tasks["PushCube-v1"].fields]
    assert "extra/obj_pose" not in [f.name for f in lay.tasks["PickCube-v1"].fields]
    group, sl = lay.field_slice("PushCube-v1", "extra/obj_pose")
    pads = lay.padded_dims("PickCube-v1", group)
    assert set(range(sl.start, sl.stop)) <= set(pads)  # PushCube's object pose: zero for the rgb file
    from demokit.formats.zarr.read import ZarrSource

    ep = next(iter(ZarrSource(r.out)))
    assert not ep.obs[ENV_STATE][:, pads].any()


@pytest.mark.slow
def test_an_rgbd_export_trains_with_depth_as_a_state_feature(replayed, tmp_path):
    """LeRobot types `observation.depth.<cam>` as STATE (any observation.* that is not an image or the
    environment state): training runs, the camera is VISUAL, depth is carried but not fed to the network."""
    import json

    from demokit.export.run import export_dataset
    from demokit.training.trainer import TrainConfig, train_policy

    export_dataset([replayed("rgbd")], "lerobot", tmp_path / "rgbd")
    r = train_policy(TrainConfig(dataset=tmp_path / "rgbd", out=tmp_path / "run", preset="small", steps=2))
    assert r.steps == 2 and r.final_loss is not None
    config = tmp_path / "run" / "lerobot" / "checkpoints" / "000002" / "pretrained_model" / "config.json"
    features = json.loads(config.read_text())["input_features"]
    assert features["observation.images.base_camera"]["type"] == "VISUAL"
    assert features["observation.depth.base_camera"] == {"type": "STATE", "shape": [128, 128, 1]}
