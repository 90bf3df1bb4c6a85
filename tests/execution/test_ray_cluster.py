"""The ray executor on a real two-node cluster (``ray_cluster``): the same bytes as the local pool for replay,
generate and a LeRobot export with shards; a worker SIGKILLed mid-replay is retried to the same bytes with
nothing half-written; a driver stopped mid-generate resumes to the same bytes; storage a node cannot see stops
the run before any work, in one line."""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

import pytest
from fixture_files import PUSH, write_subset

from demokit.execution import ExecutorSpec, MapOptions, executor_for
from demokit.hashing import sha256_file

RAY = ExecutorSpec("ray")
TARGET = "pd_ee_delta_pos"
LEDGER = "replay_ledger.json"  # beside every replay output
TRAJECTORY = ("trajectory.h5", "trajectory.json")
GENERATED = (*TRAJECTORY, "failed/trajectory.h5", "failed/trajectory.json")
LEROBOT = ("data/**/*.parquet", "meta/info.json", "meta/stats.json", "meta/tasks.parquet",
           "meta/episodes/**/*.parquet")  # fmt: skip


def _hashes(folder: Path, patterns) -> dict[str, str]:
    files = sorted({p for pat in patterns for p in folder.glob(pat) if p.is_file()})
    assert files, f"no data files in {folder}"
    return {str(p.relative_to(folder)): sha256_file(p) for p in files}


def _leftovers(parent: Path) -> list[str]:
    """Temporary siblings, shard folders and probes a run left beside its outputs."""
    return sorted(p.name for p in parent.iterdir() if p.name.startswith("."))


def _node_of(seconds: float) -> str:
    import ray

    time.sleep(seconds)
    return ray.get_runtime_context().get_node_id()


def test_tasks_run_on_both_nodes_in_task_order(ray_cluster):
    import ray.cloudpickle

    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import the tests
    ex = executor_for(RAY)
    seen: list[int] = []
    nodes = list(ex.map(_node_of, [1.0, 1.0, 0.0], MapOptions(workers=2, on_done=seen.append)))
    assert len(set(nodes[:2])) == 2  # 1 CPU per node, 2 in flight: one on each
    assert seen == [1, 2, 3] and ex.label() == "ray: 2 nodes"


# --- replay ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def replay_case(tmp_path_factory):
    """Four PushCube episodes in four shards, replayed locally as the reference (in this process: the local
    pool's output is the same for any worker count, tests/replay)."""
    from demokit.replay import ReplayOptions, replay_file

    root = tmp_path_factory.mktemp("ray-replay")
    src = write_subset(PUSH, root / "src" / "trajectory.h5", [0, 1, 2, 3])
    replay_file(src, root / "local", ReplayOptions(TARGET, "state", workers=1, shard_size=1))
    return src, ReplayOptions(TARGET, "state", workers=2, shard_size=1), root


def test_ray_replay_writes_the_local_bytes(ray_cluster, replay_case):
    import dataclasses

    from demokit.replay import replay_file

    src, opts, root = replay_case
    res = replay_file(src, root / "ray", dataclasses.replace(opts, executor=RAY))
    assert _hashes(root / "ray", [*TRAJECTORY, LEDGER]) == _hashes(root / "local", [*TRAJECTORY, LEDGER])
    assert res.executor == "ray: 2 nodes" and "(ray: 2 nodes) ->" in res.line()


def _kill_first_task_worker(cluster, killed: list[int], stop: threading.Event) -> None:
    while not stop.is_set() and not killed:
        for pid in cluster.task_workers():
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)
            return
        time.sleep(0.05)


def test_a_worker_killed_mid_replay_is_retried_to_the_same_bytes(ray_cluster, replay_case):
    import dataclasses

    from demokit.replay import replay_file

    src, opts, root = replay_case
    out = root / "killed" / "out"
    out.parent.mkdir()
    killed: list[int] = []
    stop = threading.Event()
    killer = threading.Thread(target=_kill_first_task_worker, args=(ray_cluster, killed, stop))
    killer.start()
    try:
        replay_file(src, out, dataclasses.replace(opts, executor=RAY))
    finally:
        stop.set()
        killer.join()
    assert killed, "no Ray worker was running a task to kill"
    assert not Path(f"/proc/{killed[0]}").exists()
    assert _hashes(out, [*TRAJECTORY, LEDGER]) == _hashes(root / "local", [*TRAJECTORY, LEDGER])
    assert sorted(p.name for p in out.iterdir()) == sorted(["manifest.json", LEDGER, *TRAJECTORY])  # no shard left
    assert _leftovers(out.parent) == []


