"""demokit eval: observations built with the training layout, control mode and seeds from the manifests,
recorded rollouts that validate and subsample, refusals, Wilson intervals."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from trainkit_data import CONTROL_MODE

from demokit.errors import BadInput
from demokit.evaluation import EvalConfig, ObservationBuilder, eval_plan, layout_for_env, wilson_interval
from demokit.layout import ENV_STATE, STATE, Layout, layout_for
from demokit.manifest import Manifest
from demokit.training import resolve_checkpoint


def test_reset_observation_equals_exported_first_frame(pick_export):
    """Eval's observation at reset with a training demo's seed is that demo's exported first frame.

    Exact for the first episode of a replay. Later episodes of one ManiSkill replay run carry a stale
    ``extra/is_grasped`` in their first frame (contacts of the previous episode's end survive the reset until
    the next physics step), so for those every other dimension must match.
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from demokit.sim import make_env

    m = Manifest.read(pick_export / "manifest.json")
    layout = Layout.read(pick_export / "layout.json")
    ds = LeRobotDataset(m.parameters["repo_id"], root=pick_export)
    env = make_env("PickCube-v1", obs_mode="state", control_mode=m.results["control_mode"])
    builder = ObservationBuilder(layout, "PickCube-v1")
    names = layout.task_dim_names("PickCube-v1", ENV_STATE)
    keep = np.array([n != "extra/is_grasped.0" for n in names])
    try:
        for i, ep in enumerate(m.results["episode_table"]):
            frame = ds[int(ds.meta.episodes["dataset_from_index"][i])]
            obs, _ = env.reset(seed=ep["episode_seed"])
            got = builder.build_one(obs)
            np.testing.assert_allclose(got[STATE], frame[STATE].numpy(), atol=1e-6)
            want = frame[ENV_STATE].numpy()
            sel = slice(None) if i == 0 else keep
            np.testing.assert_allclose(got[ENV_STATE][sel], want[sel], atol=1e-6)
            assert np.count_nonzero(got[ENV_STATE]) > 10
    finally:
        env.close()


def test_plan_reads_control_mode_seeds_and_limit_from_manifests(run, pick_export):
    export_m = Manifest.read(pick_export / "manifest.json")
    plan = eval_plan(resolve_checkpoint(run), EvalConfig(run, "PickCube-v1", episodes=3, seed=0))
    assert plan["control_mode"] == export_m.results["control_mode"] == CONTROL_MODE
    train_seeds = {e["episode_seed"] for e in export_m.results["episode_table"]}
    assert train_seeds == {0, 1}
    assert plan["seeds"] == [2, 3, 4]  # from --seed 0 upward, training seeds 0, 1 skipped
    assert plan["max_steps"] == 74 and "longest training demo" in plan["max_steps_source"]
    default = eval_plan(resolve_checkpoint(run), EvalConfig(run, "PickCube-v1", episodes=2))
    assert default["seeds"] == [1_000_000, 1_000_001]


def test_eval_records_rollouts_that_validate_and_subsample(run_cli, run, tmp_path):
    from demokit.formats.maniskill.validate import validate

    rec = tmp_path / "rollouts"
    rc, out, err = run_cli(
        "eval", "--policy", run, "--env", "PickCube-v1", "--episodes", "2", "--max-episode-steps", "6",
        "--record", rec, "--rrd", tmp_path / "eval.rrd", "--json",
    )  # fmt: skip
    assert rc == 0, err
    report = json.loads(out)
    assert report["episodes"] == 2 and report["max_episode_steps"] == 6
    assert report["max_episode_steps_source"] == "--max-episode-steps"
    for key in ("success_once", "success_at_end"):
        lo, hi = report[key]["ci95"]
        assert 0.0 <= lo <= report[key]["rate"] <= hi <= 1.0
    assert [r["seed"] for r in report["per_seed"]] == [1_000_000, 1_000_001]
    assert validate(rec / "trajectory.h5") == []
    meta = json.loads((rec / "trajectory.json").read_text())
    assert [e["episode_seed"] for e in meta["episodes"]] == [1_000_000, 1_000_001]
    assert [e["elapsed_steps"] for e in meta["episodes"]] == [6, 6]
    assert meta["env_info"]["env_kwargs"]["control_mode"] == CONTROL_MODE
    m = Manifest.read(rec / "manifest.json")
    assert m.kind == "evaluation" and m.parents[0]["kind"] == "training"
    assert m.seeds["episode_seeds"] == [1_000_000, 1_000_001]
    assert (tmp_path / "eval.rrd").stat().st_size > 0
    splits = pytest.importorskip("demokit.splits.subsample")
    res = splits.subsample(
        rec / "trajectory.h5", tmp_path / "splits", splits.SplitGrid.of(1, 0, include_failed=True)
    )
    assert len(res[0].ids) == 1
    assert validate(res[0].dir / "trajectory.h5") == []


