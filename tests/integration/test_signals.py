"""Signals and children (demokit/children.py): a SIGTERM or SIGINT sent to the main process only (as a
scheduler sends it), or a SIGKILL, ends every process of the run within 5 s; a signal is a clean abort
(``demokit: aborted``, 128 + the signal, no temporary sibling), and a rerun gives the uninterrupted bytes.

Each command runs in a session of its own, so "the run's processes" are the session's (their parents die
first, so a walk down from the main process would miss the orphans this guards against)."""

from __future__ import annotations

import dataclasses
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fixture_files import REPO
from trainkit_data import lerobot_export, state_replay, trained_run

from demokit import children

EPOCH = "1700000000"


def session_processes(sid: int) -> list[tuple[int, str]]:
    """(pid, command line) of every live (not zombie) process of session ``sid``, from /proc."""
    found = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
            cmd = Path(f"/proc/{d}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        state, _ppid, _pgrp, session = stat[stat.rindex(")") + 2 :].split()[:4]
        if int(session) == sid and state not in ("Z", "X"):
            found.append((int(d), cmd))
    return found


class Run:
    """``demokit ARGS`` in a session of its own, stderr in a file."""

    def __init__(self, tmp: Path, *args: object, cwd: Path | None = None):
        env = {
            **os.environ,
            "HF_HUB_OFFLINE": "1",
            "DEMOKIT_TORCH_THREADS": "1",
            "PYTHONPATH": str(REPO),
            "SOURCE_DATE_EPOCH": EPOCH,
        }
        self.err_path = tmp / f"stderr-{time.monotonic_ns()}.txt"
        with self.err_path.open("w") as err:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "demokit", *map(str, args)],
                cwd=cwd or REPO,
                env=env,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=err,
                start_new_session=True,
            )

    def processes(self) -> list[tuple[int, str]]:
        return session_processes(self.proc.pid)

    def wait_for(self, what: str | tuple[str, ...], count: int = 1, timeout: float = 180) -> None:
        """Until ``count`` processes of the run besides the main one have ``what`` (or one of them) in their
        command line."""
        marks = (what,) if isinstance(what, str) else what
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                pytest.fail(f"the command ended first (exit {self.proc.returncode}): {self.stderr()[-2000:]}")
            kids = [c for p, c in self.processes() if p != self.proc.pid and any(m in c for m in marks)]
            if len(kids) >= count:
                return
            time.sleep(0.05)
        pytest.fail(f"no {count} x {what!r} after {timeout} s: {self.processes()}")

    def stop(self, sig: int) -> int:
        """Send ``sig`` to the main process only; its exit status; then no process of the run may live 5 s
        after the signal."""
        os.kill(self.proc.pid, sig)
        sent = time.monotonic()
        rc = self.proc.wait(timeout=60)
        while self.processes() and time.monotonic() < sent + 5:
            time.sleep(0.1)
        assert self.processes() == [], f"alive 5 s after {signal.Signals(sig).name}: {self.processes()}"
        return rc

    def stderr(self) -> str:
        return self.err_path.read_text()

    def kill(self) -> None:
        """Clean up after a failed test: the whole session."""
        for pid, _ in self.processes():
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


@pytest.fixture
def start(tmp_path):
    runs: list[Run] = []

    def _start(*args: object, cwd: Path | None = None) -> Run:
        runs.append(Run(tmp_path, *args, cwd=cwd))
        return runs[-1]

    yield _start
    for r in runs:
        r.kill()


def temporaries(folder: Path) -> list[Path]:
    return sorted(folder.rglob(".*.tmp-*"))


def assert_aborted(run: Run, rc: int, sig: int) -> None:
    err = run.stderr()
    assert rc == 128 + sig, err
    assert err.strip().splitlines()[-1] == "demokit: aborted", err
    assert "Traceback" not in err and err.count("demokit:") == 1, err


# --- the commands ----------------------------------------------------------------------------------------
def test_sigterm_to_train_ends_the_trainer_and_removes_the_sibling(tmp_path_factory, tmp_path, start):
    out = tmp_path / "run"
    run = start("train", "--dataset", lerobot_export(tmp_path_factory, "PickCube-v1"), "--out", out,
                "--preset", "small", "--steps", "5000")  # fmt: skip
    run.wait_for("demokit.training.lerobot_entry")
    assert temporaries(tmp_path)
    assert_aborted(run, run.stop(signal.SIGTERM), signal.SIGTERM)
    assert not out.exists() and temporaries(tmp_path) == []


