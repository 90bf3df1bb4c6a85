"""When demokit's worker pool may fork: only where allowed and no simulator was built in this process."""

from __future__ import annotations

import demokit.sim as sim
from demokit import pool


def test_fork_needs_permission_and_no_simulator(monkeypatch):
    monkeypatch.setattr(pool, "_FORK_ALLOWED", False)
    monkeypatch.setattr(sim, "ENV_BUILT", False)
    assert not pool.fork_is_safe()  # library callers spawn unless they allow fork
    pool.allow_fork(True)
    assert pool.fork_is_safe()
    monkeypatch.setattr(sim, "ENV_BUILT", True)  # make_env ran here: forked SAPIEN state hangs workers
    assert not pool.fork_is_safe()


def test_cli_allows_fork_only_for_one_command_processes(monkeypatch, run_cli):
    seen = []
    monkeypatch.setattr(pool, "allow_fork", lambda allowed=True: seen.append(allowed))
    run_cli("generate", "--help")
    run_cli("pipeline", "--help")
    assert seen == [True, False, False, False]  # set for the command, reset after it
