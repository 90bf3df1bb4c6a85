"""export --mix: a target from another demonstrator than its base warns once, naming both and their numbers;
two subsets of one file do not; --allow-mixed-demonstrators silences it; the manifest records the comparison,
and the exported data is the same with or without the flag."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from fixture_files import other_demonstrator, write_subset

from demokit.hashing import sha256_file


@pytest.fixture(scope="module")
def base_and_other(state_obs, tmp_path_factory) -> tuple[Path, Path]:
    """Two PushCube episodes with state observations, and their copy commanded by another demonstrator."""
    folder = tmp_path_factory.mktemp("demonstrators")
    return state_obs, other_demonstrator(state_obs, folder / "other" / "trajectory.h5", [0, 1])


def _export(run_cli, paths, out: Path, *flags) -> tuple[list[str], dict | None]:
    """(the warning lines, the manifest's demonstrator comparison) of a zarr export of ``paths`` mixed 50/50."""
    rc, _, err = run_cli("export", *paths, "--format", "zarr", "--mix", "0.5", "--out", out, *flags)
    assert rc == 0, err
    warned = [line for line in err.splitlines() if line.startswith("demokit: warning:")]
    return warned, json.loads((out / "manifest.json").read_text())["results"].get("demonstrators")


def test_a_target_from_another_demonstrator_warns_once_and_is_recorded(run_cli, tmp_path, base_and_other):
    base, other = base_and_other
    warned, d = _export(run_cli, [base, other], tmp_path / "mixed")
    mixed = [w for w in warned if "different demonstrators" in w]
    assert len(mixed) == 1, warned
    w = mixed[0]
    assert f"{base} (median" in w and f"{other} (median" in w
    assert "saturation 100.0%" in w and "saturation 100 points apart (over 10)" in w
    assert "--allow-mixed-demonstrators" in w
    assert d is not None and d["allowed"] is False and d["warned"] is True
    assert {x["measure"] for x in d["differs"]} >= {"saturation", "smoothness", "action_range"}
    assert [s["saturation"] for s in d["sources"]][1] == 1.0
    assert d["sources"][1]["action_min"][:3] == [-1.0, -1.0, -1.0]


def test_the_flag_silences_it_and_the_data_is_the_same(run_cli, tmp_path, base_and_other):
    paths = list(base_and_other)
    _export(run_cli, paths, tmp_path / "warned")
    warned, d = _export(run_cli, paths, tmp_path / "allowed", "--allow-mixed-demonstrators")
    assert not [w for w in warned if "demonstrators" in w], warned
    assert d is not None and d["allowed"] is True and d["warned"] is False and d["differs"]
    data = sorted(p.relative_to(tmp_path / "warned") for p in (tmp_path / "warned").rglob("*") if p.is_file())
    data = [p for p in data if p.name not in ("manifest.json", "README.md")]
    assert data, "no data files"
    for p in data:
        assert sha256_file(tmp_path / "warned" / p) == sha256_file(tmp_path / "allowed" / p), p


def test_two_subsets_of_one_file_do_not_warn(run_cli, tmp_path, state_obs):
    a = write_subset(state_obs, tmp_path / "a" / "trajectory.h5", [0])
    b = write_subset(state_obs, tmp_path / "b" / "trajectory.h5", [1])
    warned, d = _export(run_cli, [a, b], tmp_path / "out")
    assert not [w for w in warned if "demonstrators" in w], warned
    assert d is not None and d["differs"] == [] and [s["episodes"] for s in d["sources"]] == [1, 1]


def test_one_input_records_no_comparison(run_cli, tmp_path, state_obs):
    rc, _, err = run_cli("export", state_obs, "--format", "zarr", "--out", tmp_path / "one")
    assert rc == 0, err
    assert "demonstrators" not in json.loads((tmp_path / "one" / "manifest.json").read_text())["results"]
