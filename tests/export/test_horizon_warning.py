"""Episodes mostly shorter than the policy horizon (16 in the cpu preset): export, audit and card each say
so in one line, with the numbers."""

from __future__ import annotations

import pytest
from chain_data import chain
from exports_helpers import cut_copy

from demokit.training.presets import policy_horizon

STEPS = 8  # a scripted PushCube demo's length


@pytest.fixture(scope="module")
def short_file(tmp_path_factory):
    split = chain(tmp_path_factory)["split"] / "trajectory.h5"
    return cut_copy(split, tmp_path_factory.mktemp("cut") / "short" / "trajectory.h5", STEPS)


def _is_the_line(text: str) -> bool:
    return f"median episode length {STEPS} steps is shorter than the cpu preset's policy horizon 16" in text


def test_export_warns_in_one_line(short_file, run_cli, tmp_path):
    assert policy_horizon() == 16
    rc, _, err = run_cli("export", short_file, "--format", "zarr", "--out", tmp_path / "z")
    warnings = [ln for ln in err.splitlines() if ln.startswith("demokit: warning:")]
    assert rc == 0 and len(warnings) == 1 and _is_the_line(warnings[0]), err
    assert "(2 episodes, 8-8 steps): most training windows are padding" in warnings[0]
    assert _is_the_line((tmp_path / "z" / "README.md").read_text().lower())  # and its card says it


def test_audit_reports_it_once(short_file, run_cli, tmp_path):
    from demokit.audit import audit_dataset

    (f,) = audit_dataset(short_file).of("median_short")
    assert f.severity == "warning" and _is_the_line(f.message) and len(f.episodes) == 2
    rc, out, _ = run_cli("audit", short_file, "--json")
    assert rc == 0 and '"median_short"' in out


def test_no_warning_for_long_enough_episodes(tmp_path_factory):
    from demokit.audit import audit_dataset
    from demokit.export.run import export_dataset

    split = chain(tmp_path_factory)["split"] / "trajectory.h5"
    r = export_dataset([split], "zarr", tmp_path_factory.mktemp("long") / "z")
    assert r.warnings == [] and audit_dataset(split).of("median_short") == []
