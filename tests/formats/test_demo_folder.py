"""Demos where users keep them: ManiSkill's own demo folder ($MS_ASSET_DIR/demos), `demokit fetch`, and the
main job's choice of source: a named fixtures folder, the embedded demos, ManiSkill's folder, or none."""

from __future__ import annotations

import socket
import tomllib
import zipfile
from pathlib import Path

import pytest
from fixture_files import FIXTURES, PICK, PUSH, write_subset

from demokit.errors import BadInput
from demokit.formats.maniskill import demo_folder
from demokit.formats.maniskill.demo_folder import embedded_demo_root, find_demos, maniskill_demo_root
from demokit.pipeline import TASKS, choose_source


def _demo_folder(root: Path, envs: dict[str, Path], kind: str = "motionplanning") -> Path:
    """A ManiSkill demo folder ``root/<env>/<kind>/trajectory.{h5,json}`` holding a few fixture episodes."""
    for env_id, src in envs.items():
        write_subset(src, root / env_id / kind / "trajectory.h5", [0, 1])
    return root


@pytest.fixture
def asset_dir(tmp_path, monkeypatch) -> Path:
    """A fake $MS_ASSET_DIR whose demos/ holds both tasks' motion-planning demos (fixture copies)."""
    base = tmp_path / "ms_assets"
    _demo_folder(base / "demos", {"PickCube-v1": PICK, "PushCube-v1": PUSH})
    monkeypatch.setenv("MS_ASSET_DIR", str(base))
    return base


def test_maniskill_demo_root_follows_ms_asset_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("MS_ASSET_DIR", str(tmp_path))
    assert maniskill_demo_root() == tmp_path / "demos"
    monkeypatch.delenv("MS_ASSET_DIR")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert maniskill_demo_root() == tmp_path / "home" / ".maniskill" / "demos"


def test_find_demos_reads_maniskill_layout(asset_dir):
    root = asset_dir / "demos"
    write_subset(PUSH, root / "PushCube-v1" / "teleop" / "trajectory.h5", [0])
    (root / "PushCube-v1" / "rl").mkdir()  # no trajectory.h5 there: not a demo
    found = [(d.env_id, d.kind) for d in find_demos(root)]
    assert found == [
        ("PickCube-v1", "motionplanning"),
        ("PushCube-v1", "motionplanning"),
        ("PushCube-v1", "teleop"),
    ]
    assert [d.kind for d in find_demos(root / "PushCube-v1")] == [
        "motionplanning",
        "teleop",
    ]  # one env's folder
    assert [d.env_id for d in find_demos(root, ["PushCube-v1"], ["motionplanning"])] == ["PushCube-v1"]


def test_init_source_maniskill_and_folder(asset_dir, tmp_path, run_cli):
    rc, _, err = run_cli("init", tmp_path / "ws", "--source", "maniskill")
    assert rc == 0, err
    toml = tomllib.loads((tmp_path / "ws" / "demokit.toml").read_text())
    assert toml["tasks"]["envs"] == ["PickCube-v1", "PushCube-v1"]
    want = asset_dir / "demos" / "PushCube-v1" / "motionplanning" / "trajectory.h5"
    assert toml["sources"]["PushCube-v1"] == [str(want.resolve())]

    rc, _, err = run_cli("init", tmp_path / "ws2", "--env", "PushCube-v1", "--source", asset_dir / "demos")
    assert rc == 0, err
    toml = tomllib.loads((tmp_path / "ws2" / "demokit.toml").read_text())
    assert list(toml["sources"]) == ["PushCube-v1"] and toml["tasks"]["envs"] == ["PushCube-v1"]


def test_init_source_maniskill_empty_is_one_line(tmp_path, monkeypatch, run_cli):
    monkeypatch.setenv("MS_ASSET_DIR", str(tmp_path / "nothing"))
    rc, _, err = run_cli("init", tmp_path / "ws", "--source", "maniskill")
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "demokit fetch" in err, err
    assert "Traceback" not in err and not (tmp_path / "ws").exists()


