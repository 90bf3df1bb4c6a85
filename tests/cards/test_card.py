"""demokit card: a Hugging Face dataset card rendered from manifests; fields equal the manifest values."""

from __future__ import annotations

import json

import pytest
from fixture_files import PUSH
from huggingface_hub import DatasetCard

from demokit.cards import write_card
from demokit.layout import layout_for
from demokit.manifest import Manifest
from demokit.portable import write_manifest

SPLIT_IDS = [3, 17, 5, 8, 9, 10, 11, 40]


@pytest.fixture
def dataset(tmp_path):
    """A dataset folder whose manifest chain is replay -> split -> export (as those commands write them)."""
    replay = Manifest(
        kind="replay",
        parameters={
            "env_id": "PushCube-v1",
            "source_control_mode": "pd_joint_pos",
            "source_obs_mode": "none",
            "control_mode": "pd_ee_delta_pos",
            "obs_mode": "state",
            "maniskill_replay": {"entry": "mani_skill.trajectory.replay_trajectory.main", "args": {}},
        },
        results={
            "episodes_in": 120,
            "converted": 117,
            "dropped": [{"source_id": 7, "reason_code": "replay_failed"}] * 3,
            "lengths_before": {"min": 61, "max": 80},
            "lengths_after": {"min": 60, "max": 81},
            "lengthened": 4,
            "shortened": 9,
        },
        command="demokit replay demos/PushCube-v1/motionplanning -c pd_ee_delta_pos -o state",
    )
    replay.add_input(PUSH, "source")
    split = Manifest(
        kind="split",
        parameters={
            "role": "train",
            "size": 8,
            "seed": 0,
            "sizes": [8, 16],
            "method": "prefix of a permutation",
        },
        seeds={"split_seed": 0},
        results={
            "ids": SPLIT_IDS,
            "episodes": 8,
            "prefix_of": ["n16-seed0"],
            "excluded": {"duplicate_seed": [60]},
        },
        command="demokit subsample demos/PushCube-v1/replayed --sizes 8,16 --seeds 0",
    )
    split.add_parent(replay)
    lay = layout_for(["PickCube-v1", "PushCube-v1"], action_dims={"PickCube-v1": 4, "PushCube-v1": 4})
    table = [
        {"env_id": "PushCube-v1", "episode_id": i, "episode_seed": i, "length": 60 + k, "success": k != 2}
        for k, i in enumerate(SPLIT_IDS)
    ]
    export = Manifest(
        kind="export",
        parameters={
            "format": "lerobot",
            "repo_id": "demokit/push-n8-seed0",
            "pad_to": lay.env_ids,
            "align": "fields",
            "stats": "union",
            "stats_over": {"episodes": 240, "frames": 17000},
        },
        results={
            "episodes": 8,
            "frames": sum(r["length"] for r in table),
            "fps": 20,
            "control_mode": "pd_ee_delta_pos",
            "obs_modes": ["state"],
            "layout": lay.to_dict(),
            "episode_table": table,
            "tasks": {"PushCube-v1": "push the cube to the goal region"},
            "reward": "sparse: 1.0 where success (source has none)",
        },
        command="demokit export splits/PushCube-v1/replayed/n8-seed0 --format lerobot",
    )
    export.add_parent(split)
    folder = tmp_path / "push-n8-seed0"
    folder.mkdir()
    write_manifest(export, folder / "manifest.json")
    return folder, export, lay


