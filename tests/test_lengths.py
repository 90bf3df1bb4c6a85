"""length_summary: the one episode-length summary behind generation, replay, info, eval and cards."""

from __future__ import annotations

import numpy as np

from demokit.lengths import length_summary


def test_summary_values():
    s = length_summary(np.array([5, 1, 4, 2]))
    assert (s.count, s.total, s.min, s.max, s.mean, s.median) == (4, 12, 1, 5, 3.0, 3.0)
    assert length_summary([3, 1, 2]).median == 2
    assert isinstance(length_summary(np.array([3, 1, 2])).max, int)


def test_pick_orders_keys_and_rounds_only_the_mean():
    s = length_summary([1, 1, 2])
    assert list(s.pick("max", "mean", "count", digits=2).items()) == [
        ("max", 2),
        ("mean", 1.33),
        ("count", 3),
    ]
    assert s.pick("mean")["mean"] == 4 / 3


def test_no_episodes():
    s = length_summary([])
    assert (s.count, s.total) == (0, 0)
    assert s.pick("min", "mean", "median", digits=3) == {"min": None, "mean": None, "median": None}
