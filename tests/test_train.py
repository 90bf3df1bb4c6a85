"""demokit train: LeRobot's trainer on a demokit export, run folder, normalization, fine-tuning checks."""

from __future__ import annotations

import json
import shlex

import pytest
from trainkit_data import TRAIN_STEPS, UNION, lerobot_export

from demokit.errors import BadInput
from demokit.layout import Layout
from demokit.manifest import Manifest
from demokit.training.checkpoint import checkpoint_dirs, resolve_checkpoint
from demokit.training.dataset import read_dataset
from demokit.training.presets import ARCHITECTURE_KEYS, NORMALIZATION_MAPPING
from demokit.training.trainer import TrainConfig, lerobot_args


def test_run_folder_links_dataset_and_records_command(run, pick_export):
    m = Manifest.read(run / "manifest.json")
    assert m.kind == "training"
    export_m = m.find("export")
    assert export_m is not None and export_m.parameters["out"] == pick_export.name  # portable path
    assert m.parameters["normalization_stats"]["export_stats_choice"] == "union"
    assert "no EMA" in m.parameters["ema"]
    assert m.results["checkpoints"] == [1, TRAIN_STEPS]
    assert m.results["max_episode_length"] == 74
    assert m.seeds["training_seed"] == 0
    assert Layout.read(run / "layout.json").to_dict() == Layout.read(pick_export / "layout.json").to_dict()
    cmd = (run / "command.txt").read_text().splitlines()[-1]
    args = shlex.split(cmd)
    assert args[0] == "lerobot-train"
    assert f"--dataset.root={pick_export}" in args
    assert "--wandb.enable=false" in args and "--policy.push_to_hub=false" in args
    assert f"--steps={TRAIN_STEPS}" in args
    assert [s for s, _ in checkpoint_dirs(run)] == [1, TRAIN_STEPS]


def test_environment_state_is_normalized(run):
    """LeRobot's diffusion default leaves ENV features unnormalized; the run maps them to MIN_MAX, and the
    saved normalizer holds the environment state's min/max."""
    from safetensors.numpy import load_file

    ck = resolve_checkpoint(run)
    assert ck.config["normalization_mapping"]["ENV"] == "MIN_MAX" == NORMALIZATION_MAPPING["ENV"]
    assert ck.shapes() == {"observation.state": [18], "observation.environment_state": [24], "action": [4]}
    state = load_file(
        str(next(ck.pretrained.glob("policy_preprocessor_step_*_normalizer_processor.safetensors")))
    )
    assert "observation.environment_state.min" in state and state[
        "observation.environment_state.max"
    ].shape == (24,)
    stats = json.loads(
        (read_dataset(run.parent / "export-PickCube-v1-union").root / "meta/stats.json").read_text()
    )
    assert state["observation.environment_state.max"].tolist() == pytest.approx(
        stats["observation.environment_state"]["max"]
    )


def test_resolve_checkpoint_forms(run):
    last = resolve_checkpoint(run)
    assert last.step == TRAIN_STEPS and last.run_dir == run
    first = resolve_checkpoint(run / "lerobot" / "checkpoints" / "000001")
    assert first.step == 1 and first.manifest.kind == "training"


def test_paper_preset_and_finetune_args(pick_export):
    data = read_dataset(pick_export)
    args = lerobot_args(
        TrainConfig(pick_export, pick_export.parent / "x", preset="paper"), data, pick_export, None
    )
    assert "--policy.type=diffusion" in args and "--policy.down_dims=[64,128,256]" in args
    assert "--policy.horizon=16" in args and "--policy.n_obs_steps=2" in args
    assert "--policy.n_action_steps=8" in args and "--policy.num_train_timesteps=100" in args
    assert "--policy.scheduler_name=cosine" in args and "--policy.optimizer_lr=0.0001" in args
    tuned = lerobot_args(TrainConfig(pick_export, pick_export.parent / "y"), data, pick_export, pick_export)
    assert tuned[0] == f"--policy.path={pick_export}"
    assert not any(a.startswith(f"--policy.{k}=") for k in ARCHITECTURE_KEYS for a in tuned)


def test_init_from_other_layout_is_refused(run_cli, run, tmp_path_factory, tmp_path):
    own = lerobot_export(tmp_path_factory, "PushCube-v1", union=False)  # PushCube's own 17-d env state
    rc, _, err = run_cli(
        "train", "--dataset", own, "--init-from", run, "--steps", "1", "--out", tmp_path / "ft"
    )
    assert rc == 2
    line = err.strip().splitlines()[-1]
    assert "shapes differ" in line and "observation.environment_state" in line
    assert f"--pad-to {','.join(UNION)}" in line
    assert not (tmp_path / "ft").exists()


