"""demokit audit: each planted defect is found at its episode and frame; clean data reports nothing."""

from __future__ import annotations

import json

import numpy as np
import pytest
from fixture_files import PICK, PUSH
from vizaudit_data import CLEAN_IDS, CLEAN_LIMIT, clean_copy, splice

from demokit.audit import audit_dataset
from demokit.errors import BadInput

E = 2  # the episode (index into CLEAN_IDS) a defect is planted in
EID = CLEAN_IDS[E]  # its id


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    return clean_copy(tmp_path_factory.mktemp("clean") / "trajectory.h5")


def planted(tmp_path, edit):
    return clean_copy(tmp_path / "planted" / "trajectory.h5", edit)


def only(report, check):
    found = report.of(check)
    assert found, f"{check} not reported; findings: {[f.line() for f in report.findings]}"
    return found


def test_clean_data_reports_nothing(clean):
    r = audit_dataset(clean)
    assert r.episodes == len(CLEAN_IDS) and r.step_limit == CLEAN_LIMIT
    assert r.findings == [], [f.line() for f in r.findings]


def test_nan(tmp_path):
    def edit(eps):
        eps[E].actions[13, 0] = np.nan

    # NaN is bad input (the schema check every reader runs), not a finding: one line, exit 2
    with pytest.raises(BadInput, match=rf"episode {EID}: actions has NaN/Inf at steps 13"):
        audit_dataset(planted(tmp_path, edit))


def test_step_limit(tmp_path):
    def edit(eps):  # the episode goes on after its end, retracing its path: longer than the limit
        ep = eps[E]
        t = ep.num_steps
        extra = CLEAN_LIMIT + 5 - t
        a = np.concatenate([ep.actions, ep.actions[::-1][:extra]])
        idx = np.concatenate([np.arange(t + 1), np.arange(t - 1, t - 1 - extra, -1)])
        splice(ep, a, idx)
        ep.success = np.ones(len(a), dtype=bool)

    (f,) = only(audit_dataset(planted(tmp_path, edit)), "step_limit")
    assert (f.episodes, f.start, f.end) == ((EID,), CLEAN_LIMIT, CLEAN_LIMIT + 4)


def test_short_and_length_outlier(tmp_path):
    def edit(eps):
        ep = eps[E]
        splice(ep, ep.actions[:10], np.arange(11))

    r = audit_dataset(planted(tmp_path, edit))
    (s,) = only(r, "short")
    assert (s.episodes, s.start, s.end) == ((EID,), 0, 9) and "horizon 16" in s.message
    (o,) = only(r, "length_outlier")
    assert o.episodes == (EID,) and o.details["steps"] == 10


def test_success_false_at_end(tmp_path):
    def edit(eps):
        eps[E].success[-4:] = False

    (f,) = only(audit_dataset(planted(tmp_path, edit)), "success")
    assert f.episodes == (EID,) and f.severity == "error" and f.start == f.end


def test_idle_middle(tmp_path):
    def edit(eps):  # 15 frames where the arm holds still and the command does not change, from frame 30
        ep = eps[E]
        t = ep.num_steps
        a = np.concatenate([ep.actions[:30], np.repeat(ep.actions[29:30], 15, axis=0), ep.actions[30:]])
        idx = np.concatenate([np.arange(31), np.full(15, 30), np.arange(31, t + 1)])
        splice(ep, a, idx)

    (f,) = only(audit_dataset(planted(tmp_path, edit)), "idle")
    assert (f.episodes, f.start, f.end, f.details["where"]) == ((EID,), 30, 44, "middle")


def test_saturated(tmp_path):
    from demokit.action_spec import action_spec

    high = action_spec("PickCube-v1", "pd_joint_pos").high[0]

    def edit(eps):
        eps[E].actions[20:30, 0] = high

    found = only(audit_dataset(planted(tmp_path, edit)), "saturated")
    assert [(f.episodes, f.start, f.end, f.details["dim"]) for f in found] == [((EID,), 20, 29, "joint0")]


def test_action_jump(tmp_path):
    def edit(eps):
        eps[E].actions[25, 1] += 0.5

    found = only(audit_dataset(planted(tmp_path, edit)), "action_jump")
    assert [(f.episodes, f.start, f.details["dim"]) for f in found] == [((EID,), 25, "joint1")]


def test_gripper_chatter(tmp_path):
    def edit(eps):
        a = eps[E].actions
        v = a[29, 7]
        a[30:36, 7] = [-v, v, -v, v, -v, v]

    (f,) = only(audit_dataset(planted(tmp_path, edit)), "gripper_chatter")
    assert f.episodes == (EID,) and f.start == 30


def test_constant_dim(tmp_path):
    def edit(eps):
        for ep in eps:
            ep.actions[:, 6] = 0.5

    (f,) = only(audit_dataset(planted(tmp_path, edit)), "constant_dim")
    assert f.details == {"group": "actions", "dims": ["joint6"]} and f.episodes == tuple(CLEAN_IDS)


