"""Camera observations (an rgb+state replay): LeRobot video features decoded with pyav, uint8 HWC in zarr."""

from __future__ import annotations

import numpy as np
import pytest
from exports_helpers import base, replay
from fixture_files import FIXTURE, write_subset

from demokit.export.run import export_dataset
from demokit.formats.lerobot.read import LeRobotSource
from demokit.formats.maniskill.read import ManiSkillSource
from demokit.formats.zarr.read import ZarrSource

CAM = "observation.images.base_camera"


@pytest.mark.slow
def test_rgb_replay_exports_as_video_and_uint8_arrays(tmp_path_factory):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    folder = base(tmp_path_factory) / "rgb"
    src_path = replay(
        folder, write_subset(FIXTURE["PickCube-v1"], folder / "trajectory.h5", [2]), "rgb+state", 1
    )
    src = ManiSkillSource(src_path)
    ep = next(iter(src))
    rgb = np.asarray(ep.obs["sensor_data"]["base_camera"]["rgb"])[: ep.num_steps]
    assert rgb.dtype == np.uint8 and rgb.shape[-1] == 3

    z = export_dataset([src_path], "zarr", folder / "zarr")
    back = next(iter(ZarrSource(z.out)))
    assert back.obs[CAM].dtype == np.uint8 and np.array_equal(back.obs[CAM], rgb)

    lr = export_dataset([src_path], "lerobot", folder / "lerobot")
    ds = LeRobotDataset(lr.manifest.parameters["repo_id"], root=lr.out, video_backend="pyav")
    assert ds.features[CAM]["dtype"] == "video" and tuple(ds.features[CAM]["shape"]) == rgb.shape[1:]
    item = ds[3]
    assert tuple(item[CAM].shape) == (3, *rgb.shape[1:3])
    video = next(iter(LeRobotSource(lr.out))).obs[CAM]
    assert video.shape == rgb.shape and video.dtype == np.uint8
    assert np.abs(video.astype(np.int16) - rgb).mean() < 8  # lossy video, same frames in the same order
    assert np.array_equal(next(iter(LeRobotSource(lr.out))).actions, ep.actions)
