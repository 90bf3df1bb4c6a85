"""The command line a manifest records is passed in by whoever started the job, never read from a global:
each CLI command records its own line (two in one process included), the main job's steps record the main
job's, a library caller may give one, and without one a job records its process's own arguments."""

from __future__ import annotations

import json
import sys

from fixture_files import PUSH

import demokit.manifest
from demokit.splits import SplitGrid, subsample


def _command(folder) -> str:
    return json.loads((folder / "n3-seed0" / "manifest.json").read_text())["command"]


def test_no_module_holds_a_command_line():
    state = [k for k in vars(demokit.manifest) if "argv" in k.lower() or "cli" in k.lower()]
    assert state == []  # no _CLI_ARGV, no setter: the command travels in the requests


def test_a_library_caller_gives_the_command_or_gets_its_process_arguments(tmp_path, monkeypatch):
    subsample(PUSH, tmp_path / "given", SplitGrid.of([3], [0]), command="demokit subsample --sizes 3")
    assert _command(tmp_path / "given") == "demokit subsample --sizes 3"
    monkeypatch.setattr(sys, "argv", ["/some/machine/path/my_script.py", "--n", "3"])
    subsample(PUSH, tmp_path / "own", SplitGrid.of([3], [0]))
    assert _command(tmp_path / "own") == "demokit --n 3"  # the program is always `demokit`, never a path


def test_each_cli_command_in_one_process_records_its_own_line(tmp_path, monkeypatch, run_cli):
    monkeypatch.chdir(tmp_path)
    for name, sizes in (("a", "3"), ("b", "3,4")):
        rc, _, err = run_cli("subsample", PUSH, "--sizes", sizes, "--seeds", "0", "--out", name)
        assert rc == 0, err
        recorded = _command(tmp_path / name)
        assert recorded.startswith("demokit subsample ") and recorded.endswith(
            f"--sizes {sizes} --seeds 0 --out ."
        )
    subsample(PUSH, tmp_path / "c", SplitGrid.of([3], [0]))  # after them, nothing of theirs is left behind
    assert "--sizes" not in _command(tmp_path / "c")
