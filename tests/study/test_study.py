"""demokit study: config grid, metrics, resumable runner writing curves, metrics table and plot."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest
from fixture_files import REPO
from trainkit_data import TRAIN_STEPS, lerobot_export, trained_run

from demokit.errors import BadInput
from demokit.study import (
    StudyOptions,
    condition_metrics,
    load_study,
    plan_study,
    run_study,
    saturation,
    steps_to_threshold,
)
from demokit.study.run_plan import seed_major, stage_keys


def _config(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "study.toml"
    p.write_text(body)
    return p


def test_metrics():
    curve = [(10, 0.0), (20, 0.4), (30, 0.9), (40, 0.7)]
    assert saturation(curve) == 0.9
    assert steps_to_threshold(curve, 0.5) == 30 and steps_to_threshold(curve, 0.95) is None
    m = condition_metrics({0: curve, 1: [(10, 0.5), (20, 0.7)]}, 0.5)
    assert m["saturation_mean"] == pytest.approx(0.8) and m["saturation_sd"] == pytest.approx(
        0.1414, abs=1e-4
    )
    assert m["steps_to_threshold_mean"] == pytest.approx(20.0) and m["reached_threshold"] == "2/2"


def test_grid_and_chains(tmp_path):
    cfg = load_study(
        _config(
            tmp_path,
            """
[study]
steps = 100
source_steps = 50
seeds = [0, 1, 2]
[datasets]
template = "x/{task}/n{size}-seed{seed}"
[grid]
targets = ["PushCube-v1"]
target_sizes = [25, 50]
sources = ["PickCube-v1"]
source_sizes = [100]
modes = ["scratch", "transfer"]
[[chains]]
tasks = ["PickCube-v1", "PushCube-v1", "StackCube-v1"]
sizes = [100, 25, 25]
""",
        )
    )
    names = [c.name for c in cfg.conditions]
    assert names[:2] == ["scratch PushCube-v1 n25", "transfer PickCube-v1 n100->PushCube-v1 n25"]
    assert len(cfg.conditions) == 5 and len(plan_study(cfg, tmp_path / "o")) == 15
    chain = cfg.conditions[-1]
    assert [(s.task, s.size, s.steps) for s in chain.stages] == [
        ("PickCube-v1", 100, 50), ("PushCube-v1", 25, 50), ("StackCube-v1", 25, 100),
    ]  # fmt: skip
    transfer25, transfer50 = cfg.conditions[1], cfg.conditions[3]
    # the source stage is one folder shared by both sizes (trained once per seed)
    assert stage_keys(transfer25, 0, 10)[0] == stage_keys(transfer50, 0, 10)[0]
    assert stage_keys(transfer25, 0, 10)[1] != stage_keys(transfer50, 0, 10)[1]
    assert cfg.dataset("PushCube-v1", 25, 3) == tmp_path / "x/PushCube-v1/n25-seed3"


def test_bad_configs(tmp_path):
    with pytest.raises(BadInput, match="template"):
        load_study(_config(tmp_path, "[grid]\ntargets=['PushCube-v1']\ntarget_sizes=[1]\n"))
    with pytest.raises(BadInput, match="modes"):
        load_study(
            _config(
                tmp_path, "[datasets]\ntemplate='a'\n[grid]\ntargets=['A']\ntarget_sizes=[1]\nmodes=['x']\n"
            )
        )
    with pytest.raises(BadInput, match="not valid TOML"):
        load_study(_config(tmp_path, "[study\n"))


def test_shipped_configs():
    small = load_study(REPO / "studies" / "cpu_small.toml")
    assert small.preset == "small" and small.device == "cpu"
    paper = load_study(REPO / "studies" / "paper.toml")
    assert paper.preset == "paper" and len(paper.seeds) == 5
    runs = plan_study(paper, Path("/nonexistent"))
    assert len(runs) == 3 * 5 * 2
    assert {c.target.size for c in paper.conditions} == {25, 50, 100}


def test_runs_are_ordered_seed_major():
    """A study stopped part-way has run every condition once before it repeats one with another seed."""
    cfg = load_study(REPO / "studies" / "cpu_transfer.toml")
    order = seed_major(plan_study(cfg, Path("/nonexistent")))
    n_conditions = len(cfg.conditions)
    assert n_conditions == 9 and len(order) == 27
    assert [r.seed for r in order] == [0] * 9 + [1] * 9 + [2] * 9
    assert [r.condition.name for r in order[:n_conditions]] == [c.name for c in cfg.conditions]


def test_missing_datasets_refused(run_cli, tmp_path):
    cfg = _config(
        tmp_path,
        "[datasets]\ntemplate='none/{task}/n{size}'\n[grid]\ntargets=['PushCube-v1']\ntarget_sizes=[3]\n",
    )
    rc, _, err = run_cli("study", "--config", cfg, "--out", tmp_path / "o")
    assert rc == 2 and "missing" in err and not (tmp_path / "o").exists()


def test_study_resumes_and_writes_curves_metrics_plot(run_cli, tmp_path_factory, tmp_path):
    """A finished stage is reused, a partial one removed; each checkpoint is evaluated once; outputs appear."""
    export = lerobot_export(tmp_path_factory, "PickCube-v1")
    (tmp_path / "ex" / "PickCube-v1").mkdir(parents=True)
    (tmp_path / "ex" / "PickCube-v1" / "n2").symlink_to(export)
    cfg_path = _config(
        tmp_path,
        f"""
