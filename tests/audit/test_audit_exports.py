"""audit, viz and card on demokit exports (zarr here; LeRobot in the slow set): the same view of any input."""

from __future__ import annotations

import pytest
import rerun.dataframe as rd
from huggingface_hub import DatasetCard

from demokit.audit import audit_dataset
from demokit.cards import write_card
from demokit.layout import layout_for
from demokit.registry import open_source
from demokit.viz import write_recording

BOTH = ["PickCube-v1", "PushCube-v1"]


def _export(state_obs, tmp_path_factory, fmt):
    from demokit.export.run import export_dataset

    out = tmp_path_factory.mktemp(f"exp-{fmt}") / f"push-{fmt}"
    export_dataset([state_obs], fmt, out, pad_to=BOTH, stats="own")
    return out


@pytest.fixture(scope="module")
def zarr_export(state_obs, tmp_path_factory):
    return _export(state_obs, tmp_path_factory, "zarr")


def check_export(path, fmt, tmp_path):
    with open_source(path) as src:
        lengths = [int(n) for n in src.lengths()]
    # audit: PushCube's fixture episodes run past the 50-step limit, named by export index
    r = audit_dataset(path)
    assert r.format == fmt and r.control_mode == "pd_ee_delta_pos" and r.episodes == len(lengths)
    assert [(f.episodes, f.start) for f in r.of("step_limit")] == [
        ((i,), 50) for i, n in enumerate(lengths) if n > 50
    ]
    assert not r.of("nan") and not r.of("duplicate_data")
    # viz: pads are left out; T frames per episode (an export drops the terminal observation)
    out = tmp_path / f"{fmt}.rrd"
    result = write_recording(path, out=out)
    assert result.frames == sum(lengths)  # the frame timeline has no gap where the terminal obs would be
    rec = rd.load_recording(out)
    ents = {c.entity_path for c in rec.schema().component_columns()}
    lay = layout_for(BOTH)
    names = [n for n in lay.task_dim_names("PushCube-v1", "observation.environment_state") if n != "pad"]
    assert {f"/observation.environment_state/{n}" for n in names} <= ents
    assert "/observation.environment_state/extra/is_grasped.0" not in ents  # a PickCube-only field: pad here
    rows = rec.view(index="frame", contents="/observation.state/agent/qpos.0").select().read_all().num_rows
    assert rows == sum(lengths)
    assert {"/world/ee", "/world/object", "/world/goal", "/reward", "/success"} <= ents
    # card: from the export's manifest chain
    card = DatasetCard.load(write_card(path, out=tmp_path / f"{fmt}.md"))
    assert card.data.task_categories == ["robotics"] and fmt in card.data.tags
    assert "Padded to the layout of:** `PickCube-v1`, `PushCube-v1`" in card.text
    sha = open_source(path).manifest.inputs[0]["sha256"]
    assert sha in card.text and len(sha) == 64  # the export's input, with its SHA-256


def test_zarr_export(zarr_export, tmp_path):
    check_export(zarr_export, "zarr", tmp_path)


@pytest.mark.slow
def test_lerobot_export(state_obs, tmp_path_factory, tmp_path):
    check_export(_export(state_obs, tmp_path_factory, "lerobot"), "lerobot", tmp_path)
