"""demokit viz: the .rrd reads back with Rerun's own API, with the expected entities and row counts."""

from __future__ import annotations

import json

import numpy as np
import pytest
import rerun.dataframe as rd
from fixture_files import PICK, write_subset
from vizaudit_data import edit_copy

from demokit.layout import layout_for
from demokit.registry import open_source
from demokit.viz import write_recording


def entities(rec) -> set[str]:
    return {c.entity_path for c in rec.schema().component_columns()}


def rows(rec, entity: str, index: str = "frame") -> int:
    return rec.view(index=index, contents=entity).select().read_all().num_rows


def test_state_obs_recording(state_obs, tmp_path):
    out = tmp_path / "push.rrd"
    r = write_recording(state_obs, out=out)
    rec = rd.load_recording(out)
    ents = entities(rec)
    with open_source(state_obs) as src:
        lengths = [int(n) for n in src.lengths()]
    lay = layout_for(["PushCube-v1"])
    state_names = [n for n in lay.task_dim_names("PushCube-v1", "observation.state") if n != "pad"]
    env_names = [n for n in lay.task_dim_names("PushCube-v1", "observation.environment_state") if n != "pad"]
    want = {f"/action/{n}" for n in ("ee.dx", "ee.dy", "ee.dz", "gripper")}
    want |= {f"/observation.state/{n}" for n in state_names}
    want |= {f"/observation.environment_state/{n}" for n in env_names}
    want |= {"/success", "/world/ee", "/world/object", "/world/goal", "/findings"}
    want |= {f"/world/ee_path/{i}" for i in range(len(lengths))}
    assert want <= ents, sorted(want - ents)
    assert r.episodes == 2 and r.frames == sum(n + 1 for n in lengths)
    assert rows(rec, "/action/ee.dx") == sum(lengths)  # one row per action
    assert rows(rec, "/observation.state/agent/qpos.0") == sum(n + 1 for n in lengths)  # per state
    assert rows(rec, "/world/ee") == sum(n + 1 for n in lengths)
    assert rows(rec, "/action/ee.dx", index="step") == max(lengths)  # steps 0..T-1 inside each episode
    # values round-trip: the first episode's first action
    t = rec.view(index="frame", contents="/action/ee.dy").select().read_all()
    with open_source(state_obs) as src:
        first = next(src.episodes())
    got = np.array([v[0] for v in t.column("/action/ee.dy:Scalars:scalars").to_pylist()[: lengths[0]]])
    assert np.allclose(got, first.actions[:, 1])


def test_findings_are_text_logs_on_their_frames(state_obs, tmp_path):
    out = tmp_path / "f.rrd"
    write_recording(state_obs, out=out, episodes="1")
    t = rd.load_recording(out).view(index="frame", contents="/findings").select().read_all().to_pydict()
    texts = [x[0] for x in t["/findings:TextLog:text"]]
    hit = [i for i, x in enumerate(texts) if "step_limit" in x]
    assert hit and t["step"][hit[0]] == 50 and t["episode"][hit[0]] == 1  # PushCube's limit is 50 steps


def test_env_states_and_tcp_path_from_kinematics(tmp_path):
    """Without observations: env-state series, object points and a TCP path by forward kinematics."""
    src = write_subset(PICK, tmp_path / "pick" / "trajectory.h5", [0])
    out = tmp_path / "pick.rrd"
    write_recording(src, out=out)
    rec = rd.load_recording(out)
    ents = entities(rec)
    assert {"/env_states/actors/cube/p.x", "/env_states/articulations/panda/qpos.0", "/world/cube"} <= ents
    assert {"/world/goal_site", "/world/ee", "/world/ee_path/0", "/action/joint6", "/action/gripper"} <= ents
    assert "/world/table-workspace" not in ents
    ee = rec.view(index="frame", contents="/world/ee").select().read_all()
    p = np.array(ee.column("/world/ee:Points3D:positions").to_pylist()[0][0])
    assert 0.0 < p[2] < 0.5 and abs(p[0]) < 0.3  # the TCP hovers above the table near the origin