[study]
name = "tiny"
steps = {TRAIN_STEPS}
eval_every = 1
eval_episodes = 1
max_episode_steps = 3
seeds = [0]
[datasets]
template = "ex/{{task}}/n{{size}}"
[grid]
targets = ["PickCube-v1"]
target_sizes = [2]
modes = ["scratch"]
""",
    )
    cfg = load_study(cfg_path)
    out = tmp_path / "out"
    key = stage_keys(cfg.conditions[0], 0, cfg.eval_every)[-1]
    shutil.copytree(trained_run(tmp_path_factory), out / "stages" / key, symlinks=True)  # "interrupted" study
    (out / "stages" / ".other.tmp-999").mkdir()
    rc, _, err = run_cli("study", "--config", cfg_path, "--out", out)
    assert rc == 0, err
    assert "partial run removed" in err and not (out / "stages" / ".other.tmp-999").exists()
    assert "0 stages trained, 1 reused, 2 evaluations, 1 partial removed" in err
    rows = list(csv.DictReader((out / "curves" / f"{key}.csv").open()))
    assert [int(r["step"]) for r in rows] == [1, 2]
    assert all(0.0 <= float(r["success_once"]) <= float(r["success_once_hi"]) <= 1.0 for r in rows)
    assert all(r["max_episode_steps"] == "3" for r in rows)
    metrics = list(csv.DictReader((out / "metrics.csv").open()))
    assert metrics[0]["condition"] == "scratch PickCube-v1 n2" and metrics[0]["seeds"] == "1"
    assert "saturation" in (out / "metrics.md").read_text()
    assert (out / "curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    r = run_study(cfg_path, out)  # resume: nothing left to do
    assert (r.trained, r.evaluated, r.skipped) == (0, 0, 1)
    # a finished stage trained with other preset values (a preset changed since) is refused, not reused
    manifest = out / "stages" / key / "manifest.json"
    original = manifest.read_text()
    changed = json.loads(original)
    changed["parameters"]["preset_values"]["policy"]["optimizer_lr"] = 0.5
    manifest.unlink()  # a copy of the fixture's file, never the fixture itself
    manifest.write_text(json.dumps(changed))
    rc, _, err = run_cli("study", "--config", cfg_path, "--out", out)
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert f"{key}: this finished stage was trained with other options (policy.optimizer_lr: 0.5 there" in err
    manifest.write_text(original)
    cfg_path.write_text(cfg_path.read_text().replace("eval_episodes = 1", "eval_episodes = 2"))
    rc, _, err = run_cli("study", "--config", cfg_path, "--out", out)
    assert rc == 2 and "different config" in err


@pytest.mark.slow
def test_tiny_study_from_scratch_with_transfer(tmp_path_factory, tmp_path, monkeypatch):
    """Trains every stage: PushCube from scratch and fine-tuned from a PickCube pretraining (same layout).
    With one job, every evaluation of both runs is scored by one warm evaluator: its env pool started once
    and closed at the end."""
    import demokit.evaluation.warm as warm

    pools: list[str] = []

    class CountedPool(warm.LockstepEnvs):
        def __init__(self, *args, **kwargs):
            pools.append("started")
            super().__init__(*args, **kwargs)

        def close(self):
            if self.procs:
                pools.append("closed")
            super().close()

    monkeypatch.setattr(warm, "LockstepEnvs", CountedPool)
    for env in ("PickCube-v1", "PushCube-v1"):
        (tmp_path / "ex" / env).mkdir(parents=True)
        (tmp_path / "ex" / env / "n2").symlink_to(lerobot_export(tmp_path_factory, env))
    cfg_path = _config(
        tmp_path,
        """
