"""PPO experts: `demokit expert train` outputs, --init-from transfer across padded tasks, frozen layers,
and rollout through the expert registry (``ppo:PATH``)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from demokit.errors import BadInput
from demokit.experts import make_expert
from demokit.experts.ppo import (
    ModelStart,
    PPOConfig,
    expert_layout,
    load_model,
    make_model,
    policy_layers,
)
from demokit.experts.ppo_env import PadObservation, make_train_vec_env, pad_index
from demokit.experts.ppo_train import ExpertTrainConfig, train_ppo
from demokit.layout import layout_for

PUSH_ID, PICK_ID = "PushCube-v1", "PickCube-v1"
TINY = PPOConfig(n_steps=64, batch_size=64, n_epochs=2)


def _tiny(env_id: str, out: Path, **kw) -> dict:
    args = dict(
        timesteps=64,
        n_envs=1,
        eval_every=64,
        eval_episodes=1,
        final_eval_episodes=2,
        max_episode_steps=16,
        ppo=TINY,
    )
    return train_ppo(ExpertTrainConfig(env_id, out, **{**args, **kw}))


@pytest.fixture(scope="module")
def pick_expert(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ppo") / "pick"
    _tiny(PICK_ID, out, seed=3)
    return out


def _cli_train(out: Path, n_envs: int) -> Path:
    from demokit.cli import main

    rc = main(
        [
            "expert",
            "train",
            "--env",
            PUSH_ID,
            "--timesteps",
            "512",
            "--n-envs",
            str(n_envs),
            "--n-steps",
            str(256 // n_envs),
            "--batch-size",
            "128",
            "--eval-every",
            "256",
            "--eval-episodes",
            "1",
            "--final-eval-episodes",
            "3",
            "--max-episode-steps",
            "16",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    return out


@pytest.fixture(scope="module")
def push_cli_expert(tmp_path_factory) -> Path:
    """A tiny run through the CLI (one in-process env; the subprocess path is the slow test below)."""
    return _cli_train(tmp_path_factory.mktemp("ppo") / "push", n_envs=1)


@pytest.mark.slow
def test_expert_train_in_subprocess_envs(tmp_path):
    out = _cli_train(tmp_path / "push2", n_envs=2)
    m = json.loads((out / "manifest.json").read_text())
    assert m["parameters"]["n_envs"] == 2 and m["seeds"]["train_reset_seeds"] == [0, 1]
    assert m["results"]["timesteps"] == 512


def test_expert_train_writes_checkpoint_curve_plot_manifest(push_cli_expert):
    out = push_cli_expert
    names = {p.name for p in out.iterdir()}
    assert {"model.zip", "curve.csv", "curve.png", "final_eval.csv", "layout.json", "manifest.json"} <= names
    rows = list(csv.DictReader(open(out / "curve.csv")))
    assert [int(r["timesteps"]) for r in rows] == [256, 512]
    assert all(0.0 <= float(r["eval_success"]) <= 1.0 for r in rows)
    assert (out / "curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    m = json.loads((out / "manifest.json").read_text())
    assert m["kind"] == "expert" and m["results"]["timesteps"] == 512
    assert (
        m["parameters"]["control_mode"] == "pd_joint_delta_pos" and m["parameters"]["max_episode_steps"] == 16
    )
    assert m["parameters"]["reward_mode"] == "normalized_dense" and m["parameters"]["obs_dim"] == 35
    final = m["seeds"]["final_eval"]
    assert (
        len(final) == 3 and min(final) >= 1_000_000 and not set(final) & set(m["seeds"]["train_reset_seeds"])
    )
    assert m["results"]["final_eval_episodes"] == 3 and "stable-baselines3" in m["versions"]
    assert {o["path"] for o in m["outputs"]} >= {"model.zip", "curve.csv", "layout.json"}
    assert len(list(csv.DictReader(open(out / "final_eval.csv")))) == 3


def test_expert_train_refuses_existing_output_and_missing_cuda(push_cli_expert, run_cli, tmp_path):
    rc, _, err = run_cli("expert", "train", "--env", PUSH_ID, "--out", push_cli_expert)
    assert rc == 2 and "--force" in err and len(err.strip().splitlines()) == 1
    if not torch.cuda.is_available():
        rc, _, err = run_cli(
            "expert", "train", "--env", PUSH_ID, "--sim-backend", "physx_cuda", "--out", tmp_path / "gpu"
        )
        assert rc == 2 and "CUDA" in err and len(err.strip().splitlines()) == 1
    rc, _, err = run_cli("expert", "train", "--env", "PushCub-v9", "--out", tmp_path / "bad")
    assert rc == 2 and "unknown ManiSkill env id" in err
    rc, _, err = run_cli(
        "expert", "train", "--env", PUSH_ID, "--control-mode", "bogus", "--out", tmp_path / "cm"
    )
    assert rc == 2 and "'bogus' is not a control mode" in err and len(err.strip().splitlines()) == 1
    assert not any((tmp_path / d).exists() for d in ("gpu", "bad", "cm"))


def test_init_from_loads_source_weights_across_padded_tasks(pick_expert):
    layout, src = expert_layout(PUSH_ID, pick_expert)
    assert layout.env_ids == [PICK_ID, PUSH_ID] and sum(layout.sizes.values()) == 42
    vec = make_train_vec_env(PUSH_ID, layout, "pd_joint_delta_pos", 1, max_episode_steps=16)
    try:
        assert vec.observation_space.shape == (42,)
        model, loaded, frozen = make_model(vec, layout, ModelStart(seed=1, config=TINY, init_from=pick_expert))
        fresh, _, _ = make_model(vec, layout, ModelStart(seed=1, config=TINY))
        obs = vec.reset()
    finally:
        vec.close()
    assert frozen == [] and loaded
    source = load_model(src[0]).policy.state_dict()
    got = model.policy.state_dict()
    assert set(got) == set(source)
    for k in source:
        assert torch.equal(got[k], source[k]), k
    assert not all(torch.equal(fresh.policy.state_dict()[k], source[k]) for k in source)
    # PushCube's 35-d state sits in PickCube's 42-d layout, padded with zeros at the end of each group.
    assert obs.shape == (1, 42)
    assert np.all(obs[0, np.setdiff1d(np.arange(42), pad_index(layout, PUSH_ID))] == 0)


def test_frozen_layers_unchanged_after_training(pick_expert, tmp_path):
    out = tmp_path / "push_from_pick"
    _tiny(PUSH_ID, out, init_from=pick_expert / "model.zip", freeze=2, seed=5)
    source = load_model(pick_expert / "model.zip").policy
    trained = load_model(out / "model.zip").policy
    src_layers, new_layers = policy_layers(source), policy_layers(trained)
    for a_layer, b_layer in zip(src_layers[:2], new_layers[:2], strict=True):
        for a, b in zip(a_layer, b_layer, strict=True):
            assert torch.equal(a.weight, b.weight) and torch.equal(a.bias, b.bias)
    heads = zip(src_layers[2], new_layers[2], strict=True)
    assert any(not torch.equal(a.weight, b.weight) for a, b in heads), "unfrozen heads did not train"
    m = json.loads((out / "manifest.json").read_text())
    assert m["parameters"]["freeze_layers"] == 2 and m["parameters"]["layout_env_ids"] == [PICK_ID, PUSH_ID]
    assert len(m["parameters"]["frozen_parameters"]) == 8
    assert m["inputs"][0]["role"] == "init_from" and m["parents"][0]["kind"] == "expert"
    assert json.loads((out / "layout.json").read_text())["align"] == "tail"


def test_freeze_layers_bad_values(pick_expert, tmp_path):
    with pytest.raises(BadInput, match="`freeze`"):
        _tiny(PUSH_ID, tmp_path / "a", init_from=pick_expert, freeze=4)
    with pytest.raises(BadInput, match="needs `init_from`"):
        _tiny(PUSH_ID, tmp_path / "b", freeze=1)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_ppo_expert_rolls_out_in_any_obs_mode(push_cli_expert):
    """The expert builds the padded state itself: with obs_mode none it acts as the policy does on state obs."""
    from demokit.sim import make_env

    expert = make_expert(f"ppo:{push_cli_expert}", PUSH_ID)
    assert expert.control_mode == "pd_joint_delta_pos" and expert.deterministic
    model = load_model(push_cli_expert / "model.zip")
    layout = layout_for([PUSH_ID], "tail")
    blind = make_env(PUSH_ID, obs_mode="none", control_mode=expert.control_mode)
    seen = PadObservation(
        make_env(PUSH_ID, obs_mode="state", control_mode=expert.control_mode), layout, PUSH_ID
    )
    try:
        obs_b, _ = blind.reset(seed=7)
        obs_s, _ = seen.reset(seed=7)
        expert.reset(blind, 7)
        for _ in range(5):
            a = expert.act(blind, obs_b)
            want, _ = model.predict(np.asarray(obs_s).reshape(-1), deterministic=True)
            assert a.shape == (8,) and a.dtype == np.float32
            np.testing.assert_allclose(a, want, atol=1e-6)
            obs_b, *_ = blind.step(a)
            obs_s, *_ = seen.step(a)
        # the GPU path pads batched torch obs the same way as the numpy path
        raw = torch.arange(2 * 35, dtype=torch.float32).reshape(2, 35)
        np.testing.assert_array_equal(seen.observation(raw).numpy(), seen.observation(raw.numpy()))
    finally:
        blind.close()
        seen.close()
    d = expert.describe()
    assert d["name"] == "ppo" and d["trained_on"] == PUSH_ID and len(d["checkpoint_sha256"]) == 64


def test_ppo_spec_errors(push_cli_expert, tmp_path):
    with pytest.raises(BadInput, match="needs a checkpoint"):
        make_expert("ppo", PUSH_ID)
    with pytest.raises(BadInput, match="no such PPO checkpoint"):
        make_expert(f"ppo:{tmp_path / 'nope.zip'}", PUSH_ID)
    with pytest.raises(BadInput, match="trained for PushCube-v1, not PickCube-v1"):
        make_expert(f"ppo:{push_cli_expert}", PICK_ID)
    broken = tmp_path / "broken"
    broken.mkdir()
    for name in ("layout.json", "manifest.json"):
        (broken / name).write_text((push_cli_expert / name).read_text())
    (broken / "model.zip").write_bytes(b"not a zip")
    with pytest.raises(BadInput, match="not a loadable stable-baselines3"):
        make_expert(f"ppo:{broken / 'model.zip'}", PUSH_ID)


def test_generate_rolls_out_ppo_expert(push_cli_expert, run_cli, tmp_path):
    """`demokit generate --expert ppo:DIR` records the (barely trained) expert; failures kept on request."""
    from demokit.formats.maniskill.read import ManiSkillSource

    out = tmp_path / "gen"
    rc, _, err = run_cli(
        "generate",
        "--env",
        PUSH_ID,
        "--expert",
        f"ppo:{push_cli_expert}",
        "--n",
        "1",
        "--max-attempts",
        "2",
        "--max-episode-steps",
        "10",
        "--keep-failed",
        "--out",
        out,
    )
    assert rc in (0, 1), err
    counts = {}
    for name, folder in (("ok", out), ("failed", out / "failed")):
        if (folder / "trajectory.h5").exists():
            with ManiSkillSource(folder / "trajectory.h5") as src:
                assert src.control_mode == "pd_joint_delta_pos" and src.env_id == PUSH_ID
                counts[name] = len(src.records)
                assert all(r.elapsed_steps <= 10 for r in src.records)
    assert sum(counts.values()) == (1 if rc == 0 and counts.get("failed", 0) == 0 else 2)
    m = json.loads((out / "manifest.json").read_text())
    assert "ppo" in json.dumps(m["parameters"])


def test_keep_best_writes_and_evaluates_the_best_curve_points_weights(tmp_path, monkeypatch):
    """Curve success is made 100% at the first point only: that point's weights are written and evaluated."""
    import demokit.experts.ppo as ppo
    import demokit.experts.ppo_train as ppo_train

    real = ppo.evaluate_policy
    seen: list[dict[str, torch.Tensor]] = []

    def first_point_succeeds(model, env, seeds, deterministic=True):
        rows = real(model, env, seeds[:1], deterministic)
        seen.append({k: v.detach().clone() for k, v in model.policy.state_dict().items()})
        return [dict(r, success=len(seen) == 1, success_at_end=len(seen) == 1) for r in rows]

    monkeypatch.setattr(ppo_train, "evaluate_policy", first_point_succeeds)
    res = _tiny(PUSH_ID, tmp_path / "e", timesteps=192, eval_every=64)
    assert len(seen) == 4  # curve points at 64, 128 and 192 timesteps, then the final evaluation
    assert (res["kept"], res["kept_timesteps"], res["kept_curve_success"]) == ("best", 64, 1.0)
    assert res["timesteps"] == 192
    saved = load_model(tmp_path / "e" / ppo.MODEL_FILE).policy.state_dict()
    assert all(torch.equal(saved[k], seen[0][k]) for k in saved)
    assert any(not torch.equal(seen[2][k], seen[0][k]) for k in saved)  # training did move the weights
    assert all(torch.equal(seen[3][k], seen[0][k]) for k in saved)  # the final evaluation used them
    manifest = json.loads((tmp_path / "e" / "manifest.json").read_text())
    assert manifest["parameters"]["keep"] == "best" and manifest["results"]["kept_timesteps"] == 64


