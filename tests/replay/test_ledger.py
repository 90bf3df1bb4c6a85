"""The replay ledger: per source episode, success before/after, first divergence, largest deviation, retries;
its place in the manifest; ``audit --replay`` reading it instead of simulating."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from fixture_files import PUSH, patch_everywhere
from vizaudit_data import edit_copy

from demokit.hashing import sha256_file
from demokit.replay import ReplayOptions, replay_file
from demokit.replay.core import retry_switch
from demokit.replay.ledger import DIVERGENCE_TOL_M, Ledger, deviation, read_ledger

TARGET = "pd_ee_delta_pos"
HELD_FROM = 30  # PushCube's recorded cube moves past 1 cm from state 45 on (episode 2): the arm held still
# from action 30 never pushes it


def _states(t: int, cube_shift_from: int | None = None, shift: float = 0.0) -> dict:
    """Env states of T+1 = ``t`` states: a cube, a table (static), a 9-joint robot (13 + 9 + 9 wide)."""
    cube = np.zeros((t, 13), np.float32)
    cube[:, 0] = np.linspace(0.0, 0.1, t)
    if cube_shift_from is not None:
        cube[cube_shift_from:, 1] += shift
    table = np.zeros((t, 13), np.float32)
    robot = np.zeros((t, 31), np.float32)
    robot[:, 13:22] = np.linspace(0.0, 1.0, t)[:, None]
    return {"actors": {"cube": cube, "table-workspace": table}, "articulations": {"panda": robot}}


def test_deviation_finds_the_first_state_past_the_tolerance():
    recorded = _states(50)
    same = deviation(recorded, _states(50))
    assert same.first_divergence_step is None and same.max_deviation_m == 0.0 and same.compared_states == 50
    moved = deviation(recorded, _states(50, 20, 0.05))
    assert moved.first_divergence_step == 20 and moved.max_deviation_step == 20
    assert moved.max_deviation_m == pytest.approx(
        0.05, abs=1e-6
    ) and moved.final_deviation_m == pytest.approx(0.05, abs=1e-6)
    small = deviation(recorded, _states(50, 10, DIVERGENCE_TOL_M / 2))
    assert small.first_divergence_step is None and small.max_deviation_m > 0


def test_deviation_ignores_static_actors_and_compares_the_shorter_length():
    recorded, replayed = _states(40), _states(44)  # the same ramps, the replay 4 steps longer
    replayed["actors"]["table-workspace"][:, :3] = 1.0  # a table is not an object: not compared
    replayed["articulations"]["panda"][:, 15] += 0.2
    d = deviation(recorded, replayed)
    assert d.compared_states == 40 and d.first_divergence_step is None
    assert d.max_deviation_m == pytest.approx(0.1 * (1 - 39 / 43), abs=1e-6) and d.max_deviation_step == 39
    assert d.final_deviation_m == 0.0  # the two ends: both cubes at x = 0.1
    assert d.max_joint_deviation_rad == pytest.approx(0.2, abs=1e-6)
    tables = [{"actors": {"table-workspace": s["actors"]["table-workspace"]}} for s in (recorded, replayed)]
    assert deviation(*tables).max_deviation_m == 0.0 and deviation(*tables).compared_states == 0


def test_retry_switch_is_what_maniskill_allows():
    """ManiSkill's replay_cpu_sim asserts use_env_states only without a control-mode conversion."""
    assert retry_switch("pd_joint_pos", ReplayOptions(TARGET, "state")) == "use_first_env_state"
    assert retry_switch("pd_joint_pos", ReplayOptions(None, "state")) == "use_env_states"
    assert retry_switch("pd_joint_pos", ReplayOptions("pd_joint_pos", "rgb")) == "use_env_states"
    assert retry_switch("pd_joint_pos", ReplayOptions(None, "state", use_env_states=True)) is None
    assert retry_switch("pd_joint_pos", ReplayOptions(TARGET, "state", retry=False)) is None


def _held(eps) -> None:
    """Source episode 2 (the third copied): its arm held still from action ``HELD_FROM`` on, its recorded env
    states and success left as they were, so its replay leaves them and fails."""
    ep = eps[2]
    ep.actions[HELD_FROM:] = ep.actions[HELD_FROM]


@pytest.fixture(scope="module")
def replays(tmp_path_factory):
    """PushCube episodes 0, 1 and a held-still 2, pd_joint_pos -> pd_ee_delta_pos + state, 1 and 2 workers."""
    root = tmp_path_factory.mktemp("ledger")
    src = edit_copy(PUSH, root / "src" / "trajectory.h5", [0, 1, 2], _held)
    r1 = replay_file(src, root / "w1", ReplayOptions(TARGET, "state", workers=1, shard_size=1))
    r2 = replay_file(src, root / "w2", ReplayOptions(TARGET, "state", workers=2, shard_size=1))
    return r1, r2