[study]
steps = 2
source_steps = 2
eval_every = 1
eval_episodes = 1
max_episode_steps = 3
seeds = [0]
[datasets]
template = "ex/{task}/n{size}"
[grid]
targets = ["PushCube-v1"]
target_sizes = [2]
sources = ["PickCube-v1"]
source_sizes = [2]
modes = ["scratch", "transfer"]
""",
    )
    r = run_study(cfg_path, tmp_path / "out")
    assert (r.trained, r.evaluated) == (3, 4)
    assert pools == ["started", "closed"]
    assert [m["condition"] for m in r.metrics] == [
        "scratch PushCube-v1 n2",
        "transfer PickCube-v1 n2->PushCube-v1 n2",
    ]


def test_study_scores_validation_zero_shot_source_and_forgetting(tmp_path_factory, tmp_path):
    """The v2 protocol: test and validation seed sets, the source scored on the target before fine-tuning
    (step 0) and on its own task, the transfer run's last checkpoint on the source task; one source per
    target size; per-episode CSVs and study.json's provenance."""
    for env in ("PickCube-v1", "PushCube-v1"):
        (tmp_path / "ex" / env).mkdir(parents=True)
        (tmp_path / "ex" / env / "n2").symlink_to(lerobot_export(tmp_path_factory, env))
    cfg_path = _config(
        tmp_path,
        """
[study]
steps = 2
source_steps = 1
eval_every = 2
eval_episodes = 2
test_seed = 1000000
val_episodes = 1
val_seed = 2000000
eval_step0 = true
source_eval = true
max_episode_steps = 3
seeds = [0]
jobs = 2
[datasets]
template = "ex/{task}/n{size}"
[grid]
targets = ["PushCube-v1"]
target_sizes = [2]
sources = ["PickCube-v1"]
source_sizes = ["target"]
modes = ["transfer"]
""",
    )
    out, res = tmp_path / "out", tmp_path / "results"
    r = run_study(cfg_path, out, StudyOptions(results=res))
    # step 0 (test, val) + step 2 (test, val) + the source on PickCube + the last checkpoint on PickCube
    assert (r.trained, r.evaluated) == (2, 6)
    key = stage_keys(load_study(cfg_path).conditions[0], 0, 2)[-1]
    rows = list(csv.DictReader((out / "episodes" / f"{key}.csv").open()))
    seen = sorted({(r["phase"], r["env_id"], r["split"], r["step"], r["total_step"]) for r in rows})
    assert seen == [
        ("curve", "PushCube-v1", "test", "0", "1"),
        ("curve", "PushCube-v1", "test", "2", "3"),
        ("curve", "PushCube-v1", "val", "0", "1"),
        ("curve", "PushCube-v1", "val", "2", "3"),
        ("forgetting", "PickCube-v1", "test", "2", "3"),
        ("source", "PickCube-v1", "test", "0", "1"),
    ]
    test_seeds = {int(r["eval_seed"]) for r in rows if r["split"] == "test"}
    val_seeds = {int(r["eval_seed"]) for r in rows if r["split"] == "val"}
    assert test_seeds == {1000000, 1000001} and val_seeds == {2000000}
    study = json.loads((out / "study.json").read_text())
    assert study["preset_values"]["policy"]["n_action_steps"] == study["evaluation"]["action_steps"]
    assert study["evaluation"]["seed_sets"]["val"]["first_seed"] == 2000000
    assert len(study["commit"].removesuffix("+dirty")) in (0, 40)
    r = run_study(cfg_path, out)  # resume: every evaluation is there, nothing trains
    assert (r.trained, r.evaluated, r.skipped) == (0, 0, 1)
    # the committed results: every report, no machine path in them; a fresh folder resumes from them alone
    reports = sorted(p.relative_to(res) for p in res.rglob("*.json") if p.name != "study.json")
    assert len(reports) == 6 and reports == sorted(p.relative_to(out) for p in out.glob("*evals/**/*.json"))
    assert not any(
        str(tmp_path) in p.read_text() for p in res.rglob("*") if p.is_file() and p.suffix != ".png"
    )
    assert json.loads((res / reports[-1]).read_text())["policy"].startswith("stages/")
    fresh = tmp_path / "fresh"
    r = run_study(cfg_path, fresh, StudyOptions(results=res))
    assert (r.trained, r.evaluated, r.skipped) == (0, 0, 1) and not (fresh / "stages").exists()
    assert (fresh / "episodes" / f"{key}.csv").read_text() == (out / "episodes" / f"{key}.csv").read_text()