def test_layout_the_env_cannot_fill_is_refused(run_cli, run, tmp_path):
    """A PushCube-layout checkpoint on PickCube: PickCube's extra fields have no place; one clear line."""
    other = tmp_path / "push-layout-run"
    shutil.copytree(run, other, symlinks=True)
    layout_for(["PushCube-v1"]).write(other / "layout.json")
    rc, out, err = run_cli("eval", "--policy", other, "--env", "PickCube-v1", "--episodes", "1")
    assert rc == 2 and out == ""
    line = err.strip()
    assert len(line.splitlines()) == 1
    assert "cannot hold PickCube-v1" in line and "--pad-to PushCube-v1,PickCube-v1" in line


def test_layout_extends_to_an_env_whose_fields_it_has():
    """PushCube's fields are a subset of PickCube's: a PickCube layout fills PushCube, nothing moves."""
    pick = layout_for(["PickCube-v1"])
    ext = layout_for_env(pick, "PushCube-v1")
    assert ext.sizes == pick.sizes
    assert ext.task_dim_names("PickCube-v1", ENV_STATE) == pick.task_dim_names("PickCube-v1", ENV_STATE)


def test_bad_eval_inputs(run_cli, run, tmp_path):
    rc, _, err = run_cli("eval", "--policy", run, "--env", "PickCub-v1")
    assert rc == 2 and "unknown ManiSkill env id" in err
    rc, _, err = run_cli("eval", "--policy", tmp_path, "--env", "PickCube-v1")
    assert rc == 2 and "no LeRobot checkpoint" in err
    rc, _, err = run_cli("eval", "--policy", run, "--env", "PickCube-v1", "--video")
    assert rc == 2 and "--record" in err


def test_wilson_interval():
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_interval(10, 10) == pytest.approx((0.7225, 1.0), abs=1e-4)


@pytest.mark.slow
def test_recorded_rollouts_do_not_depend_on_env_count(run, tmp_path):
    from demokit.evaluation import evaluate_policy
    from demokit.hashing import sha256_file

    reports = []
    for envs in (1, 2):
        cfg = EvalConfig(run, "PickCube-v1", episodes=2, max_episode_steps=4, envs=envs)
        cfg.record = tmp_path / f"w{envs}"
        reports.append(evaluate_policy(cfg))
    assert reports[0]["per_seed"] == reports[1]["per_seed"]
    assert sha256_file(tmp_path / "w1" / "trajectory.h5") == sha256_file(tmp_path / "w2" / "trajectory.h5")


def test_batched_eval_matches_one_env_per_seed(run):
    """K envs in lockstep with one batched policy call give each seed the episode one env gives it: the
    sampling noise is seeded per episode, so neither K nor the env slot matters, up to the last bits of
    batched CPU kernels (hence a tolerance on the return, and agreement asked of 95% of 40 seeds)."""
    from demokit.evaluation import evaluate_policy

    def per_seed(envs: int, seed: int, episodes: int) -> dict[int, dict]:
        cfg = EvalConfig(run, "PickCube-v1", episodes=episodes, seed=seed, max_episode_steps=10, envs=envs)
        return {r["seed"]: r for r in evaluate_policy(cfg)["per_seed"]}

    one, four = per_seed(1, 100, 40), per_seed(4, 100, 40)
    shifted = per_seed(4, 102, 6)  # seeds 102-107 sit in other env slots than in the run from 100
    assert sorted(one) == sorted(four) == list(range(100, 140))

    def agree(a: dict, b: dict) -> bool:
        return a["success_once"] == b["success_once"] and a["return"] == pytest.approx(b["return"], rel=1e-3)

    assert sum(agree(one[s], four[s]) for s in one) >= 0.95 * len(one)
    assert sum(agree(one[s], shifted[s]) for s in shifted) >= 5
    assert len({round(r["return"], 3) for r in one.values()}) > 10  # seeds differ: the test can fail


@pytest.mark.slow  # K-independence is the default run's (the batched test); float64's exactness: -m slow
def test_float64_policy_makes_per_seed_results_exactly_independent_of_env_count(run):
    """In float64 the batch-size-dependent last bits of CPU kernels vanish when actions are rounded to
    float32, so K=1 and K=4 give every seed the same episode, bit for bit."""
    from demokit.evaluation import evaluate_policy

    def report(envs: int, precision: str) -> dict:
        cfg = EvalConfig(
            run, "PickCube-v1", episodes=12, seed=100, max_episode_steps=10, envs=envs, precision=precision
        )
        return evaluate_policy(cfg)

    one, four = report(1, "float64"), report(4, "float64")
    assert one["precision"] == four["precision"] == "float64"
    assert one["per_seed"] == four["per_seed"]
    float32 = {r["seed"]: r["return"] for r in report(1, "float32")["per_seed"]}
    assert float32 != {r["seed"]: r["return"] for r in one["per_seed"]}  # the precision is really switched
    with pytest.raises(BadInput, match="precision 'float16'"):
        evaluate_policy(EvalConfig(run, "PickCube-v1", episodes=1, precision="float16"))


