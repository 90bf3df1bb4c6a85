"""Slow generate checks in real processes: 2 workers, ManiSkill's replay CLI, a SIGTERM to the CLI."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time

import pytest
from test_generate import ENV, SEED, N, _sha, push_gen  # noqa: F401  (module fixture)

from demokit.formats.maniskill.validate import validate

pytestmark = pytest.mark.slow


def test_two_workers_give_byte_identical_files(push_gen, tmp_path):  # noqa: F811
    from demokit.experts.generate import GenerationRequest, RunOptions, generate_demos

    out = tmp_path / "w2"
    res = generate_demos(
        GenerationRequest(ENV, "scripted", N, SEED, keep_failed=True),
        out,
        RunOptions(workers=2, progress=False),
    )
    assert res.successes == N
    assert _sha(out) == _sha(push_gen)


def test_maniskill_replay_cli_replays_generated_file(push_gen, tmp_path):  # noqa: F811
    import shutil

    copy = tmp_path / "trajectory.h5"
    shutil.copy(push_gen / "trajectory.h5", copy)
    shutil.copy(push_gen / "trajectory.json", copy.with_suffix(".json"))
    cmd = [sys.executable, "-m", "mani_skill.trajectory.replay_trajectory", "--traj-path", str(copy)]
    cmd += ["--save-traj", "--obs-mode", "state", "-b", "physx_cpu"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    eps = json.loads((tmp_path / "trajectory.state.pd_ee_delta_pos.physx_cpu.json").read_text())["episodes"]
    assert len(eps) == N and all(e["success"] for e in eps)


def test_sigterm_to_the_cli_then_resume_gives_the_uninterrupted_file(push_gen, tmp_path, run_cli):  # noqa: F811
    out = tmp_path / "push"
    cmd = [sys.executable, "-m", "demokit", "generate", "--env", ENV, "--expert", "scripted"]
    cmd += ["--n", str(N), "--seed", str(SEED), "--keep-failed", "--out", str(out)]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, env={**os.environ, "DEMOKIT_PROGRESS": "1"})
    seen = bytearray()

    def read() -> None:
        while chunk := proc.stderr.read1(4096):
            seen.extend(chunk)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    deadline = time.time() + 300
    while not re.search(rf"ok [1-9]\d*/{N}".encode(), seen) and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    rc = proc.wait(timeout=120)
    reader.join(timeout=10)
    assert rc == 143, bytes(seen).decode(errors="replace")[-2000:]
    assert "--resume" in bytes(seen).decode(errors="replace")
    assert validate(out / "trajectory.h5") == []
    kept = json.loads((out / "trajectory.json").read_text())["episodes"]
    assert 1 <= len(kept) < N
    rc, _, err = run_cli("generate", "--resume", "--out", out)
    assert rc == 0, err
    assert _sha(out) == _sha(push_gen)
