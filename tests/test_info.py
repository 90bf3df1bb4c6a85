from fixture_files import PICK, PUSH


def test_info_pushcube_fixture(run_cli):
    import json

    rc, out, _ = run_cli("info", PUSH, "--json")
    assert rc == 0
    info = json.loads(out)
    assert info["episodes"] == 120
    assert info["env_id"] == "PushCube-v1" and info["control_mode"] == "pd_joint_pos"
    assert set(info["duplicate_seeds"]) == {"60", "61"}
    assert info["max_episode_steps"] == 50
    assert info["episodes_over_step_limit"] == 120  # the planner's demos run 61-80 steps
    assert info["steps"]["min"] == 61 and info["steps"]["max"] == 80
    assert info["success_rate"] == 1.0 and info["obs"] == {}


def test_info_pickcube_fixture_human(run_cli):
    rc, out, _ = run_cli("info", PICK)
    assert rc == 0
    assert "PickCube-v1" in out and "120" in out and "60 (episodes" in out