# --- generate -------------------------------------------------------------------------------------------
def _request():
    from demokit.experts.generation_params import GenerationRequest

    return GenerationRequest("PushCube-v1", "scripted", 10, 4200, keep_failed=True)  # 2 blocks of seeds


def _generate(req, out, **opts):
    from demokit.experts.generate import RunOptions, generate_demos

    return generate_demos(req, out, RunOptions(progress=False, **opts))


@pytest.fixture(scope="module")
def generated_local(tmp_path_factory):
    """The local reference, in this process (the same blocks of seeds, and bytes, for any worker count)."""
    out = tmp_path_factory.mktemp("ray-gen") / "local"
    assert _generate(_request(), out, workers=1).exit_code == 0
    return out


def test_ray_generate_writes_the_local_bytes(ray_cluster, generated_local, tmp_path, run_cli):
    """Through the command: --executor ray, the summary line with the node count."""
    rc, _, err = run_cli("generate", "--env", "PushCube-v1", "--expert", "scripted", "--n", "10", "--seed",
                         "4200", "--keep-failed", "--workers", "2", "--executor", "ray", "--out", tmp_path / "ray")  # fmt: skip
    assert rc == 0, err
    assert err.strip().splitlines()[-1].endswith("(ray: 2 nodes)")
    assert _hashes(tmp_path / "ray", GENERATED) == _hashes(generated_local, GENERATED)


def test_a_driver_stopped_mid_generate_resumes_to_the_same_bytes(
    ray_cluster, generated_local, tmp_path, monkeypatch
):
    """SIGTERM to the driver while it copies the 3rd attempt: a valid, incomplete output; a Ray --resume
    completes it to the local run's bytes."""
    from demokit.experts import generate

    consume = generate._Outputs.consume
    calls = {"n": 0}

    def consume_then_signal(self, att):
        calls["n"] += 1
        if calls["n"] == 3:
            os.kill(os.getpid(), signal.SIGTERM)
        return consume(self, att)

    monkeypatch.setattr(generate._Outputs, "consume", consume_then_signal)
    out = tmp_path / "push"
    res = _generate(_request(), out, workers=2, executor=RAY)
    assert res.stopped == "interrupted" and res.exit_code == 143
    assert len(json.loads((out / "trajectory.json").read_text())["episodes"]) < 10
    monkeypatch.setattr(generate._Outputs, "consume", consume)
    from demokit.experts.generation_params import GenerationRequest

    done = _generate(GenerationRequest(), out, workers=2, resume=True, executor=RAY)
    assert done.complete and done.exit_code == 0
    assert _hashes(out, GENERATED) == _hashes(generated_local, GENERATED)
    assert _leftovers(tmp_path) == []


# --- export ---------------------------------------------------------------------------------------------
def test_ray_lerobot_export_in_shards_writes_the_local_bytes(ray_cluster, tmp_path):
    from stand_in_data import state_obs_file

    from demokit.export.run import export_dataset

    h5 = state_obs_file(tmp_path / "in" / "trajectory.h5")
    kw = dict(workers=2, card=False, repo_id="demokit/ray")
    export_dataset([h5], "lerobot", tmp_path / "local", **kw)
    export_dataset([h5], "lerobot", tmp_path / "ray", executor=RAY, **kw)
    assert _hashes(tmp_path / "ray", LEROBOT) == _hashes(tmp_path / "local", LEROBOT)
    assert _leftovers(tmp_path) == []


