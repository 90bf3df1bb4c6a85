"""The README's main job on tiny defaults: every step runs and leaves what it promises."""

import json

from conftest import FIXTURES

from demokit.sources import open_source
from demokit.validation import validate


def test_main_job_tiny(tmp_path, run_cli):
    ws = tmp_path / "ws"
    rc, out, err = run_cli("pipeline", "--workspace", ws, "--fixtures", FIXTURES, "--tiny")
    assert rc == 0, err
    assert "main job finished: 12 steps" in err
    layout = json.loads((ws / "layout.json").read_text())
    assert layout["sizes"] == {"observation.state": 18, "observation.environment_state": 24}
    for env in ("PickCube-v1", "PushCube-v1"):
        merged = ws / "demos" / env / "merged" / "trajectory.h5"
        assert validate(merged) == []
        with open_source(merged) as src:
            assert len(src) == 6 and src.control_mode == "pd_ee_delta_pos"  # 4 replayed + 2 generated
        split = ws / "splits" / env / "merged" / "n3-seed0" / "trajectory.h5"
        assert validate(split) == []
        for fmt in ("lerobot", "zarr"):
            export = ws / "exports" / fmt / env / "merged" / "n3-seed0"
            assert json.loads((export / "manifest.json").read_text())["kind"] == "export"
            with open_source(export) as src:
                assert len(src) == 3
            assert (ws / "data_cards" / f"{fmt}-{env}-merged-n3-seed0.md").is_file()
        assert (ws / "audits" / f"lerobot-{env}-merged-n3-seed0.json").is_file()
        assert (ws / "audits" / f"{env}-merged.rrd").stat().st_size > 0
    for env in ("PickCube-v1", "PushCube-v1"):  # a policy per task, each evaluated; rates in the table
        report = json.loads((ws / "runs" / f"eval-{env}" / "report.json").read_text())
        assert report["episodes"] == 1 and report["env_id"] == env
        assert validate(ws / "runs" / f"eval-{env}" / "trajectory.h5") == []
        assert f"{env}: success_once " in err  # the final summary line

    rc, _, err = run_cli(
        "pipeline", "--workspace", ws, "--fixtures", FIXTURES, "--tiny", "--only", "subsample"
    )
    assert rc == 0 and "up to date" in out + err or rc == 0, err  # re-runnable step by step