def test_bad_inputs(run_cli, tmp_path, pick_export, run):
    (tmp_path / "empty").mkdir()  # not tmp_path itself: an --out inside the dataset is refused first
    rc, _, err = run_cli("train", "--dataset", tmp_path / "empty", "--out", tmp_path / "o")
    assert rc == 2 and "not a LeRobot dataset root" in err
    rc, _, err = run_cli("train", "--dataset", pick_export, "--steps", "0", "--out", tmp_path / "o")
    assert rc == 2 and "at least one" in err
    rc, _, err = run_cli("train", "--dataset", pick_export, "--out", run)
    assert rc == 2 and "already exists" in err


@pytest.mark.slow
def test_finetune_on_other_task(run, tmp_path_factory, tmp_path):
    from demokit.training import train_policy

    push = lerobot_export(tmp_path_factory, "PushCube-v1")
    r = train_policy(TrainConfig(push, tmp_path / "ft", steps=1, init_from=run))
    m = Manifest.read(r.run_dir / "manifest.json")
    assert m.parameters["init_from"] == str(resolve_checkpoint(run).pretrained)
    assert [p["kind"] for p in m.parents] == ["training", "export"]


def test_cpu_preset_args_fit_the_run_and_extra_options_win(pick_export):
    data = read_dataset(pick_export)
    cfg = TrainConfig(pick_export, pick_export.parent / "x", preset="cpu", steps=1000,
                      extra_args=("--policy.down_dims=[32,64,128]", "--num_workers=1"))  # fmt: skip
    args = lerobot_args(cfg, data, pick_export, None)
    assert "--policy.scheduler_warmup_steps=100" in args  # 10% of this run's 1,000 steps
    assert args[-2:] == ["--policy.down_dims=[32,64,128]", "--num_workers=1"]
    assert not any(a.startswith("--policy.down_dims=[64") or a == "--num_workers=0" for a in args)
    with pytest.raises(BadInput, match="--name=value"):
        lerobot_args(
            TrainConfig(pick_export, pick_export.parent / "y", extra_args=("oops",)), data, pick_export, None
        )


def test_extra_options_reach_lerobot_and_the_command_file(run_cli, pick_export, tmp_path):
    out = tmp_path / "run"
    rc, _, err = run_cli(
        "train", "--dataset", pick_export, "--preset", "small", "--steps", "1", "--out", out,
        "--", "--policy.diffusion_step_embed_dim=8",
    )  # fmt: skip
    assert rc == 0, err
    assert "--policy.diffusion_step_embed_dim=8" in (out / "command.txt").read_text().splitlines()[-1]
    assert resolve_checkpoint(out).config["diffusion_step_embed_dim"] == 8
    m = Manifest.read(out / "manifest.json")
    assert m.parameters["extra_lerobot_options"] == ["--policy.diffusion_step_embed_dim=8"]


def test_non_finite_data_is_refused_before_training(run_cli, pick_export, tmp_path):
    import shutil

    import pyarrow as pa
    import pyarrow.parquet as pq

    bad = tmp_path / "nan-export"
    shutil.copytree(pick_export, bad)
    f = next((bad / "data").rglob("*.parquet"))
    t = pq.read_table(f)
    actions = t.column("action").to_pylist()
    actions[5] = [float("nan")] * len(actions[5])
    t = t.set_column(
        t.column_names.index("action"), "action", pa.array(actions, type=t.schema.field("action").type)
    )
    pq.write_table(t, f)
    rc, out, err = run_cli("train", "--dataset", bad, "--steps", "1", "--out", tmp_path / "o")
    assert rc == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert "action has NaN/Inf at frames 5" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_non_finite_loss_stops_training(run_cli, pick_export, tmp_path):
    """A learning rate that blows the weights up: LeRobot would go on with loss nan; demokit stops."""
    rc, out, err = run_cli(
        "train", "--dataset", pick_export, "--preset", "small", "--steps", "30", "--out", tmp_path / "o",
        "--", "--policy.optimizer_lr=1e30",
    )  # fmt: skip
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "non-finite loss" in err and "at step" in err
    assert not (tmp_path / "o").exists()


def test_string_fps_in_info_json_is_one_line(run_cli, pick_export, tmp_path):
    import shutil

    bad = tmp_path / "fps-export"
    shutil.copytree(pick_export, bad)
    info = json.loads((bad / "meta" / "info.json").read_text())
    info["fps"] = "20"
    (bad / "meta" / "info.json").write_text(json.dumps(info))
    rc, out, err = run_cli("train", "--dataset", bad, "--steps", "1", "--out", tmp_path / "o")
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "'fps'" in err and "Traceback" not in err