def test_pipeline_source_choice(asset_dir, tmp_path, monkeypatch):
    named = _demo_folder(tmp_path / "mine", {"PickCube-v1": PICK, "PushCube-v1": PUSH})
    assert choose_source(named).kind == "fixtures"  # a named fixtures folder wins when it exists
    s = choose_source(tmp_path / "no-such-folder")  # absent: the repository's embedded demos
    assert (
        s.kind == "embedded" and s.root == embedded_demo_root() == FIXTURES and list(s.files) == list(TASKS)
    )
    assert choose_source(None, "embedded").files == s.files
    import demokit.pipeline.demos as pipeline_demos

    for where in (demo_folder, pipeline_demos):  # a bare package: no embedded demos
        monkeypatch.setattr(where, "embedded_demo_root", lambda: tmp_path / "no-embedded")
    with pytest.raises(BadInput, match="must hold"):
        choose_source(None, "embedded")
    s = choose_source(tmp_path / "no-such-folder")  # then ManiSkill's demo folder
    assert s.kind == "maniskill" and s.root == asset_dir / "demos" and list(s.files) == list(TASKS)
    assert "ManiSkill demo folder" in s.line()
    assert choose_source(None, "scripted").kind == "scripted"
    incomplete = _demo_folder(tmp_path / "half", {"PushCube-v1": PUSH})
    with pytest.raises(BadInput, match="must hold"):
        choose_source(incomplete)  # a folder that is there but lacks a task: a mistake, not a fallback
    monkeypatch.setenv("MS_ASSET_DIR", str(incomplete.parent))  # demos/ missing: nothing to read
    s = choose_source(tmp_path / "no-such-folder")
    assert s.kind == "scripted" and "no fixtures folder at" in s.line() and "scripted experts" in s.line()
    with pytest.raises(BadInput, match="demokit fetch"):
        choose_source(None, "maniskill")


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _point_download_at(monkeypatch, env_id: str, url: str) -> None:
    from mani_skill.utils import download_demo

    entry = download_demo.DemoDatasetSource(raw_dataset_url=url)
    monkeypatch.setitem(download_demo.DATASET_SOURCES, env_id, entry)


def test_fetch_without_network_is_one_line(tmp_path, monkeypatch, run_cli):
    url = f"http://127.0.0.1:{_closed_port()}/demos/PushCube-v1.zip?download=true"
    _point_download_at(monkeypatch, "PushCube-v1", url)
    rc, out, err = run_cli("fetch", "PushCube-v1", "--root", tmp_path / "demos")
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert "cannot download" in lines[-1] and "no network" in lines[-1]
    assert not (tmp_path / "demos").exists()  # nothing half-written left behind (not even the folder)

    rc, _, err = run_cli("fetch", "NoSuchTask-v9", "--root", tmp_path / "demos")
    assert rc == 2 and "PushCube-v1" in err and len(err.strip().splitlines()) == 1


def test_fetch_unpacks_into_maniskill_layout(asset_dir, tmp_path, monkeypatch, run_cli):
    """A download from a local archive (file://): the same path as from the Hub, without a network."""
    archive = tmp_path / "PushCube-v1.zip"
    with zipfile.ZipFile(archive, "w") as z:
        for f in sorted((asset_dir / "demos" / "PushCube-v1").rglob("*")):
            z.write(f, f.relative_to(asset_dir / "demos"))
    _point_download_at(monkeypatch, "PushCube-v1", archive.as_uri())
    monkeypatch.setenv("MS_ASSET_DIR", str(tmp_path / "fresh"))
    rc, _, err = run_cli("fetch", "PushCube-v1")
    assert rc == 0, err
    assert [(d.env_id, d.kind) for d in find_demos(tmp_path / "fresh" / "demos")] == [
        ("PushCube-v1", "motionplanning")
    ]
    assert sorted(p.name for p in (tmp_path / "fresh" / "demos").iterdir()) == ["PushCube-v1"]
    rc, _, err = run_cli("fetch", "PushCube-v1")
    assert rc == 2 and "--force" in err


def test_pipeline_finds_maniskill_demo_folder(asset_dir, tmp_path, run_cli):
    """`--source maniskill`: the workspace reads ManiSkill's demo folder (both tasks)."""
    ws = tmp_path / "ws"
    rc, out, err = run_cli(
        "pipeline", "--workspace", ws, "--source", "maniskill", "--tiny", "--only", "inspect"
    )
    assert rc == 0, err
    assert f"demos: ManiSkill demo folder {asset_dir / 'demos'} (replayed)" in err
    assert "ManiSkill demo folder + scripted experts" in out
    sources = tomllib.loads((ws / "demokit.toml").read_text())["sources"]
    for env_id in TASKS:
        want = asset_dir / "demos" / env_id / "motionplanning" / "trajectory.h5"
        assert sources[env_id] == [str(want.resolve())]