def test_sigkill_of_train_kills_the_trainer(tmp_path_factory, tmp_path, start):
    """Nothing runs in a SIGKILLed process: the trainer dies by its parent-death signal."""
    run = start("train", "--dataset", lerobot_export(tmp_path_factory, "PickCube-v1"), "--out",
                tmp_path / "run", "--preset", "small", "--steps", "5000")  # fmt: skip
    run.wait_for("demokit.training.lerobot_entry")
    assert run.stop(signal.SIGKILL) == -signal.SIGKILL


def test_sigkill_of_train_kills_the_trainers_dataloader_workers(tmp_path_factory, tmp_path, start):
    """The trainer's own children (DataLoader workers, forked by PyTorch, not by demokit) die with it."""
    run = start("train", "--dataset", lerobot_export(tmp_path_factory, "PickCube-v1"), "--out",
                tmp_path / "run", "--preset", "small", "--steps", "5000", "--", "--num_workers=2")  # fmt: skip
    run.wait_for("demokit.training.lerobot_entry", count=3)  # the trainer and its two workers
    assert run.stop(signal.SIGKILL) == -signal.SIGKILL


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_stopped_eval_ends_its_env_workers(sig, tmp_path_factory, tmp_path, start):
    policy = trained_run(tmp_path_factory)
    args = ["--envs", "2", "--episodes", "40", "--record", tmp_path / "rec", "--out", tmp_path / "r.json"]
    run = start("eval", "--policy", policy, "--env", "PickCube-v1", *args)
    # the two env workers: forked (the main's command line), or spawned where the main built an env itself
    # first (the env facts of a cold cache: demokit.pool forks no process holding a simulator)
    run.wait_for(("demokit eval", "multiprocessing.spawn"), count=2)
    rc = run.stop(sig)
    if sig == signal.SIGKILL:
        assert rc == -sig
        return
    assert_aborted(run, rc, sig)
    assert temporaries(tmp_path) == [] and not (tmp_path / "rec").exists()


def _pipeline_workspace(factory, root: Path) -> Path:
    """A main-job workspace whose demos are in place (two replayed episodes per task), so ``--only train``
    cuts, exports and trains at once."""
    from demokit.pipeline import CONTROL_MODE, GENERATED, OBS_MODE, TASKS
    from demokit.workspace_init import init_workspace

    ws = init_workspace(root, list(TASKS), [], force=True)
    ws.defaults = dataclasses.replace(ws.defaults, control_mode=CONTROL_MODE, obs_mode=OBS_MODE)
    ws.save()
    for env in TASKS:
        h5 = state_replay(factory, env)
        folder = ws.demo_dir(env, GENERATED)
        folder.mkdir(parents=True)
        shutil.copy(h5, folder / "trajectory.h5")
        shutil.copy(h5.with_suffix(".json"), folder / "trajectory.json")
    return root


def test_sigint_to_the_pipeline_while_it_trains_ends_the_trainer(tmp_path_factory, tmp_path, start):
    """The reported case: ``kill -INT`` to ``demokit pipeline`` (not Ctrl-C, which reaches the group)."""
    ws = _pipeline_workspace(tmp_path_factory, tmp_path / "ws")
    only = ["--only", "train-data", "--only", "train"]  # train reads the training export train-data makes
    run = start("pipeline", "--workspace", ws, "--tiny", "--train-steps", "5000", *only)
    run.wait_for("demokit.training.lerobot_entry")
    assert_aborted(run, run.stop(signal.SIGINT), signal.SIGINT)
    assert temporaries(ws) == [] and not (ws / "runs" / "train-PickCube-v1").exists()


