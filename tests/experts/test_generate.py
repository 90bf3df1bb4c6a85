"""demokit generate: scripted experts recorded by RecordEpisode; validity, replay, identities, bad input."""

from __future__ import annotations

import json
import os
import signal

import numpy as np
import pytest

from demokit.experts.generation_params import GenerationRequest
from demokit.formats.maniskill.validate import validate
from demokit.hashing import sha256_file
from demokit.manifest import Manifest

ENV = "PushCube-v1"
SEED = 3000
N = 4


def _generate(req: GenerationRequest, out, seeds_of=None, **opts):
    """``generate_demos`` without a progress bar."""
    from demokit.experts.generate import RunOptions, generate_demos

    return generate_demos(req, out, RunOptions(progress=False, **opts), seeds_of)


@pytest.fixture(scope="module")
def push_gen(tmp_path_factory):
    """The uninterrupted, single-worker reference run every identity is checked against."""
    out = tmp_path_factory.mktemp("gen") / "push"
    res = _generate(GenerationRequest(ENV, "scripted", N, SEED, keep_failed=True), out)
    assert res.exit_code == 0 and res.successes == N and res.complete
    return out


def _sha(folder):
    return {f: sha256_file(folder / f) for f in ("trajectory.h5", "trajectory.json")}


def test_generated_file_is_valid_with_ids_seeds_and_manifest(push_gen):
    assert validate(push_gen / "trajectory.h5") == []
    data = json.loads((push_gen / "trajectory.json").read_text())
    eps = data["episodes"]
    assert [e["episode_id"] for e in eps] == list(range(N))
    seeds = [e["episode_seed"] for e in eps]
    assert seeds == sorted(seeds) and seeds[0] >= SEED
    assert all(e["reset_kwargs"]["seed"] == e["episode_seed"] for e in eps)
    assert all(e["success"] and e["control_mode"] == "pd_ee_delta_pos" for e in eps)
    # the smooth scripted expert needs more than the env's own 50 steps: the generator raises the limit
    assert data["env_info"]["env_id"] == ENV and data["env_info"]["max_episode_steps"] == 100
    m = Manifest.read(push_gen / "manifest.json")
    assert m.kind == "generation" and m.command and m.versions["mani-skill"] == "3.0.1"
    r = m.results
    assert r["successes"] == N and r["attempts"] == N + r["failures"] and r["complete"]
    assert r["success_rate"] == round(N / r["attempts"], 4)
    assert r["episode_length"]["count"] == N and 45 <= r["episode_length"]["min"] <= 100
    assert m.parameters["max_episode_steps"] == 100 and not m.parameters["max_episode_steps_is_env_default"]
    assert m.parameters["env_max_episode_steps"] == 50
    assert m.seeds["successful"] == seeds and m.seeds["attempted"][0] == SEED
    assert {o["path"] for o in m.outputs} >= {"trajectory.h5", "trajectory.json", "failed/trajectory.h5"}
    with __import__("h5py").File(push_gen / "trajectory.h5") as f:
        ep = f["traj_0"]
        assert ep["actions"].shape[1] == 4 and "env_states" in ep and ep["obs"].shape[1] == 35


def test_recorded_actions_replay_from_the_seed(push_gen):
    """Reset with the recorded seed (not the stored states) and step the recorded actions: still succeeds."""
    import h5py

    from demokit.sim import make_env

    info = json.loads((push_gen / "trajectory.json").read_text())
    kw = info["env_info"]["env_kwargs"]
    env = make_env(ENV, obs_mode="none", control_mode=kw["control_mode"], sim_backend=kw["sim_backend"])
    with h5py.File(push_gen / "trajectory.h5") as f:
        for rec in info["episodes"][:3]:
            g = f[f"traj_{rec['episode_id']}"]
            env.reset(**rec["reset_kwargs"])
            first = env.unwrapped.get_state_dict()
            np.testing.assert_allclose(
                first["actors"]["cube"][0].numpy(), g["env_states/actors/cube"][0], atol=1e-6
            )
            for a in g["actions"][()]:
                *_, info_step = env.step(a)
            assert bool(info_step["success"][0]), f"episode {rec['episode_id']} did not succeed on replay"
    env.close()


