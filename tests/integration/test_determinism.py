"""Two runs of a command give the same bytes, whole folders included: every timestamp demokit writes
honours SOURCE_DATE_EPOCH (the reproducible-builds convention)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

EPOCH = 1700000000  # 2023-11-14T22:13:20+00:00


def tree(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    from stand_in_data import state_obs_file

    return state_obs_file(tmp_path_factory.mktemp("det") / "in" / "trajectory.h5")


COMMANDS = {
    "subsample": ["subsample", "{h5}", "--sizes", "2,3", "--seeds", "0-1", "--val", "1", "--out", "{out}"],
    "merge": ["merge", "{h5}", "{h5}", "--out", "{out}"],
    "export-zarr": ["export", "{h5}", "--format", "zarr", "--out", "{out}"],
    "export-lerobot": ["export", "{h5}", "--format", "lerobot", "--out", "{out}"],
}


@pytest.mark.parametrize("command", list(COMMANDS))
def test_two_runs_write_the_same_bytes(command, source, tmp_path, run_cli, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", str(EPOCH))
    monkeypatch.chdir(tmp_path)
    out = Path("out")
    runs = []
    for i in range(2):
        rc, _, err = run_cli(*[a.format(h5=source, out=out) for a in COMMANDS[command]])
        assert rc == 0, err
        runs.append(tree(out))
        shutil.move(out, f"run{i}")
    assert runs[0].keys() == runs[1].keys()
    assert [k for k in runs[0] if runs[0][k] != runs[1][k]] == []
    stamps = {json.loads(v)["created_at"] for k, v in runs[0].items() if k.endswith("manifest.json")}
    assert stamps == {"2023-11-14T22:13:20+00:00"}


def test_a_malformed_epoch_is_refused(source, tmp_path, run_cli, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "yesterday")
    rc, _, err = run_cli("merge", source, source, "--out", tmp_path / "out")
    assert rc == 2 and err.count("\n") == 1 and "SOURCE_DATE_EPOCH 'yesterday'" in err, err
    assert not (tmp_path / "out").exists()