def test_sigterm_to_a_study_ends_both_jobs_and_starts_no_other(tmp_path_factory, tmp_path, start):
    (tmp_path / "ex" / "PickCube-v1").mkdir(parents=True)
    (tmp_path / "ex" / "PickCube-v1" / "n2").symlink_to(lerobot_export(tmp_path_factory, "PickCube-v1"))
    config = tmp_path / "study.toml"
    config.write_text(
        "[study]\nsteps = 5000\neval_every = 2500\neval_episodes = 1\nmax_episode_steps = 3\n"
        "seeds = [0, 1, 2]\njobs = 2\n[datasets]\ntemplate = 'ex/{task}/n{size}'\n"
        "[grid]\ntargets = ['PickCube-v1']\ntarget_sizes = [2]\nmodes = ['scratch']\n"
    )
    out = tmp_path / "out"
    run = start("study", "--config", config, "--out", out)
    run.wait_for("demokit.training.lerobot_entry", count=2)  # two runs train at once, in threads
    assert_aborted(run, run.stop(signal.SIGTERM), signal.SIGTERM)
    err = run.stderr()
    assert "seed2" not in err and "FAILED" not in err, err  # the third run never starts
    assert temporaries(out) == [] and list(out.glob("stages/*")) == []


def test_sigterm_in_the_middle_of_an_export_then_a_rerun_gives_the_same_bytes(
    tmp_path_factory, tmp_path, start, run_cli, monkeypatch
):
    from test_determinism import tree

    args = ["export", state_replay(tmp_path_factory, "PickCube-v1"), "--format", "lerobot", "--workers", "2"]
    args += ["--out", "out"]
    monkeypatch.setenv("SOURCE_DATE_EPOCH", EPOCH)
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli(*args)
    assert rc == 0, err
    shutil.move(tmp_path / "out", tmp_path / "uninterrupted")
    run = start(*args, cwd=tmp_path)
    run.wait_for("demokit export", count=2)  # its two shard writers (forked) write into the sibling
    assert temporaries(tmp_path)
    assert_aborted(run, run.stop(signal.SIGTERM), signal.SIGTERM)
    assert temporaries(tmp_path) == [] and not (tmp_path / "out").exists()
    rc, _, err = run_cli(*args)
    assert rc == 0, err
    assert tree(tmp_path / "out") == tree(tmp_path / "uninterrupted")


# --- the mechanism ---------------------------------------------------------------------------------------
def test_a_child_whose_parent_is_gone_ends_at_once(tmp_path):
    """The parent died between fork and ``die_with_parent``: the child does not run on."""
    code = "import sys; from demokit.children import die_with_parent; die_with_parent(1 << 30); print('ran')"
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert p.returncode == -signal.SIGKILL and "ran" not in p.stdout


def test_no_child_starts_once_the_run_is_stopped(monkeypatch):
    monkeypatch.setattr(children, "_stopped", signal.SIGTERM)
    with pytest.raises(children.Interrupted) as e:
        children.run([sys.executable, "-c", "pass"])
    assert e.value.exit_code == 143 and children.exit_code(RuntimeError()) == 143


def test_a_timeout_kills_the_childs_whole_group(tmp_path):
    """``run``'s child and what it started, in the child's own process group, end together."""
    pid_file = tmp_path / "grandchild"
    code = (
        "import pathlib, subprocess, sys, time\n"
        "p = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])\n"
        f"pathlib.Path({str(pid_file)!r}).write_text(str(p.pid))\n"
        "time.sleep(60)\n"
    )
    with pytest.raises(subprocess.TimeoutExpired):
        children.run([sys.executable, "-c", code], timeout=3)
    assert children._live == set()
    grandchild = int(pid_file.read_text())
    deadline = time.monotonic() + 5
    while _alive(grandchild) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(grandchild)


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2] not in "ZX"


STARTERS = ("subprocess.run(", "subprocess.Popen(", "subprocess.call(", "subprocess.check_", "os.fork(")
MP_STARTERS = (".Pool(", ".Process(", "SubprocVecEnv(")
DIES_WITH_PARENT = {"pool.py", "evaluation/envpool.py", "experts/ppo_env.py"}  # each worker's first call


def test_every_process_starter_goes_through_children():
    """A new place that starts a process uses demokit.children (or a worker that calls die_with_parent)."""
    package = REPO / "demokit"
    found = {}
    for path in package.rglob("*.py"):
        rel = path.relative_to(package).as_posix()
        text = path.read_text()
        if rel != "children.py" and any(s in text for s in STARTERS):
            found[rel] = "subprocess"
        if any(s in text for s in MP_STARTERS) and (
            rel not in DIES_WITH_PARENT or "die_with_parent" not in text
        ):
            found[rel] = "worker without die_with_parent"
    assert found == {}