def test_sigterm_mid_run_then_resume_is_identical(push_gen, tmp_path, monkeypatch):
    """A SIGTERM in the middle of the 3rd episode leaves a valid file of the finished ones; --resume
    completes it to the uninterrupted run's bytes."""
    from demokit.experts.scripted_smooth import SmoothScriptedExpert as ScriptedExpert

    log = Manifest.read(push_gen / "manifest.json").results["attempt_log"]
    trigger = log[0]["steps"] + log[1]["steps"] + 3  # the 3rd step of the 3rd attempt
    act = ScriptedExpert.act
    calls = {"n": 0}

    def act_then_signal(self, env, obs):
        calls["n"] += 1
        if calls["n"] == trigger:
            os.kill(os.getpid(), signal.SIGTERM)
        return act(self, env, obs)

    monkeypatch.setattr(ScriptedExpert, "act", act_then_signal)
    out = tmp_path / "push"
    res = _generate(GenerationRequest(ENV, "scripted", N, SEED, keep_failed=True), out)
    assert res.stopped == "interrupted" and res.exit_code == 143 and not res.complete
    assert validate(out / "trajectory.h5") == []
    m = Manifest.read(out / "manifest.json")
    assert not m.results["complete"] and m.results["stopped"] == "interrupted"
    kept = json.loads((out / "trajectory.json").read_text())["episodes"]
    assert m.results["attempt_log"] == log[:2]  # the interrupted attempt is not counted as a failure
    assert len(kept) == sum(a["success"] for a in log[:2]) >= 1
    monkeypatch.setattr(ScriptedExpert, "act", act)
    done = _generate(GenerationRequest(), out, resume=True)
    assert done.complete and done.exit_code == 0
    assert _sha(out) == _sha(push_gen)
    assert sha256_file(out / "failed" / "trajectory.h5") == sha256_file(push_gen / "failed" / "trajectory.h5")
    resumed, first = Manifest.read(out / "manifest.json"), Manifest.read(push_gen / "manifest.json")
    assert resumed.results["resumed"]
    key = "max_episode_steps_is_env_default"  # the earlier run's answer, not flipped by the resume
    assert resumed.parameters[key] == first.parameters[key]


def test_resume_with_nothing_written_says_so(tmp_path, run_cli):
    """SIGINT during start-up leaves no --out: --resume says there is nothing to resume."""
    rc, _, err = run_cli("generate", "--resume", "--out", tmp_path / "never")
    assert rc == 2 and "nothing to resume" in err and len(err.strip().splitlines()) == 1, err


def test_resume_of_a_complete_run_changes_nothing(push_gen):
    before = _sha(push_gen)
    res = _generate(GenerationRequest(), push_gen, resume=True)
    assert res.stopped == "already complete" and res.exit_code == 0
    assert _sha(push_gen) == before


def test_max_attempts_stops_short_and_says_so(tmp_path, run_cli):
    rc, _, err = run_cli(
        "generate", "--env", ENV, "--expert", "scripted", "--n", "3", "--max-attempts", "3",
        "--max-episode-steps", "5", "--seed", str(SEED), "--out", tmp_path / "short",
    )  # fmt: skip
    assert rc == 1 and "stopped at --max-attempts" in err
    m = Manifest.read(tmp_path / "short" / "manifest.json")
    assert m.results["successes"] == 0 and m.results["attempts"] == 3
    assert m.parameters["max_episode_steps"] == 5 and not m.parameters["max_episode_steps_is_env_default"]
    assert all(r.startswith("time limit (5 steps)") for r in m.results["failure_reasons"])
    assert validate(tmp_path / "short" / "trajectory.h5") == []


@pytest.mark.parametrize(
    "args, message",
    [
        (["--env", "PushCub-v9", "--expert", "scripted", "--n", "2"], "unknown ManiSkill env id"),
        (["--env", ENV, "--expert", "oracle", "--n", "2"], "unknown expert 'oracle'"),
        (["--env", ENV, "--expert", "scripted", "--n", "0"], "--n must be at least 1"),
        (["--env", ENV, "--expert", "scripted", "--n", "5", "--max-attempts", "2"], "can never be reached"),
        (["--env", "PegInsertionSide-v1", "--expert", "scripted", "--n", "2"], "no scripted controller"),
        (["--env", ENV, "--expert", "scripted:slow", "--n", "2"], "takes a profile"),
        (["--env", ENV, "--expert", "scripted", "--n", "2", "--control-mode", "pd_joint_pos"], "acts in"),
        (["--env", ENV, "--expert", "ppo:/nonexistent/ckpt.zip", "--n", "2"], "ppo"),
    ],
)
def test_bad_input_is_one_line(args, message, tmp_path, run_cli):
    rc, _, err = run_cli("generate", *args, "--out", tmp_path / "x")
    assert rc == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and message.lower() in lines[0].lower() and "Traceback" not in err
    assert not (tmp_path / "x").exists()


def test_existing_output_needs_force(push_gen, run_cli):
    rc, _, err = run_cli("generate", "--env", ENV, "--expert", "scripted", "--n", "1", "--out", push_gen)
    assert rc == 2 and "--force" in err


def test_resume_with_different_parameters_is_refused(push_gen, run_cli):
    rc, _, err = run_cli("generate", "--resume", "--seed", "7", "--out", push_gen)
    assert rc == 2 and "differs from the earlier run" in err