def test_duplicates(tmp_path):
    def edit(eps):
        eps[5].record.episode_seed = eps[3].record.episode_seed
        eps[5].record.reset_kwargs = dict(eps[3].record.reset_kwargs)
        for key in ("actions", "env_states", "success", "terminated", "truncated"):
            setattr(eps[6], key, getattr(eps[1], key))

    r = audit_dataset(planted(tmp_path, edit))
    (s,) = only(r, "duplicate_seed")
    assert s.episodes == (CLEAN_IDS[3], CLEAN_IDS[5]) and s.details["seed"] == CLEAN_IDS[3]
    (d,) = only(r, "duplicate_data")
    assert d.episodes == (CLEAN_IDS[1], CLEAN_IDS[6]) and d.severity == "error"


@pytest.mark.parametrize("path, seeds", [(PUSH, {60: [58, 60], 61: [59, 61]}), (PICK, {60: [59, 60]})])
def test_shared_fixtures_name_duplicated_seeds(path, seeds):
    r = audit_dataset(path)
    assert {f.details["seed"]: list(f.episodes) for f in r.of("duplicate_seed")} == seeds
    assert r.of("step_limit") and all(f.start == 50 and f.end >= 50 for f in r.of("step_limit"))


def test_cli_json_strict_and_report_file(tmp_path, run_cli):
    def edit(eps):
        eps[E].success[-1] = False

    path = planted(tmp_path, edit)
    out = tmp_path / "report.json"
    rc, stdout, _ = run_cli("audit", path, "--json", "--strict", "--out", out)
    data = json.loads(stdout)
    assert rc == 1 and data["counts"]["error"] == 1 and data["findings"][0]["episodes"] == [EID]
    assert json.loads(out.read_text())["findings"] == data["findings"]
    rc, _, err = run_cli("audit", path, "--out", out)
    assert rc == 2 and "already exists" in err
    rc, stdout, _ = run_cli("audit", path)
    assert rc == 0 and "success" in stdout


def test_cli_report_goes_to_workspace_audits(tmp_path, run_cli, monkeypatch, clean):
    from demokit.workspace_init import init_workspace

    ws = init_workspace(tmp_path / "ws", ["PickCube-v1"])
    data = ws.demo_dir("PickCube-v1", "clean")
    data.mkdir(parents=True)
    for suffix in (".h5", ".json"):
        (data / f"trajectory{suffix}").write_bytes(clean.with_suffix(suffix).read_bytes())
    monkeypatch.chdir(ws.root)
    rc, _, err = run_cli("audit", data / "trajectory.h5", "--strict")
    report = ws.root / "audits" / "PickCube-v1-clean.json"
    assert rc == 0 and report.is_file() and json.loads(report.read_text())["findings"] == []


def test_bad_input_is_one_line(tmp_path, run_cli):
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"not hdf5")
    bad.with_suffix(".json").write_text("{}")
    rc, _, err = run_cli("audit", bad)
    assert rc == 2 and err.count("\n") == 1 and "error" in err


@pytest.mark.slow
def test_replay_drift(tmp_path):
    """--replay re-simulates from the first stored state: stored states moved from frame 20 drift there."""
    from vizaudit_data import edit_copy

    def shift(eps):
        cube = eps[0].env_states["actors"]["cube"]
        cube[20:, 0] += 0.05

    clean = edit_copy(PICK, tmp_path / "c" / "trajectory.h5", [0])
    bad = edit_copy(PICK, tmp_path / "b" / "trajectory.h5", [0], shift)
    r = audit_dataset(clean, replay=True, step_limit=1000)
    assert r.of("replay_drift") == [] and r.replay["max_position_drift_m"] < 0.01
    (f,) = only(audit_dataset(bad, replay=True, step_limit=1000), "replay_drift")
    assert (f.episodes, f.start) == ((0,), 20) and f.details["max_position_drift_m"] > 0.04


def test_the_report_holds_the_demonstrator_numbers(clean, tmp_path, run_cli):
    """What merge and export compare between sources, for this one dataset: in the JSON and on one line."""
    from fixture_files import other_demonstrator

    from demokit.audit import AuditReport

    r = audit_dataset(clean)
    d = r.demonstrator
    assert d is not None and d.episodes == len(CLEAN_IDS) and d.env_id == "PickCube-v1"
    assert d.median_length == float(np.median([e.num_steps for e in _episodes(clean)]))
    assert d.saturation == 0.0 and 0 < d.smoothness < 0.01 and len(d.action_min) == 8
    assert AuditReport.from_dict(json.loads(json.dumps(r.to_dict()))).demonstrator == d
    rc, stdout, _ = run_cli("audit", clean)
    assert rc == 0 and f"demonstrator: median {d.median_length:g} steps" in stdout
    other = audit_dataset(other_demonstrator(clean, tmp_path / "other" / "trajectory.h5", CLEAN_IDS[:3]))
    assert other.demonstrator.saturation == 1.0 and other.demonstrator.smoothness == pytest.approx(1.0)
    rc, stdout, _ = run_cli("audit", other.path, "--json")
    assert json.loads(stdout)["demonstrator"]["saturation"] == 1.0


def _episodes(path):
    from demokit.dataset_view import DatasetView

    with DatasetView(path) as view:
        return list(view.episodes())
