"""Typed manifests: old (schema 1) files load, keep their reserved seeds and card facts; writers' keys stay."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from demokit.cards.context import card_context
from demokit.errors import BadInput
from demokit.manifest import MANIFEST_SCHEMA, Manifest
from demokit.manifest_types import (
    KINDS,
    ExportManifest,
    GenerationManifest,
    ReplayManifest,
    SplitManifest,
    TrainingManifest,
    reserved_seeds,
    typed,
)
from demokit.training.dataset import dataset_env_ids, nearest_value

V1 = Path(__file__).parents[1] / "data" / "manifests_v1"
EXPECTED = json.loads((V1 / "expected.json").read_text())
OLD = sorted(EXPECTED)


def _read(name: str) -> Manifest:
    return Manifest.read(V1 / name)


@pytest.mark.parametrize("name", OLD)
def test_old_manifest_loads_as_its_kind(name):
    m = _read(name)
    assert m.schema == 1
    t = typed(m)
    assert type(t) is KINDS[EXPECTED[name]["kind"]]
    # what the file holds comes back through the fields, key for key; a field newer than the file (e.g. the
    # evaluation's `precision`) takes its default
    sections, defaults = t.sections(), type(t)().sections()
    for section in ("parameters", "seeds", "results"):
        held = getattr(m, section)
        for key, value in sections[section].items():
            assert value == (held[key] if key in held else defaults[section][key]), (section, key)


@pytest.mark.parametrize("name", OLD)
def test_old_manifest_reserves_the_same_seeds(name):
    assert sorted(reserved_seeds(_read(name))) == EXPECTED[name]["reserved_seeds"]


@pytest.mark.parametrize("name", OLD)
def test_old_manifest_renders_the_same_card_facts(name):
    ctx = json.loads(json.dumps(card_context(_read(name), name=Path(name).stem), default=str))
    assert ctx == EXPECTED[name]["card"]


@pytest.mark.parametrize("name", OLD)
def test_typed_round_trip_keeps_every_key(name):
    m = _read(name)
    again = Manifest.of(typed(m))
    assert again.schema == MANIFEST_SCHEMA
    defaults = type(typed(m))().sections()
    for section in ("parameters", "seeds", "results"):
        old, new = getattr(m, section), getattr(again, section)
        assert {k: new[k] for k in old} == old, section  # every key the file held, unchanged
        assert {k: v for k, v in new.items() if k not in old} == {
            k: defaults[section][k] for k in new if k not in old
        }, section  # and only defaults added


def test_a_newer_schema_is_refused():
    m = _read("export-zarr-union.manifest.json")
    m.schema = MANIFEST_SCHEMA + 1
    with pytest.raises(BadInput, match="newer demokit"):
        typed(m)


def test_seeds_are_reserved_by_field_not_by_key_name():
    """An integer under some other key (a count, a renamed field) is not a seed any more."""
    gen = GenerationManifest(n=7, start=100, attempted=[100, 101], failed=[101], max_attempts=9)
    m = Manifest.of(gen)
    m.seeds["unrelated"] = 5  # not a field of the kind: never reserved
    assert reserved_seeds(m) == {100, 101}
    assert ExportManifest(mix=None, workers=3).reserved_seeds() == set()
    assert ExportManifest(mix=0.5, mix_seed=3).reserved_seeds() == {3}
    assert SplitManifest(split_seed=2, episode_seeds=[10, [11, 12]]).reserved_seeds() == {2, 10, 11, 12}


def test_reserved_seeds_cover_the_chain():
    replay = Manifest.of(ReplayManifest(episode_seeds=[1, 2], dropped=[{"episode_seed": 9}]))
    train = Manifest.of(TrainingManifest(training_seed=1000, control_mode="pd_joint_pos", fps=20.0))
    train.add_parent(replay)
    assert reserved_seeds(train) == {1, 2, 9, 1000}
    assert nearest_value(train, "control_mode") == "pd_joint_pos"
    assert nearest_value(train, "repo_id") is None


def test_optional_fields_are_left_out_not_written_as_null():
    val = SplitManifest(role="val", disjoint_from=["n2-seed0"]).sections()["results"]
    assert "disjoint_from" in val and "prefix_of" not in val and "validation_dir" not in val
    assert "mix_seed" not in ExportManifest().sections()["seeds"]


def test_dataset_env_ids_from_the_export_table():
    m = _read("export-zarr-union.manifest.json")
    assert dataset_env_ids(m) == EXPECTED["export-zarr-union.manifest.json"]["card"]["env_ids"]


def test_study_manifest_round_trips_the_committed_study_json(tmp_path):
    from demokit.manifest_types import StudyManifest

    path = Path(__file__).parents[2] / "studies" / "results" / "cpu_transfer" / "study.json"
    study = StudyManifest.read(path)
    assert study.to_json() == path.read_text()  # the writer's bytes, field for field
    assert study.name == "cpu_transfer" and study.metric == "success_once"
    first = next(iter(study.curves))
    curves = study.seed_curves(first)
    assert curves and all(isinstance(s, int) and 0.0 <= v <= 1.0 for c in curves for s, v in c)
    assert study.reserved_seeds() == set()


def test_study_manifest_refuses_a_file_that_is_not_one(tmp_path):
    from demokit.manifest_types import StudyManifest

    bad = tmp_path / "study.json"
    bad.write_text('{"name": "x"}')  # no config, metric, ...
    with pytest.raises(BadInput, match=r"study\.json: not a demokit study\.json"):
        StudyManifest.read(bad)
    bad.write_text("{not json")
    with pytest.raises(BadInput, match="not a demokit study.json"):
        StudyManifest.read(bad)