def test_camera_frames(tmp_path):
    def add_camera(eps):
        for ep in eps:
            n = ep.num_steps + 1
            ep.obs = {"sensor_data": {"base_camera": {"rgb": np.full((n, 8, 6, 3), 7, dtype=np.uint8)}}}

    src = edit_copy(PICK, tmp_path / "cam" / "trajectory.h5", [0], add_camera)
    meta = json.loads(src.with_suffix(".json").read_text())
    meta["env_info"]["env_kwargs"]["obs_mode"] = "rgb"  # what the camera observations are
    src.with_suffix(".json").write_text(json.dumps(meta))
    out = tmp_path / "cam.rrd"
    write_recording(src, out=out)
    rec = rd.load_recording(out)
    with open_source(src) as s:
        n = int(s.lengths()[0]) + 1
    assert rows(rec, "/camera/sensor_data_base_camera_rgb") == n


def test_cli_refuses_overwrite_and_bad_episodes(state_obs, tmp_path, run_cli):
    out = tmp_path / "x.rrd"
    rc, _, err = run_cli("viz", state_obs, "--out", out, "--episodes", "0")
    assert rc == 0 and out.is_file()
    rc, _, err = run_cli("viz", state_obs, "--out", out)
    assert rc == 2 and "already exists" in err and err.count("\n") == 1
    rc, _, err = run_cli("viz", state_obs, "--out", tmp_path / "y.rrd", "--episodes", "0,7")
    assert rc == 2 and "no episode 7" in err and not (tmp_path / "y.rrd").exists()
    rc, _, err = run_cli("viz", state_obs, "--out", tmp_path / "y.txt")
    assert rc == 2 and ".rrd" in err


def test_default_blueprint_is_stored(state_obs, tmp_path):
    """The .rrd carries a blueprint: time series, the 3D scene and the findings log, side by side."""
    import subprocess
    import sys
    from pathlib import Path

    out = tmp_path / "bp.rrd"
    write_recording(state_obs, out=out, episodes="0")
    rerun_cli = Path(sys.executable).with_name("rerun")
    text = subprocess.run(
        [rerun_cli, "rrd", "print", "-vvv", out], capture_output=True, text=True, check=True
    ).stdout
    assert "Blueprint" in text
    for token in (
        "[TimeSeries]",
        "[3D]",
        "[TextLog]",
        "[/action]",
        "[/observation.state]",
        "[/world]",
        "[/findings]",
    ):
        assert token in text, token


def test_default_out_in_a_workspace_is_beside_the_audit(state_obs, tmp_path, monkeypatch, run_cli):
    """Inside a workspace, `demokit viz PATH` writes audits/<dataset>.rrd (the README's spec), else ./."""
    import shutil

    from demokit.workspace_init import init_workspace

    ws = init_workspace(tmp_path / "ws", ["PushCube-v1"])
    folder = ws.demo_dir("PushCube-v1", "mini")
    folder.mkdir(parents=True)
    shutil.copy(state_obs, folder / "trajectory.h5")
    shutil.copy(state_obs.with_suffix(".json"), folder / "trajectory.json")
    monkeypatch.chdir(ws.root)
    rc, _, err = run_cli("viz", "demos/PushCube-v1/mini", "--episodes", "0")
    assert rc == 0, err
    assert (ws.root / "audits" / "PushCube-v1-mini.rrd").is_file()
    assert not list(ws.root.glob("*.rrd"))
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli("viz", folder / "trajectory.h5", "--episodes", "0", "--force")
    assert rc == 0, err
    assert not list(tmp_path.glob("*.rrd"))  # a workspace dataset goes to its audits/ from anywhere
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    shutil.copy(state_obs, outside / "trajectory.h5")
    shutil.copy(state_obs.with_suffix(".json"), outside / "trajectory.json")
    rc, _, err = run_cli("viz", outside / "trajectory.h5", "--episodes", "0")
    assert rc == 0, err
    assert [p.name for p in tmp_path.glob("*.rrd")] == ["PushCube-v1-elsewhere.rrd"]


@pytest.mark.timeout(90)
def test_serve_starts_the_web_viewer_and_returns(state_obs):
    """`viz --serve`: the gRPC server and the web viewer come up (rerun 0.26.2 hung with a default blueprint)."""
    import socket
    import urllib.request

    from demokit.viz.rrd import start_server

    def free_port() -> int:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            return s.getsockname()[1]

    web, grpc = free_port(), free_port()
    r = start_server(state_obs, "0", web_port=web, grpc_port=grpc)
    assert r.episodes == 1 and r.url.startswith(f"http://localhost:{web}/?url=rerun+http://")
    assert str(grpc) in r.url
    assert urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=10).status == 200