def test_card_parses_and_matches_manifests(dataset, tmp_path):
    folder, export, lay = dataset
    out = write_card(folder, out=tmp_path / "card.md")
    card = DatasetCard.load(out)
    assert card.data.license == "apache-2.0" and card.data.task_categories == ["robotics"]
    assert {"PushCube-v1", "pd_ee_delta_pos", "lerobot"} <= set(card.data.tags)
    assert card.data.configs == [{"config_name": "default", "data_files": "data/*/*.parquet"}]
    text = card.text
    replay = export.find("replay")
    assert replay.inputs[0]["sha256"] in text  # source SHA-256
    for m in (replay, export.find("split"), export):
        assert m.command in text
    assert "| converted | 117 |" in text and "dropped | 3 (replay_failed: 3)" in text
    assert "ids 3, 17, 5, 8-11, 40" in text and "n16-seed0" in text  # split ids and nesting
    pads = lay.padded_dims("PushCube-v1", "observation.environment_state")
    assert pads and f"| `PushCube-v1` | `observation.environment_state` | {len(pads)} | 0, 18-23 |" in text
    assert "Normalization statistics: **union**" in text
    assert (
        f"| frames | {export.results['frames']} |" in text
        and "| success rate (final frame) | 87.5% |" in text
    )
    assert f"`lerobot` {export.versions['lerobot']}" in text
    assert 'LeRobotDataset("demokit/push-n8-seed0"' in text


def test_same_manifests_same_bytes(dataset, tmp_path):
    folder, _, _ = dataset
    a = write_card(folder, out=tmp_path / "a.md")
    b = write_card(folder, out=tmp_path / "b.md")
    first = a.read_bytes()
    write_card(folder, out=a, force=True)
    assert first == b.read_bytes() == a.read_bytes()
    assert write_card(folder) == folder / "README.md"  # outside a workspace: the Hub's card file


def test_audit_summary_from_workspace_report(dataset, tmp_path, monkeypatch):
    from demokit.resolve.audit import report_path
    from demokit.workspace_init import init_workspace

    folder, export, _ = dataset
    ws = init_workspace(tmp_path / "ws", ["PushCube-v1"])
    target = ws.export_dir("lerobot", "PushCube-v1", "n8-seed0")
    target.parent.mkdir(parents=True)
    folder.rename(target)
    report = {
        "kind": "demokit-audit",
        "path": str(target),
        "episodes": 8,
        "checks": ["nan", "success"],
        "counts": {"error": 1, "warning": 0, "info": 0},
        "by_check": {"nan": 0, "success": 1},
        "findings": [
            {"check": "success", "severity": "error", "episodes": [5], "message": "success is false"}
        ],
    }
    path = report_path(target)
    assert path == ws.root / "audits" / "lerobot-PushCube-v1-n8-seed0.json"
    path.write_text(json.dumps(report))
    monkeypatch.chdir(ws.root)
    out = write_card(target)
    assert out == ws.card_path("lerobot-PushCube-v1-n8-seed0")
    text = out.read_text()
    assert (
        "1 error, 0 warning, 0 info" in text
        and "success (error): 1 finding(s), episodes 5; e.g. success is false" in text
    )


def test_cli_errors_are_one_line(dataset, tmp_path, run_cli):
    folder, _, _ = dataset
    rc, _, err = run_cli("card", tmp_path / "nothing-here")
    assert rc == 2 and err.count("\n") == 1
    bare = tmp_path / "bare"
    bare.mkdir()
    rc, _, err = run_cli("card", bare)
    assert rc == 2 and "no manifest.json" in err
    rc, _, _ = run_cli("card", folder, "--out", tmp_path / "c.md")
    assert rc == 0
    rc, _, err = run_cli("card", folder, "--out", tmp_path / "c.md")
    assert rc == 2 and "already exists" in err


def test_card_refuses_an_export_missing_a_file_its_manifest_lists(pick_export, tmp_path, run_cli):
    """A LeRobot export whose meta/info.json was deleted is no longer claimed as LeRobot; its manifest still
    lists the file, so the card is refused rather than rendered over damaged data."""
    import shutil

    out = tmp_path / "ds"
    shutil.copytree(pick_export, out)
    (out / "meta" / "info.json").unlink()
    rc, _, err = run_cli("card", out, "--out", tmp_path / "card.md")
    assert rc == 2 and err.count("\n") == 1, err
    assert "meta/info.json, which is missing" in err and str(out / "manifest.json") in err, err
    assert not (tmp_path / "card.md").exists()
