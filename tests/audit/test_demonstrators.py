"""demokit.audit.demonstrators: each number on arrays whose answer is known, each threshold crossed and not,
subsets of one file alike, another demonstrator's copy told apart."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from fixture_files import PICK, PUSH, other_demonstrator, write_subset

import demokit.audit.demonstrators as D
from demokit.action_spec import ActionSpec
from demokit.formats.maniskill.read import ManiSkillSource

# a pd_ee_delta_pos-like controller: three arm dimensions in [-1, 1], the gripper last
SPEC = ActionSpec(
    "PushCube-v1", "pd_ee_delta_pos", (-1.0,) * 4, (1.0,) * 4, (("arm", 0, 3), ("gripper", 3, 4))
)


def _episode(t: int, arm: float = 0.0, grip: float = -1.0) -> np.ndarray:
    a = np.full((t, 4), arm)
    a[:, 3] = grip
    return a


def test_numbers_of_known_arrays():
    ramp = _episode(11)
    ramp[:, 0] = np.linspace(0.0, 0.5, 11)  # 10 steps of 0.05: 0.025 of the range of 2 each
    at_bound = _episode(4, arm=1.0)
    s = D.demonstrator_stats("x", "PushCube-v1", [ramp, _episode(30), at_bound], SPEC)
    assert s.episodes == 3 and s.median_length == 11
    assert s.action_min == (0.0, 0.0, 0.0, -1.0) and s.action_max == (1.0, 1.0, 1.0, -1.0)
    assert s.arm_dims == (0, 1, 2) and s.scale == (2.0,) * 4 and s.commanded_moves
    assert s.saturation == pytest.approx(12 / (45 * 3))  # the 4 frames x 3 arm dims of the last episode
    # only the ramp's steps move (0.05 over a range of 2, in one of 3 dims); no step crosses an episode's end,
    # where the arm jumps from 0 to 1
    assert s.smoothness == pytest.approx(10 * 0.025 / (42 * 3))


def test_the_gripper_is_not_counted_as_saturated_and_no_bounds_give_no_saturation():
    toggling = _episode(10)
    toggling[::2, 3] = 1.0  # open, closed, open...: at a bound each step, by design
    s = D.demonstrator_stats("x", "PushCube-v1", [toggling], SPEC)
    assert s.saturation == 0.0 and s.smoothness == 0.0
    free = D.demonstrator_stats("x", "PushCube-v1", [toggling], None)
    assert free.saturation is None and not free.commanded_moves and free.arm_dims == (0, 1, 2, 3)
    assert D.demonstrator_stats("x", "PushCube-v1", [], SPEC).smoothness is None


def _stats(**kw) -> D.DemonstratorStats:
    base = D.demonstrator_stats("a", "PushCube-v1", [_episode(60, arm=0.1)], SPEC)
    return dataclasses.replace(base, **kw)


@pytest.mark.parametrize(
    ("measure", "near", "far"),
    [
        ("median_length", {"median_length": 60 * D.LENGTH_RATIO}, {"median_length": 60 * D.LENGTH_RATIO + 1}),
        (
            "action_range",
            {"action_max": (0.1 + 2 * D.RANGE_SHIFT - 0.01, 0.1, 0.1, -1.0)},
            {"action_max": (0.1 + 2 * D.RANGE_SHIFT + 0.01, 0.1, 0.1, -1.0)},
        ),
        ("saturation", {"saturation": D.SATURATION_GAP - 0.01}, {"saturation": D.SATURATION_GAP + 0.01}),
        (
            "smoothness",
            {"smoothness": D.SMOOTHNESS_FLOOR * D.SMOOTHNESS_RATIO},
            {"smoothness": D.SMOOTHNESS_FLOOR * D.SMOOTHNESS_RATIO * 1.05},
        ),
    ],
)
def test_each_measure_differs_past_its_threshold_only(measure, near, far):
    a = _stats(smoothness=D.SMOOTHNESS_FLOOR / 2)  # under the floor: counts as the floor
    assert D.compare([a, dataclasses.replace(a, source="b", **near)]).differences == ()
    c = D.compare([a, dataclasses.replace(a, source="b", **far)])
    assert [d.measure for d in c.differences] == [measure]
    assert c.differences[0].sources == ("a", "b") and c.differences[0].threshold == D.THRESHOLDS[measure]


def test_the_range_of_absolute_targets_is_not_compared():
    a = _stats(commanded_moves=False)
    b = dataclasses.replace(a, source="b", action_max=(1.0, 1.0, 1.0, -1.0))
    assert D.compare([a, b]).differences == ()


def test_warning_names_the_sources_and_numbers_and_allowing_silences_it():
    a = _stats(saturation=0.0)
    b = dataclasses.replace(a, source="b.h5", median_length=9.0, saturation=0.5)
    c = D.compare([a, b])
    w = c.warning()
    assert w is not None and "\n" not in w
    assert "a (median 60 steps" in w and "b.h5 (median 9 steps" in w and "saturation 50.0%" in w
    assert "median length x6.7 (over x2)" in w and "saturation 50 points apart (over 10)" in w
    assert "`allow_mixed_demonstrators`" in w
    allowed = D.compare([a, b], allowed=True)
    assert allowed.warning() is None and allowed.differences == c.differences
    d = allowed.to_dict()
    assert d["allowed"] is True and d["warned"] is False and d["thresholds"] == D.THRESHOLDS
    assert [x["measure"] for x in d["differs"]] == ["median_length", "saturation"]
    assert [x["source"] for x in d["sources"]] == ["a", "b.h5"]


def test_sources_of_different_envs_are_not_compared():
    a = _stats()
    b = dataclasses.replace(a, source="b", env_id="PickCube-v1", median_length=5.0, saturation=0.9)
    assert D.compare([a, b]).differences == ()


def test_stats_round_trip_through_a_dict():
    s = D.demonstrator_stats("x", "PushCube-v1", [_episode(5, arm=1.0)], SPEC)
    assert D.DemonstratorStats.from_dict(s.to_dict()) == s


def test_subsets_of_one_recorded_file_are_alike(tmp_path):
    for src in (PUSH, PICK):
        a = write_subset(src, tmp_path / src.parent.parent.name / "a" / "trajectory.h5", [0, 1, 2, 3])
        b = write_subset(src, tmp_path / src.parent.parent.name / "b" / "trajectory.h5", [4, 5, 6, 7, 8])
        with ManiSkillSource(a) as sa, ManiSkillSource(b) as sb:
            c = D.compare_sources([sa, sb])
        assert c is not None and c.differences == (), c.warning()


def test_another_demonstrators_copy_differs_in_saturation_and_smoothness(tmp_path):
    a = write_subset(PUSH, tmp_path / "a" / "trajectory.h5", [0, 1, 2])
    b = other_demonstrator(PUSH, tmp_path / "b" / "trajectory.h5", [0, 1, 2])
    with ManiSkillSource(a) as sa, ManiSkillSource(b) as sb:
        assert D.compare_sources([sa]) is None
        c = D.compare_sources([sa, sb])
    assert c is not None and [d.measure for d in c.differences] == ["saturation", "smoothness"]
    ours, theirs = c.sources
    assert ours.saturation == 0.0 and theirs.saturation == 1.0
    assert theirs.smoothness == pytest.approx(1.0) and ours.smoothness < 0.01
    assert ours.median_length == theirs.median_length == 71