def test_keep_refuses_unknown_choice(tmp_path):
    with pytest.raises(BadInput, match="`keep`: 'middle'"):
        _tiny(PUSH_ID, tmp_path / "e", keep="middle")


def test_unseeded_resets_do_not_depend_on_the_global_torch_rng():
    """SB3 auto-resets without a seed, and seeds torch only in its own process: the start of each episode
    after the first must come from the env's seeded RNG, not from whatever torch's global RNG holds."""
    from demokit.experts.ppo_env import make_cpu_env

    env = make_cpu_env(PUSH_ID, layout_for([PUSH_ID], "tail"), "pd_ee_delta_pos", max_episode_steps=16)
    starts = []
    for global_seed in (1, 2):
        env.reset(seed=0)
        torch.manual_seed(global_seed)
        starts.append([env.reset()[0] for _ in range(2)])
    env.close()
    assert not np.array_equal(starts[0][0], starts[0][1])  # still a fresh start per episode
    np.testing.assert_array_equal(np.stack(starts[0]), np.stack(starts[1]))


@pytest.mark.slow
def test_same_seed_trains_the_same_expert_with_subprocess_envs(tmp_path):
    config = PPOConfig(n_steps=32, batch_size=32, n_epochs=2)
    for name in "ab":  # 16-step episodes: each env auto-resets three times before the last update
        _tiny(PUSH_ID, tmp_path / name, timesteps=128, n_envs=2, ppo=config)

    def curve(name: str) -> list[list[str]]:
        rows = list(csv.reader((tmp_path / name / "curve.csv").open()))
        wall = rows[0].index("wall_s")
        return [r[:wall] + r[wall + 1 :] for r in rows]

    assert curve("a") == curve("b")
    pa = load_model(tmp_path / "a" / "model.zip").policy.state_dict()
    pb = load_model(tmp_path / "b" / "model.zip").policy.state_dict()
    assert all(torch.equal(pa[k], pb[k]) for k in pa)
