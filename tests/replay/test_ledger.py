"""The replay ledger: per source episode, success before/after, first divergence, largest deviation, retries;
its place in the manifest; ``audit --replay`` reading it instead of simulating."""

from __future__ import annotations

import numpy as np
import pytest

from demokit.replay.ledger import DIVERGENCE_TOL_M, deviation


def _states(t: int, cube_shift_from: int | None = None, shift: float = 0.0) -> dict:
    """Env states of T+1 = ``t`` states: a cube, a table (static), a 9-joint robot (13 + 9 + 9 wide)."""
    cube = np.zeros((t, 13), np.float32)
    cube[:, 0] = np.linspace(0.0, 0.1, t)
    if cube_shift_from is not None:
        cube[cube_shift_from:, 1] += shift
    table = np.zeros((t, 13), np.float32)
    robot = np.zeros((t, 31), np.float32)
    robot[:, 13:22] = np.linspace(0.0, 1.0, t)[:, None]
    return {"actors": {"cube": cube, "table-workspace": table}, "articulations": {"panda": robot}}


def test_deviation_finds_the_first_state_past_the_tolerance():
    recorded = _states(50)
    same = deviation(recorded, _states(50))
    assert same.first_divergence_step is None and same.max_deviation_m == 0.0 and same.compared_states == 50
    moved = deviation(recorded, _states(50, 20, 0.05))
    assert moved.first_divergence_step == 20 and moved.max_deviation_step == 20
    assert moved.max_deviation_m == pytest.approx(
        0.05, abs=1e-6
    ) and moved.final_deviation_m == pytest.approx(0.05, abs=1e-6)
    small = deviation(recorded, _states(50, 10, DIVERGENCE_TOL_M / 2))
    assert small.first_divergence_step is None and small.max_deviation_m > 0


def test_deviation_ignores_static_actors_and_compares_the_shorter_length():
    recorded, replayed = _states(40), _states(44)  # the same ramps, the replay 4 steps longer
    replayed["actors"]["table-workspace"][:, :3] = 1.0  # a table is not an object: not compared
    replayed["articulations"]["panda"][:, 15] += 0.2
    d = deviation(recorded, replayed)
    assert d.compared_states == 40 and d.first_divergence_step is None
    assert d.max_deviation_m == pytest.approx(0.1 * (1 - 39 / 43), abs=1e-6) and d.max_deviation_step == 39
    assert d.final_deviation_m == 0.0  # the two ends: both cubes at x = 0.1
    assert d.max_joint_deviation_rad == pytest.approx(0.2, abs=1e-6)
    tables = [{"actors": {"table-workspace": s["actors"]["table-workspace"]}} for s in (recorded, replayed)]
    assert deviation(*tables).max_deviation_m == 0.0 and deviation(*tables).compared_states == 0
