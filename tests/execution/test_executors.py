"""The execution layer without a cluster: ordered results and progress counts, the spec's checks, Ray never
imported unless chosen, the workspace default, a missing Ray as one line, and the storage probe."""

from __future__ import annotations

import math
import subprocess
import sys
from types import SimpleNamespace

import pytest
from fixture_files import REPO

from demokit.errors import BadInput
from demokit.execution import LOCAL, ExecutorSpec, MapOptions, executor_for
from demokit.execution.storage import driver_probes, file_stamp, probe_folders


@pytest.mark.parametrize("workers", [1, 2])
def test_local_results_come_in_task_order_with_finished_counts(workers):
    seen: list[int] = []
    ex = executor_for(LOCAL)
    out = list(ex.map(math.sqrt, [9, 1, 4, 16], MapOptions(workers=workers, on_done=seen.append)))
    assert out == [3.0, 1.0, 2.0, 4.0]
    assert seen == [1, 2, 3, 4]
    assert ex.label() == "" and ex.in_process(1) and not ex.in_process(2)


def test_a_bad_executor_name_is_refused():
    with pytest.raises(BadInput, match="`executor` 'slurm': choose one of local, ray"):
        ExecutorSpec("slurm")


def test_importing_demokit_does_not_import_ray():
    code = (
        "import sys, demokit.cli, demokit.execution, demokit.replay.core, demokit.experts.generate, "
        "demokit.export.run, demokit.export.lerobot_format\n"
        "from demokit.execution import executor_for\n"
        "executor_for()\n"
        "assert 'ray' not in sys.modules, 'ray imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO)


def test_missing_ray_is_one_line_and_exit_2(run_cli, monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` fails as where it is not installed
    rc, _, err = run_cli("replay", str(tmp_path / "x.h5"), "-c", "pd_ee_delta_pos", "--executor", "ray",
                         "--out", str(tmp_path / "o"))  # fmt: skip
    assert rc == 2
    assert err.strip() == (
        "demokit: error: --executor ray: Ray is not installed here; install the extra: pip install 'demokit[ray]'"
    )
    assert not (tmp_path / "o").exists()


def test_the_workspace_default_picks_the_executor(tmp_path, monkeypatch):
    from demokit.cli_util import executor_spec
    from demokit.workspace import load_workspace

    (tmp_path / "demokit.toml").write_text('[tasks]\nenvs = ["PushCube-v1"]\n[defaults]\nexecutor = "ray"\n')
    monkeypatch.chdir(tmp_path)
    assert load_workspace(tmp_path).defaults.executor == "ray"
    assert executor_spec(None) == ExecutorSpec("ray")
    assert executor_spec("local") == LOCAL  # the flag wins
    (tmp_path / "demokit.toml").write_text('[tasks]\nenvs = ["PushCube-v1"]\n[defaults]\nexecutor = "mpi"\n')
    with pytest.raises(
        BadInput, match=r"demokit.toml: \[defaults\] executor 'mpi': choose one of local, ray"
    ):
        executor_spec(None)


def test_the_storage_probe_sees_the_drivers_files_or_says_why(tmp_path):
    data = tmp_path / "in.h5"
    data.write_bytes(b"x")
    with driver_probes([tmp_path / "out_parent"]) as (folders, token):
        assert probe_folders(folders, token, {str(data): file_stamp(data)}) is None
        assert "the input file differs" in probe_folders(folders, token, {str(data): (2, 0)})
        assert "cannot see the driver's probe file" in probe_folders(folders, "other-token")
    assert list((tmp_path / "out_parent").iterdir()) == []  # the driver's probe is gone
    assert "cannot see the input file" in probe_folders([], "t", {str(tmp_path / "gone.h5"): (1, 1)})


def test_a_study_evaluation_spec_carries_the_executor_as_json(tmp_path):
    import json

    from demokit.evaluation import EvalConfig
    from demokit.study.eval_child import spec_entry

    entry = json.loads(json.dumps(spec_entry(EvalConfig(tmp_path, "PushCube-v1"), tmp_path / "r.json")))
    assert ExecutorSpec(**entry["executor"]) == LOCAL and entry["out"] == str(tmp_path / "r.json")


def test_a_study_task_asks_for_a_gpu_when_the_study_trains_on_cuda():
    from demokit.study.ray_runs import resources, shared_prefixes

    class Cfg:
        device = "cuda"

    assert resources(Cfg()) == (1.0, 1.0)
    Cfg.device = "cpu"
    assert resources(Cfg()) == (1.0, 0.0)
    runs = [
        SimpleNamespace(stages=("src-s0", "a")),
        SimpleNamespace(stages=("b",)),
        SimpleNamespace(stages=("src-s0", "c")),
        SimpleNamespace(stages=("src-s1", "d")),
    ]
    assert [r.stages[-1] for r in shared_prefixes(runs)] == ["a", "d"]  # one task per shared prefix


def test_a_study_on_an_executor_evaluates_each_checkpoint_in_a_task_of_its_own(tmp_path):
    """After the trainings, one evaluation task per checkpoint still missing an evaluation (its seed sets
    together), only for runs whose last stage is trained; evaluations already there make no task."""
    from demokit.names import MANIFEST_FILE
    from demokit.study.config import load_study
    from demokit.study.ray_runs import eval_tasks
    from demokit.study.run_plan import plan_study

    (tmp_path / "study.toml").write_text(
        '[study]\nsteps = 4\nsource_steps = 2\neval_every = 2\neval_episodes = 1\nval_episodes = 1\n'
        'seeds = [0]\n[datasets]\ntemplate = "ex/{task}/n{size}"\n[grid]\ntargets = ["PushCube-v1"]\n'
        'target_sizes = [2]\nsources = ["PickCube-v1"]\nsource_sizes = [2]\nmodes = ["scratch", "transfer"]\n'
    )
    cfg = load_study(tmp_path / "study.toml")
    out = tmp_path / "out"
    runs = plan_study(cfg, out)
    assert eval_tasks(cfg, out, runs, "demokit study") == []  # nothing trained yet
    for run in runs:
        (out / "stages" / run.key).mkdir(parents=True, exist_ok=True)
        (out / "stages" / run.key / MANIFEST_FILE).write_text("{}")
    tasks = eval_tasks(cfg, out, runs, "demokit study")
    steps = {(t.run.condition.name, t.evals[0].checkpoint) for t in tasks}
    assert len(tasks) == len(steps) == 4  # 2 runs x checkpoints 2 and 4
    assert {c for _, c in steps} == {2, 4}
    assert all({e.settings.seed for e in t.evals} >= {cfg.test_seed, cfg.val_seed} for t in tasks)
    assert not any(e.shared for t in tasks for e in t.evals)  # a source's own scores: the prefix phase
    first = tasks[0].evals[0].out
    first.parent.mkdir(parents=True, exist_ok=True)
    first.write_text("{}")
    again = eval_tasks(cfg, out, runs, "demokit study")
    assert len(again) == 4 and first not in [e.out for t in again for e in t.evals]
