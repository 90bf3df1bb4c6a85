"""The export writer registry: --format offers what WRITERS holds, and every writer takes the same plan."""

from __future__ import annotations

import numpy as np
from exports_helpers import state_replay

from demokit.export.plan import ExportRequest
from demokit.export.run import run_export
from demokit.export.writers import EXTRA_WRITERS, WRITERS, writer_for
from demokit.formats.maniskill.read import ManiSkillSource
from demokit.manifest import Manifest
from demokit.manifest_types import ExportManifest, typed


def test_format_choices_are_the_registry():
    from demokit.commands.export import command

    fmt = next(p for p in command.params if p.name == "fmt")
    assert list(fmt.type.choices) == list(WRITERS) == ["lerobot", "zarr"]
    assert writer_for("maniskill") is EXTRA_WRITERS["maniskill"]
    assert writer_for("parquet") is None


def test_maniskill_writer_copies_the_planned_episodes(tmp_path_factory, tmp_path):
    """The same plan (here a mixture with repeats) through the ManiSkill writer: renumbered copies."""
    push = state_replay(tmp_path_factory, "PushCube-v1")
    out = tmp_path / "ms"
    req = ExportRequest([push, push], "maniskill", out, mix=0.5, seed=1, card=False)
    result = run_export(req)
    m = typed(Manifest.read(out / "manifest.json"))
    assert isinstance(m, ExportManifest) and m.format == "maniskill" and m.mix_seed == 1
    assert "ManiSkill trajectory" in m.store
    with ManiSkillSource(push) as src, ManiSkillSource(out / "trajectory.h5") as got:
        assert [r.episode_id for r in got.records] == list(range(result.episodes))
        by_id = {r.episode_id: e for r, e in zip(src.records, src.episodes(), strict=True)}
        for row, ep in zip(m.episode_table, got.episodes(), strict=True):
            np.testing.assert_array_equal(ep.actions, by_id[row["episode_id"]].actions)