def test_ddim_and_ddpm_samplers(run):
    from demokit.evaluation import evaluate_policy

    reps = {
        (s, n): evaluate_policy(
            EvalConfig(
                run, "PickCube-v1", episodes=2, seed=0, max_episode_steps=8, sampler=s, inference_steps=n
            )
        )
        for s, n in (("ddim", 2), ("ddpm", 4), ("ddim", 4))
    }
    assert reps[("ddim", 2)]["sampler"].startswith("DDIM, 2 denoising steps")
    assert reps[("ddpm", 4)]["sampler"].startswith("DDPM, 4 denoising steps")
    returns = {k: [r["return"] for r in v["per_seed"]] for k, v in reps.items()}
    assert returns[("ddim", 4)] != returns[("ddpm", 4)]  # the sampler is really switched
    with pytest.raises(BadInput, match="inference_steps 101"):
        evaluate_policy(EvalConfig(run, "PickCube-v1", episodes=1, inference_steps=101))


def test_action_steps_set_how_often_the_policy_predicts(run, monkeypatch):
    """--action-steps N executes N actions of each predicted chunk: 8 steps take 8 // N predictions."""
    from demokit.evaluation import evaluate_policy
    from demokit.evaluation.policy import SeededSampler

    calls = []
    sample = SeededSampler.sample

    def counted(self, batch_size, *args, **kwargs):
        calls.append(batch_size)
        return sample(self, batch_size, *args, **kwargs)

    monkeypatch.setattr(SeededSampler, "sample", counted)
    reports = {}
    for n in (None, 2):
        calls.clear()
        cfg = EvalConfig(run, "PickCube-v1", episodes=1, seed=0, max_episode_steps=8, action_steps=n)
        reports[n] = (evaluate_policy(cfg), len(calls))
    (default, predicted_default), (two, predicted_two) = reports[None], reports[2]
    assert "8 actions executed per predicted chunk" in default["sampler"] and predicted_default == 1
    assert "2 actions executed per predicted chunk" in two["sampler"] and predicted_two == 4
    with pytest.raises(BadInput, match="`action_steps` 16: must be between 1 and the 15 actions"):
        evaluate_policy(EvalConfig(run, "PickCube-v1", episodes=1, action_steps=16))


def test_plain_lerobot_checkpoint_uses_its_exports_manifest(run, pick_export, tmp_path):
    """A checkpoint outside a demokit run (e.g. from lerobot-train directly) is read with its dataset root's
    layout.json and manifest (train_config.json names the root)."""
    plain = tmp_path / "pretrained_model"
    shutil.copytree(run / "lerobot" / "checkpoints" / "000002" / "pretrained_model", plain)
    ck = resolve_checkpoint(plain)
    assert ck.run_dir is None and ck.manifest.kind == "export"
    assert ck.layout.to_dict() == Layout.read(pick_export / "layout.json").to_dict()
    plan = eval_plan(ck, EvalConfig(plain, "PickCube-v1", episodes=1, seed=0))
    assert plan["control_mode"] == CONTROL_MODE and plan["seeds"] == [2] and plan["max_steps"] == 74


def test_truncated_checkpoint_is_one_line(run_cli, run, tmp_path):
    broken = tmp_path / "broken-run"
    shutil.copytree(run, broken, symlinks=True)
    weights = resolve_checkpoint(broken).pretrained / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:1000])
    rc, out, err = run_cli("eval", "--policy", broken, "--env", "PickCube-v1", "--episodes", "1")
    assert rc == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert "unreadable checkpoint" in err and "Traceback" not in err


def test_traced_unet_gives_the_eager_per_seed_results(run, monkeypatch):
    """The U-Net traced once per evaluation (policy.TRACE_UNET) computes what the eager one does, bit for bit."""
    import torch

    from demokit.evaluation import evaluate_policy
    from demokit.evaluation import policy as policy_module

    traces = []
    trace = torch.jit.trace

    def counted(*args, **kwargs):
        traces.append(1)
        return trace(*args, **kwargs)

    monkeypatch.setattr(torch.jit, "trace", counted)
    cfg = EvalConfig(run, "PickCube-v1", episodes=3, seed=100, max_episode_steps=10, envs=2)
    traced = evaluate_policy(cfg)
    assert traces == [1]
    monkeypatch.setattr(policy_module, "TRACE_UNET", False)
    eager = evaluate_policy(cfg)
    assert traces == [1]
    assert traced["per_seed"] == eager["per_seed"]