def test_ledger_rows_of_a_conversion(replays):
    r1, _ = replays
    led = json.loads(r1.ledger.read_text())
    assert led["kind"] == "demokit-replay-ledger" and led["tolerance_m"] == DIVERGENCE_TOL_M
    rows = led["episodes"]
    assert [r["source_id"] for r in rows] == [0, 1, 2]
    assert [r["episode_id"] for r in rows] == [0, 1, None]
    src = json.loads(PUSH.with_suffix(".json").read_text())["episodes"]
    for row in rows[:2]:
        assert row["outcome"] == "converted" and row["retried"] is False and row["first_try"] is None
        assert row["success_before"] is True and row["success_after"] is True
        assert row["episode_seed"] == src[row["source_id"]]["episode_seed"]
        assert row["steps_before"] == src[row["source_id"]]["elapsed_steps"] and row["steps_after"] > 0
        for k in ("max_deviation_m", "final_deviation_m", "max_joint_deviation_rad"):
            assert math.isfinite(row[k]) and 0 <= row[k]
        assert row["max_deviation_m"] < DIVERGENCE_TOL_M and row["first_divergence_step"] is None
        assert row["compared_states"] == min(row["steps_before"], row["steps_after"]) + 1
    assert led["counts"] == {
        "episodes": 3, "converted": 2, "retried": 1, "converted_on_retry": 0, "kept_failed": 0, "lost": 1,
        "diverged": 1,
    }  # fmt: skip


def test_a_failed_episode_shows_its_divergence_and_is_retried(replays):
    r1, _ = replays
    bad = read_ledger(r1.ledger).rows[2]
    assert bad.outcome == "lost" and bad.reason_code == "replay_failed" and bad.success_before is True
    first, retry = bad.attempts
    assert (first.replay, retry.replay) == ("actions", "use_first_env_state")
    assert first.success is False and retry.success is False
    for a in (first, retry):
        assert a.deviation is not None and HELD_FROM < a.deviation.first_divergence_step <= 64
        assert a.deviation.max_deviation_m > 0.05  # the recorded cube went 11 cm, the replayed one stayed
    assert r1.retry == "use_first_env_state" and r1.retried == [2] and r1.converted_on_retry == 0
    assert [d["source_id"] for d in r1.dropped] == [2] and "nor did its retry" in r1.dropped[0]["reason"]
    assert ", 1 retried (with use_first_env_state, 0 converted), 1 lost: 2 (replay_failed) in " in r1.line()
    assert r1.line().startswith("replay: 2 of 3 episodes converted to pd_ee_delta_pos + state, ")


def test_workers_do_not_change_the_output_or_the_ledger(replays):
    r1, r2 = replays
    for a, b in ((r1.h5, r2.h5), (r1.json, r2.json), (r1.ledger, r2.ledger)):
        assert sha256_file(a) == sha256_file(b), a.name


def test_the_manifest_lists_the_ledger_and_sums_it_up(replays):
    from demokit.integrity import manifest_problems

    r1, _ = replays
    m = json.loads(r1.manifest.read_text())
    (entry,) = [e for e in m["outputs"] if e["role"] == "ledger"]
    assert entry["path"].endswith("replay_ledger.json") and entry["sha256"] == sha256_file(r1.ledger)
    s = m["results"]["ledger"]
    assert (s["converted"], s["retried"], s["lost"], s["retried_ids"], s["lost_ids"]) == (2, 1, 1, [2], [2])
    assert s["file"] == "replay_ledger.json" and s["retry"] == "use_first_env_state"
    assert m["parameters"]["retry"] == "use_first_env_state"
    assert manifest_problems(r1.out)[0] == []


def _no_simulator(monkeypatch):
    import mani_skill.trajectory.replay_trajectory as rt

    import demokit.audit.drift
    import demokit.sim

    def refuse(*a, **k):
        raise AssertionError("audit --replay built an env or ran ManiSkill's replay")

    patch_everywhere(monkeypatch, demokit.sim, "make_env", refuse)  # drift's own binding too
    monkeypatch.setattr(rt, "main", refuse)
    monkeypatch.setattr(demokit.audit.drift, "resimulate", refuse)


