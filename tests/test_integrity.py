"""Finite wrong values no schema check can see: demokit's outputs carry SHA-256 in their manifests, and
``demokit validate`` checks them (demokit.integrity)."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from fixture_files import PUSH, write_subset


@pytest.fixture
def split(tmp_path, run_cli):
    h5 = write_subset(PUSH, tmp_path / "in" / "trajectory.h5", [0, 1])
    rc, _, err = run_cli("subsample", h5, "--n", "2", "--seed", "0", "--out", tmp_path / "splits")
    assert rc == 0, err
    return tmp_path / "splits" / "n2-seed0" / "trajectory.h5"


def test_a_sound_output_matches_its_manifest(split, run_cli):
    rc, _, err = run_cli("validate", split)
    assert rc == 0 and "valid and matches its manifest" in err, err


def test_flipped_floats_are_found_by_the_manifest(split, run_cli):
    with h5py.File(split, "r+") as f:
        a = f["traj_1/actions"]
        a[:2] = a[:2, :] * np.float32(0.999)  # 16 finite floats changed, all within the bounds
    rc, out, err = run_cli("validate", split)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1, err
    assert f"{split}: its SHA-256 differs from the one its manifest" in lines[0], lines[0]


def test_a_file_the_manifest_lists_and_that_is_gone(split, run_cli):
    (split.parent / "manifest.json").write_text(
        (split.parent / "manifest.json")
        .read_text()
        .replace('"trajectory.json"', '"trajectory-old.json"', 1)
        .replace("/trajectory.json", "/trajectory-old.json")
    )
    rc, _, err = run_cli("validate", split)
    assert rc == 2 and "lists the output" in err and "trajectory-old.json" in err, err


def test_an_export_records_every_file_and_validate_checks_them(tmp_path, run_cli):
    import zarr
    from stand_in_data import state_obs_file

    h5 = state_obs_file(tmp_path / "in" / "trajectory.h5")
    out = tmp_path / "export.zarr"
    rc, _, err = run_cli("export", h5, "--format", "zarr", "--out", out)
    assert rc == 0, err
    rc, _, err = run_cli("validate", out)
    assert rc == 0 and "matches its manifest" in err, err
    root = zarr.open_group(str(out), mode="r+")
    action = root["data/action"]
    action[0, 0] = np.float32(action[0, 0] + 0.5)
    rc, _, err = run_cli("validate", out)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and "data/action/" in lines[0] and "differs" in lines[0], err


def test_a_deleted_file_is_not_matched_by_a_like_one_elsewhere(tmp_path, run_cli):
    """meta/.zgroup and the root .zgroup hold the same bytes: with the first deleted (and the export moved), the
    manifest check names it missing rather than matching the root one."""
    import shutil

    from stand_in_data import state_obs_file

    h5 = state_obs_file(tmp_path / "in" / "trajectory.h5")
    out = tmp_path / "export.zarr"
    rc, _, err = run_cli("export", h5, "--format", "zarr", "--out", out)
    assert rc == 0, err
    moved = tmp_path / "moved.zarr"
    shutil.move(out, moved)
    (moved / "meta" / ".zgroup").unlink()
    rc, _, err = run_cli("validate", moved)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and "meta/.zgroup, which is missing" in lines[0], err
