import json

from conftest import FIXTURES


def test_main_job_tiny(tmp_path, run_cli):
    ws = tmp_path / "ws"
    rc, out, err = run_cli("pipeline", "--workspace", ws, "--fixtures", FIXTURES, "--tiny")
    assert rc == 0, err
    assert (ws / "demokit.toml").is_file()
    layout = json.loads((ws / "layout.json").read_text())
    assert layout["sizes"] == {"observation.state": 18, "observation.environment_state": 24}
    assert "main job finished" in err
    rc, _, err = run_cli("pipeline", "--workspace", ws, "--fixtures", FIXTURES, "--tiny")
    assert rc == 0, err  # re-runnable
