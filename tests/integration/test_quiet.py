"""Quiet output: no multiprocessing warnings after a command with worker processes, and an error names its
command once."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from fixture_files import PUSH, REPO, write_subset


def test_replay_with_two_workers_leaves_no_leaked_semaphores(tmp_path):
    src = write_subset(PUSH, tmp_path / "given" / "trajectory.h5", [0, 1])
    env = {**os.environ, "PYTHONPATH": str(REPO), "HF_HUB_OFFLINE": "1"}
    cmd = [sys.executable, "-m", "demokit", "replay", str(src), "-c", "pd_ee_delta_pos", "-o", "state",
           "--workers", "2", "--out", str(tmp_path / "rep")]  # fmt: skip
    # the pipe closes when the resource tracker (which prints the warning as it exits) is gone too
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "leaked" not in done.stderr and "resource_tracker" not in done.stderr, done.stderr
    assert (Path(tmp_path) / "rep" / "trajectory.h5").is_file()


def test_an_error_names_its_command_once(run_cli, tmp_path):
    rc, _, err = run_cli("replay", str(PUSH), "--out", str(tmp_path / "x"))
    assert rc == 2
    assert err.strip() == "demokit replay: error: give --control-mode and/or --obs-mode"
    rc, _, err = run_cli("info", str(tmp_path / "missing.h5"))
    assert rc == 2 and err.startswith("demokit: error: ") and err.count("demokit") == 1
