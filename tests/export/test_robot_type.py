"""``meta/info.json``'s ``robot_type``: the robot of the exported episodes, read through LeRobot's own API."""

from __future__ import annotations

import types

from chain_data import chain

from demokit.export.plan import robot_type


def test_lerobot_reads_the_robot_of_an_export(tmp_path_factory):
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    root = chain(tmp_path_factory)["lerobot"]
    assert LeRobotDatasetMetadata("demokit/lerobot", root=root).robot_type == "panda"


def test_a_files_own_robot_comes_before_the_envs_default():
    def src(env_kwargs):
        return types.SimpleNamespace(env_id="PushCube-v1", env_kwargs=env_kwargs)

    assert robot_type([src({})]) == "panda"
    assert robot_type([src({"robot_uids": "fetch"})]) == "fetch"
    assert robot_type([src({}), src({"robot_uids": "fetch"}), src({})]) == "panda,fetch"