def test_maniskill_replay_replays_the_generated_file(push_gen, tmp_path):
    """ManiSkill's own replay tool (its main, in this process) replays every generated episode."""
    import shutil

    from mani_skill.trajectory import replay_trajectory as rt

    copy = tmp_path / "trajectory.h5"
    shutil.copy(push_gen / "trajectory.h5", copy)
    shutil.copy(push_gen / "trajectory.json", copy.with_suffix(".json"))
    rt.main(rt.parse_args([f"--traj-path={copy}", "--save-traj", "-o", "state", "-b", "physx_cpu"]))
    replayed = tmp_path / "trajectory.state.pd_ee_delta_pos.physx_cpu.json"
    eps = json.loads(replayed.read_text())["episodes"]
    assert len(eps) == N and all(e["success"] for e in eps)
    assert [e["episode_seed"] for e in eps] == [
        e["episode_seed"] for e in json.loads((push_gen / "trajectory.json").read_text())["episodes"]
    ]


def test_inside_a_workspace_seeds_skip_the_workspace_demos_and_out_defaults(tmp_path, monkeypatch):
    """The fixture is a workspace source: generation from seed 8 skips every seed it uses."""
    from fixture_files import PUSH

    from demokit.resolve.generate import generation_out, seed_workspace
    from demokit.workspace_init import init_workspace

    used = {e["episode_seed"] for e in json.loads(PUSH.with_suffix(".json").read_text())["episodes"]}
    free = [s for s in range(8, 200) if s not in used][:2]
    assert free[1] - free[0] > 1  # the fixture's quirks leave gaps (failed planner seeds)
    ws = init_workspace(tmp_path / "ws", [ENV], [str(PUSH)])
    monkeypatch.chdir(ws.root)
    req = GenerationRequest(ENV, "scripted", 2, 8, max_attempts=2)
    target = generation_out(req, None)
    res = _generate(req, target, seeds_of=seed_workspace(target))
    out = ws.demo_dir(ENV, "scripted")
    assert res.out == out
    m = Manifest.read(out / "manifest.json")
    assert m.seeds["attempted"] == free
    assert m.seeds["skipped_reserved"] == sorted(s for s in used if free[0] <= s <= free[1])


def test_run_inside_a_workspace_with_out_elsewhere_still_skips_its_seeds(tmp_path, monkeypatch):
    """`cd ws && demokit generate --out /elsewhere` must not repeat the workspace's seeds (README seed policy)."""
    from fixture_files import PUSH

    from demokit.experts.generate import reserved_seeds
    from demokit.resolve.generate import seed_workspace
    from demokit.workspace_init import init_workspace

    used = {e["episode_seed"] for e in json.loads(PUSH.with_suffix(".json").read_text())["episodes"]}
    ws = init_workspace(tmp_path / "ws", [ENV], [str(PUSH)])
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()

    def reserved(out):
        return reserved_seeds(seed_workspace(out), out)

    monkeypatch.chdir(elsewhere)
    assert reserved(elsewhere / "gen") == set()
    monkeypatch.chdir(ws.root)
    assert reserved(elsewhere / "gen") == used
    assert reserved(tmp_path / "missing" / "gen") == used
    assert reserved(ws.demo_dir(ENV, "new") / "gen") == used
    monkeypatch.chdir(elsewhere)
    assert reserved(ws.demo_dir(ENV, "new") / "gen") == used  # an out inside it, from anywhere


def test_a_bug_in_the_expert_stops_the_run_instead_of_failing_an_episode(tmp_path, monkeypatch):
    """Only the expert's and the simulator's expected failures are an episode's failure; a bug raises."""
    from demokit.experts.scripted_smooth import SmoothScriptedExpert as ScriptedExpert

    def buggy_act(self, env, obs):
        return 1 / 0

    monkeypatch.setattr(ScriptedExpert, "act", buggy_act)
    out = tmp_path / "bug"
    with pytest.raises(ZeroDivisionError):
        _generate(GenerationRequest(ENV, "scripted", 1, SEED, max_attempts=1), out)
    assert not out.exists()


def test_an_expert_failure_is_the_episodes_failure_reason(tmp_path, monkeypatch):
    from demokit.experts import ExpertFailure
    from demokit.experts.scripted_smooth import SmoothScriptedExpert as ScriptedExpert

    def give_up(self, env, obs):
        raise ExpertFailure("no plan to the cube")

    monkeypatch.setattr(ScriptedExpert, "act", give_up)
    out = tmp_path / "fail"
    res = _generate(GenerationRequest(ENV, "scripted", 1, SEED, max_attempts=1), out)
    assert res.stopped == "max_attempts" and res.exit_code == 1 and res.successes == 0
    reasons = Manifest.read(out / "manifest.json").results["failure_reasons"]
    assert reasons == {"error: ExpertFailure: no plan to the cube": 1}


def test_an_expert_profile_is_not_taken_for_an_input(tmp_path, run_cli, monkeypatch):
    """``scripted:fast`` names a profile, not a file: an output folder called ``fast`` is not "the input"."""
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli("generate", "--env", ENV, "--expert", "scripted:fast", "--n", "1", "--out", "fast")
    assert rc == 0, err
    assert validate(tmp_path / "fast" / "trajectory.h5") == []