# --- storage --------------------------------------------------------------------------------------------
def test_storage_a_node_cannot_see_stops_before_any_work(ray_cluster, run_cli, tmp_path, monkeypatch):
    """The driver's probe written where the nodes do not look (as on a disk only the driver has): one line,
    exit 2, nothing written."""
    import contextlib

    from demokit.execution import ray_executor, storage

    @contextlib.contextmanager
    def unseen_probes(folders):
        with storage.driver_probes([tmp_path / "driver-only"]) as (_, token):
            yield sorted(str(Path(f).resolve()) for f in folders), token

    monkeypatch.setattr(ray_executor, "driver_probes", unseen_probes)
    src = write_subset(PUSH, tmp_path / "src" / "trajectory.h5", [0])
    out = tmp_path / "outs" / "replayed"
    rc, _, err = run_cli("replay", src, "-c", TARGET, "--executor", "ray", "--out", out)
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith("demokit: error: Ray node ") and "cannot see the driver's probe file" in err
    assert "a filesystem every Ray node sees" in err
    assert not out.exists() and (not out.parent.exists() or _leftovers(out.parent) == [])


# --- eval -----------------------------------------------------------------------------------------------
def test_ray_eval_envs_as_actors_give_the_local_results_and_recordings(ray_cluster, run, run_cli, tmp_path):
    """The K envs as Ray actors (the batched policy call in the driver): the same per-seed results and the
    same recorded rollouts as local env processes."""
    from demokit.evaluation import EvalConfig, evaluate_policy

    local = evaluate_policy(
        EvalConfig(run, "PickCube-v1", episodes=2, max_episode_steps=4, envs=2, record=tmp_path / "local")
    )
    rc, _, err = run_cli("eval", "--policy", run, "--env", "PickCube-v1", "--episodes", "2", "--max-episode-steps",
                         "4", "--envs", "2", "--executor", "ray", "--record", tmp_path / "ray",
                         "--out", tmp_path / "ray.json")  # fmt: skip
    assert rc == 0, err
    assert err.strip().splitlines()[-1].endswith("(ray: 2 nodes)")
    assert json.loads((tmp_path / "ray.json").read_text())["per_seed"] == local["per_seed"]
    assert _hashes(tmp_path / "ray", TRAJECTORY) == _hashes(tmp_path / "local", TRAJECTORY)


def test_more_envs_than_the_cluster_has_cpus_is_one_line(ray_cluster, run, run_cli, tmp_path):
    rc, _, err = run_cli("eval", "--policy", run, "--env", "PickCube-v1", "--episodes", "3", "--max-episode-steps",
                         "4", "--envs", "3", "--executor", "ray")  # fmt: skip
    assert rc == 2 and err.strip() == (
        "demokit: error: --envs 3: the Ray cluster has 2 CPUs, 1 per env; give at most 2"
    ), err


# --- study ----------------------------------------------------------------------------------------------
TINY_STUDY = """
[study]
steps = 2
source_steps = 2
eval_every = 1
eval_episodes = 1
max_episode_steps = 3
seeds = [0, 1]
jobs = 2
[datasets]
template = "ex/{task}/n{size}"
[grid]
targets = ["PushCube-v1"]
target_sizes = [2]
sources = ["PickCube-v1"]
source_sizes = [2]
modes = ["scratch", "transfer"]
"""


def _reports(folder: Path) -> dict[str, list]:
    return {
        str(p.relative_to(folder)): json.loads(p.read_text())["per_seed"]
        for p in sorted(folder.glob("*evals/**/*.json"))
    }


@pytest.mark.slow
def test_a_tiny_study_on_ray_gives_the_local_results(ray_cluster, tmp_path_factory, tmp_path):
    """2 conditions x 2 seeds (a shared source per seed): every training and evaluation a Ray task."""
    from trainkit_data import lerobot_export

    from demokit.study import StudyOptions, run_study

    for env in ("PickCube-v1", "PushCube-v1"):
        (tmp_path / "ex" / env).mkdir(parents=True)
        (tmp_path / "ex" / env / "n2").symlink_to(lerobot_export(tmp_path_factory, env))
    (tmp_path / "study.toml").write_text(TINY_STUDY)
    local = run_study(tmp_path / "study.toml", tmp_path / "local")
    ray = run_study(tmp_path / "study.toml", tmp_path / "ray", StudyOptions(executor=RAY))
    assert (ray.trained, ray.skipped, ray.evaluated) == (local.trained, local.skipped, local.evaluated)
    assert (local.trained, local.evaluated) == (6, 8)
    assert ray.metrics == local.metrics
    assert _reports(tmp_path / "ray") == _reports(tmp_path / "local") != {}
