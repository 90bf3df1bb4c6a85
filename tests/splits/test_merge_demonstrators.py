"""merge: inputs from different demonstrators merge with one warning line naming them and their numbers;
two subsets of one file do not warn; --allow-mixed-demonstrators silences it; the manifest records it all."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from fixture_files import PUSH, other_demonstrator, write_subset

from demokit.hashing import sha256_file


@pytest.fixture
def recorded_and_other(tmp_path: Path) -> tuple[Path, Path]:
    a = write_subset(PUSH, tmp_path / "recorded" / "trajectory.h5", [0, 1, 2])
    b = other_demonstrator(PUSH, tmp_path / "other" / "trajectory.h5", [3, 4])
    return a, b


def _warnings(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("demokit: warning:")]


def _demonstrators(out: Path) -> dict:
    return json.loads((out / "manifest.json").read_text())["results"]["demonstrators"]


def test_different_demonstrators_merge_with_one_warning_and_the_comparison_recorded(
    run_cli, tmp_path, recorded_and_other
):
    a, b = recorded_and_other
    rc, _, err = run_cli("merge", a, b, "--out", tmp_path / "m")
    assert rc == 0, err
    (w,) = _warnings(err)
    assert f"{a} (median 71 steps" in w and f"{b} (median 70 steps" in w
    assert "saturation 0.0%" in w and "saturation 100.0%" in w and "saturation 100 points apart" in w
    assert "step change x" in w and "--allow-mixed-demonstrators" in w  # the field shown as the flag
    assert "5 episodes from 2 files" in err
    d = _demonstrators(tmp_path / "m")
    assert d["allowed"] is False and d["warned"] is True
    assert [x["measure"] for x in d["differs"]] == ["saturation", "smoothness"]
    assert [s["episodes"] for s in d["sources"]] == [3, 2]
    assert [s["saturation"] for s in d["sources"]] == [0.0, 1.0]
    assert d["sources"][1]["action_max"][:7] == pytest.approx(
        [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973], abs=1e-4
    )


def test_the_flag_silences_the_warning_and_the_data_stays_the_same(run_cli, tmp_path, recorded_and_other):
    a, b = recorded_and_other
    rc, _, warned = run_cli("merge", a, b, "--out", tmp_path / "m1")
    rc2, _, err = run_cli("merge", a, b, "--out", tmp_path / "m2", "--allow-mixed-demonstrators")
    assert rc == rc2 == 0 and _warnings(warned) and _warnings(err) == [], err
    d = _demonstrators(tmp_path / "m2")
    assert d["allowed"] is True and d["warned"] is False
    assert [x["measure"] for x in d["differs"]] == ["saturation", "smoothness"]  # still recorded
    for name in ("trajectory.h5", "trajectory.json"):
        assert sha256_file(tmp_path / "m1" / name) == sha256_file(tmp_path / "m2" / name)


def test_two_subsets_of_one_file_do_not_warn(run_cli, tmp_path):
    a = write_subset(PUSH, tmp_path / "a" / "trajectory.h5", [0, 1, 2])
    b = write_subset(PUSH, tmp_path / "b" / "trajectory.h5", [2, 7])
    rc, _, err = run_cli("merge", a, b, "--out", tmp_path / "m")
    assert rc == 0 and _warnings(err) == [], err
    d = _demonstrators(tmp_path / "m")
    assert d["differs"] == [] and d["warned"] is False and len(d["sources"]) == 2


def test_one_input_records_no_comparison(tmp_path):
    from demokit.splits import merge

    a = write_subset(PUSH, tmp_path / "a" / "trajectory.h5", [0, 1])
    r = merge([a], tmp_path / "m")
    assert r.warnings == []
    assert "demonstrators" not in json.loads(r.manifest.read_text())["results"]


def test_the_library_returns_the_warning(tmp_path, recorded_and_other):
    from demokit.splits import merge

    r = merge(list(recorded_and_other), tmp_path / "m")
    (w,) = r.warnings
    assert "different demonstrators" in w and "`allow_mixed_demonstrators`" in w
    assert merge(list(recorded_and_other), tmp_path / "m2", allow_mixed_demonstrators=True).warnings == []
