"""The resolve layer: each command's defaults from the workspace holding its paths, else the working folder's."""

from __future__ import annotations

import pytest

from demokit.errors import BadInput
from demokit.workspace_init import init_workspace

ENV = "PushCube-v1"


@pytest.fixture
def places(tmp_path):
    """A workspace, a dataset folder inside it and one outside any workspace."""
    ws = init_workspace(tmp_path / "ws", [ENV])
    inside = ws.export_dir("lerobot", ENV, "n8-seed0")
    inside.mkdir(parents=True)
    outside = tmp_path / "elsewhere" / "n8"
    outside.mkdir(parents=True)
    return ws, inside, outside


def test_an_audit_report_goes_to_the_workspace_of_the_dataset_else_of_the_working_folder(places, monkeypatch):
    from demokit.resolve.audit import report_path

    ws, inside, outside = places
    monkeypatch.chdir(outside)
    assert report_path(inside) == ws.root / "audits" / "lerobot-PushCube-v1-n8-seed0.json"
    assert report_path(outside) is None
    monkeypatch.chdir(ws.root)
    assert report_path(outside) == ws.root / "audits" / "n8.json"


def test_a_recording_goes_beside_the_audit_report_else_to_the_working_folder(places, monkeypatch):
    from demokit.resolve.viz import recording_out

    ws, inside, outside = places
    monkeypatch.chdir(outside.parent)
    assert recording_out(inside, None) == ws.root / "audits" / "lerobot-PushCube-v1-n8-seed0.rrd"
    assert recording_out(outside, None) == outside.parent / "n8.rrd"
    assert recording_out(outside, "x.rrd").as_posix() == "x.rrd"  # as given
    monkeypatch.chdir(ws.root)
    assert recording_out(outside, None) == ws.root / "audits" / "n8.rrd"


def test_a_study_folder_is_in_the_workspace_of_its_config_else_beside_it(places, monkeypatch):
    from demokit.resolve.study import study_out
    from demokit.study.config import load_study

    ws, _, outside = places
    text = (
        '[study]\nname = "s"\n[datasets]\ntemplate = "exports/lerobot/{task}/n{size}-seed{seed}"\n'
        '[grid]\ntargets = ["PushCube-v1"]\ntarget_sizes = [1]\n'
    )
    (ws.root / "s.toml").write_text(text)
    (outside / "s.toml").write_text(text)
    monkeypatch.chdir(ws.root)  # the working folder plays no part
    assert study_out(load_study(outside / "s.toml"), None) == outside / "runs" / "study-s"
    assert study_out(load_study(ws.root / "s.toml"), None) == ws.root / "runs" / "study-s"
    assert study_out(load_study(ws.root / "s.toml"), "o").as_posix() == "o"


def test_outside_a_workspace_the_commands_need_their_out(tmp_path, monkeypatch):
    from demokit.experts.generation_params import GenerationRequest
    from demokit.resolve.generate import generation_out
    from demokit.resolve.splits import merge_out

    monkeypatch.chdir(tmp_path)
    with pytest.raises(BadInput, match="at least two trajectory files"):
        merge_out([tmp_path / "a.h5"], None)
    with pytest.raises(BadInput, match="give `out` DIR"):
        merge_out([tmp_path / "a.h5", tmp_path / "b.h5"], None)
    with pytest.raises(BadInput, match="give `env_id` and `expert`"):
        generation_out(GenerationRequest(ENV), None)
    assert generation_out(GenerationRequest(), tmp_path / "g") == tmp_path / "g"