def test_audit_replay_reads_the_ledger_without_simulating(replays, monkeypatch):
    from demokit.audit import audit_dataset

    r1, _ = replays
    _no_simulator(monkeypatch)
    rep = audit_dataset(r1.h5, replay=True)
    s = rep.replay
    assert s["source"] == "ledger" and s["ledger"] == str(r1.ledger) and s["episodes"] == 2
    assert set(s["per_episode"]) == {"0", "1"} and s["per_episode"]["1"]["source_id"] == 1
    assert s["counts"] == {"episodes": 3, "converted": 2, "retried": 1, "lost": 1}
    assert s["lost_source_ids"] == [2] and s["retried_source_ids"] == [2]
    assert s["max_position_drift_m"] < DIVERGENCE_TOL_M and rep.of("replay_drift") == []
    assert "replay_drift" in rep.checks


def test_audit_replay_warns_of_a_kept_diverged_episode(replays, monkeypatch, tmp_path):
    """A ledger row that left its recorded states (written into a copy of the output, its manifest re-hashed)
    is a replay_drift warning at that episode and state, read without simulating."""
    import shutil

    from demokit.audit import audit_dataset

    r1, _ = replays
    out = shutil.copytree(r1.out, tmp_path / "copy")
    doc = json.loads((out / "replay_ledger.json").read_text())
    doc["episodes"][1].update(first_divergence_step=12, max_deviation_m=0.04)
    (out / "replay_ledger.json").write_text(json.dumps(doc))
    m = json.loads((out / "manifest.json").read_text())
    for e in m["outputs"]:
        if e["role"] == "ledger":
            e["sha256"] = sha256_file(out / "replay_ledger.json")
    (out / "manifest.json").write_text(json.dumps(m))
    _no_simulator(monkeypatch)
    (f,) = audit_dataset(out / "trajectory.h5", replay=True).of("replay_drift")
    assert (f.severity, f.episodes, f.start) == ("warning", (1,), 12) and "source episode 1" in f.message


def test_audit_replay_does_not_trust_a_ledger_its_manifest_does_not_vouch_for(replays, monkeypatch, tmp_path):
    import shutil

    import demokit.audit.drift
    from demokit.audit import audit_dataset

    r1, _ = replays
    out = shutil.copytree(r1.out, tmp_path / "edited")
    doc = json.loads((out / "replay_ledger.json").read_text())
    (out / "replay_ledger.json").write_text(json.dumps(doc))  # other bytes than the manifest's SHA-256
    calls = []
    monkeypatch.setattr(demokit.audit.drift, "check_replay", lambda v, e, c: (calls.append(1), ([], {}))[1])
    rep = audit_dataset(out / "trajectory.h5", replay=True)
    assert calls == [1] and "simulated again" in rep.replay["note"] and "SHA-256" in rep.replay["note"]


def test_cli_audit_replay_reads_the_ledger(replays, monkeypatch, run_cli, tmp_path):
    r1, _ = replays
    _no_simulator(monkeypatch)
    report = tmp_path / "audit.json"
    rc, _, err = run_cli("audit", r1.h5, "--replay", "--out", report)
    assert rc == 0, err
    assert json.loads(report.read_text())["replay"]["source"] == "ledger"


def test_a_first_try_failure_recovered_on_retry_keeps_source_order(tmp_path, monkeypatch):
    """Source episode 0's first try marked failed (ManiSkill's own record of it edited, in process): the
    retry with use_first_env_state converts it, and the output holds it first, the retry's episode."""
    import demokit.replay.core as core
    from demokit.formats.maniskill.read import ManiSkillSource

    real = core.replay_shard

    def first_try_of_0_fails(task):
        res = real(task)
        meta_path = res.out_h5[: -len(".h5")] + ".json"
        meta = json.loads(open(meta_path).read())
        if not task.args.get("use_first_env_state") and meta["episodes"][0]["episode_seed"] == seed0:
            meta["episodes"][0]["success"] = False
            open(meta_path, "w").write(json.dumps(meta))
        return res

    src = edit_copy(PUSH, tmp_path / "src" / "trajectory.h5", [0, 1])
    seed0 = json.loads(src.with_suffix(".json").read_text())["episodes"][0]["episode_seed"]
    monkeypatch.setattr(core, "replay_shard", first_try_of_0_fails)
    r = replay_file(src, tmp_path / "out", ReplayOptions(TARGET, "state", workers=1, shard_size=1))
    assert r.converted == 2 and r.retried == [0] and r.converted_on_retry == 1 and r.dropped == []
    led = read_ledger(r.ledger)
    assert [(x.source_id, x.episode_id, x.outcome) for x in led.rows] == [
        (0, 0, "converted_on_retry"),
        (1, 1, "converted"),
    ]
    assert led.rows[0].attempts[0].success is False and led.rows[0].attempts[1].success is True
    with ManiSkillSource(r.h5) as out:
        assert [rec.episode_seed for rec in out.records] == [seed0, led.rows[1].episode_seed]
    assert isinstance(Ledger.from_dict(json.loads(r.ledger.read_text())), Ledger)
