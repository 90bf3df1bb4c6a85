"""Outputs that travel: no absolute path of the building machine in any file of a fresh replay, split,
export (LeRobot and zarr), card or manifest; paths in manifests are relative to the workspace or to the
folder holding the dataset, with SHA-256 as the inputs' identity."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from fixture_files import FIXTURES, PUSH, write_subset

from demokit.manifest import Manifest
from demokit.portable import DATASET_BASE, WORKSPACE_BASE, base_for

ENV = "PushCube-v1"


def _hits(folder: Path, needles: list[str]) -> list[str]:
    found = []
    for f in sorted(p for p in folder.rglob("*") if p.is_file()):
        data = f.read_bytes()
        found += [f"{f.relative_to(folder)}: {n}" for n in needles if n.encode() in data]
    return found


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    """A workspace built by the CLI from a temp dir (run from the workspace root, absolute input paths),
    plus a zarr export outside any workspace (its card is its README.md)."""
    from demokit.cli import main

    root = tmp_path_factory.mktemp("portable")
    src = write_subset(PUSH, root / "given" / "trajectory.h5", [0, 1])
    ws = root / "ws"
    assert main(["init", str(ws), "--env", ENV]) == 0
    split = f"splits/{ENV}/replayed/n2-seed0"
    steps = [
        ["replay", str(src), "-c", "pd_ee_delta_pos", "-o", "state", "--out", f"{ws}/demos/{ENV}/replayed"],
        ["subsample", f"{ws}/demos/{ENV}/replayed", "--sizes", "1,2", "--seed", "0", "--out",
         f"{ws}/splits/{ENV}/replayed"],
        ["export", f"{ws}/{split}/trajectory.h5", "--format", "lerobot", "--out", f"{ws}/exports/lerobot/{ENV}/n2"],
        ["export", f"{ws}/{split}/trajectory.h5", "--format", "zarr", "--out", f"{ws}/exports/zarr/{ENV}/n2"],
        ["card", f"{ws}/exports/zarr/{ENV}/n2", "--force"],
        ["card", f"{ws}/exports/lerobot/{ENV}/n2", "--force"],
        ["export", f"{ws}/{split}/trajectory.h5", "--format", "zarr", "--out", f"{root}/outside/n2.zarr"],
    ]  # fmt: skip
    import os

    here = os.getcwd()
    os.chdir(root / "given")  # not the workspace: relative paths would be the working directory's
    try:
        for args in steps:
            assert main(args) == 0, args
    finally:
        os.chdir(here)
    return root


def test_no_absolute_path_in_any_output_file(built):
    needles = [str(built), str(built.resolve()), str(FIXTURES.parent.resolve()), str(Path.cwd())]
    for folder in ("ws/demos", "ws/splits", "ws/exports", "ws/data_cards", "outside"):
        assert (built / folder).is_dir()
        assert _hits(built / folder, needles) == [], folder


def test_manifest_paths_are_relative_to_the_workspace(built):
    ws = built / "ws"
    m = Manifest.read(ws / "exports" / "lerobot" / ENV / "n2" / "manifest.json")
    assert m.paths == WORKSPACE_BASE
    assert m.parameters["out"] == f"exports/lerobot/{ENV}/n2"
    split = f"splits/{ENV}/replayed/n2-seed0/trajectory.h5"
    assert m.inputs[0]["path"] == split and len(m.inputs[0]["sha256"]) == 64
    assert m.command == f"demokit export {split} --format lerobot --out exports/lerobot/{ENV}/n2"
    replay = m.find("replay")
    assert replay is not None and replay.inputs[0]["path"] == "../given/trajectory.h5"
    assert replay.command.endswith(f"--out demos/{ENV}/replayed")
    assert m.find("split").command.endswith(f"--out splits/{ENV}/replayed")
    assert (ws / split).is_file()  # a relative path opens from the workspace root
    cards = [c.read_text() for c in (ws / "data_cards").glob("*.md")]
    assert cards and all(WORKSPACE_BASE in c for c in cards)


def test_outside_a_workspace_paths_are_relative_to_the_dataset_folder(built):
    m = Manifest.read(built / "outside" / "n2.zarr" / "manifest.json")
    assert m.paths == DATASET_BASE
    assert m.parameters["out"] == "n2.zarr"
    assert m.inputs[0]["path"] == f"../ws/splits/{ENV}/replayed/n2-seed0/trajectory.h5"
    readme = (built / "outside" / "n2.zarr" / "README.md").read_text()
    assert DATASET_BASE in readme
    assert json.loads((built / "outside" / "n2.zarr" / "layout.json").read_text())


def test_base_rules(tmp_path):
    (tmp_path / "ws").mkdir()
    (tmp_path / "ws" / "demokit.toml").write_text('[tasks]\nenvs = ["PushCube-v1"]\n')
    b = base_for(tmp_path / "ws" / "exports" / ".n2.tmp-123")
    assert b.kind == WORKSPACE_BASE
    assert b.rel(tmp_path / "ws" / "exports" / ".n2.tmp-123" / "meta") == "exports/n2/meta"
    assert b.rel("/nonexistent-root/a/b/c/d.h5") == "…/b/c/d.h5"
    assert (
        b.text("see https://example.org/a/b and 1/2 frames/s")
        == "see https://example.org/a/b and 1/2 frames/s"
    )
    assert b.text(f"{tmp_path}/ws/demos/x: bad") == "demos/x: bad"
    out = base_for(tmp_path / "out")
    assert out.kind == DATASET_BASE and out.rel(tmp_path / "push" / "t.h5") == "push/t.h5"


def test_zarr_store_describes_itself_and_readme_snippet_runs(built):
    import re
    import textwrap

    import zarr

    store = built / "outside" / "n2.zarr"
    root = zarr.open_group(str(store), mode="r")
    names = ["ee.dx", "ee.dy", "ee.dz", "gripper"]
    assert root.attrs["fps"] == 20 and root.attrs["env_ids"] == [ENV]
    assert root.attrs["control_mode"] == "pd_ee_delta_pos" and root.attrs["action_names"] == names
    assert root.attrs["layout"]["tasks"]
    for path in ("data/state", "data/action", "data/reward", "meta/episode_ends"):
        attrs = root[path].attrs
        assert attrs["fps"] == 20 and attrs["control_mode"] == "pd_ee_delta_pos" and "layout" in attrs
    assert root["data/action"].attrs["names"] == names
    assert len(root["data/state"].attrs["names"]) == root["data/state"].shape[1]
    # the snippet of docs/formats.md (the README links it), as written, on this store
    readme = (Path(__file__).resolve().parents[1] / "docs" / "formats.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", readme, re.S) if "meta/episode_ends" in b)
    scope: dict = {}
    exec(textwrap.dedent(block).replace("./n25.zarr", str(store)), scope)  # noqa: S102
    assert scope["names"] == names and scope["fps"] == 20
    assert len(scope["episode0"]["action"]) == scope["ends"][0]


def test_action_names_in_lerobot_info_and_cards(built):
    ws = built / "ws"
    info = json.loads((ws / "exports" / "lerobot" / ENV / "n2" / "meta" / "info.json").read_text())
    assert info["features"]["action"]["names"] == ["ee.dx", "ee.dy", "ee.dz", "gripper"]
    from huggingface_hub import DatasetCard

    zcard = DatasetCard.load(built / "outside" / "n2.zarr" / "README.md")
    assert not zcard.data.get("configs")  # no `datasets` builder reads a zarr store
    lcard = (ws / "data_cards" / f"lerobot-{ENV}-n2.md").read_text()
    assert "--policy.push_to_hub=false" in lcard and "lerobot_train.sh" in lcard


def test_readme_shows_the_written_command():
    from demokit.training.train_command import train_command

    readme = (Path(__file__).resolve().parents[1] / "docs" / "formats.md").read_text()
    assert train_command("demokit/n25", "./n25") in readme


def test_card_of_a_raw_maniskill_file_says_what_the_file_says(run_cli, tmp_path):
    out = tmp_path / "push.md"
    rc, _, err = run_cli("card", str(PUSH), "--out", str(out))
    assert rc == 0, err
    text = out.read_text()
    assert "`PushCube-v1`" in text and "`pd_joint_pos`" in text and "| episodes | 120 |" in text
    assert "Provenance unknown" in text and "seed 60: episodes 58, 60" in text
    assert str(FIXTURES) not in text and "`motionplanning/trajectory.h5`" in text


def _path_parts(*paths: Path) -> set[str]:
    """The folder names of these absolute paths (as written and resolved), each a part of the machine's."""
    return {p for path in paths for q in (path, path.resolve()) for p in q.parts[1:]}


def _part_hits(folder: Path, parts: set[str]) -> list[str]:
    """Text files under ``folder`` naming one of ``parts`` as a path component (``x/`` or ``/x``)."""
    import re

    alt = "|".join(re.escape(p) for p in sorted(parts, key=len, reverse=True))
    pattern = re.compile(rf"(?<![\w.-])(?:{alt})/|/(?:{alt})(?![\w.-])")
    found = []
    for f in sorted(p for p in folder.rglob("*") if p.is_file() and p.suffix in (".json", ".md", ".sh")):
        found += [f"{f.relative_to(folder)}: {m.group(0)}" for m in pattern.finditer(f.read_text())]
    return found


def test_no_part_of_a_machine_path_in_library_outputs(tmp_path_factory):
    """A replay, split and exports made by a script in the checkout: no manifest, card, info.json or other
    JSON names a folder of the workspace's, the checkout's or the input folder's absolute path (the program
    is recorded as ``demokit``)."""
    from chain_data import chain
    from fixture_files import REPO

    c = chain(tmp_path_factory)
    # given/: the input, relative to the root; demokit/: the package's own name (repo ids, the program), which
    # a checkout cloned under its project's name also has; the folders above it still catch a leak
    parts = _path_parts(c["root"], REPO, c["raw"]) - {"given", "demokit"}
    files = [f for f in c["root"].rglob("*") if f.suffix in (".json", ".md")]
    assert any(f.name == "info.json" for f in files) and len(files) > 10
    assert _part_hits(c["root"], parts) == []
    commands = {
        Manifest.read(c[k] / "manifest.json").command.split()[0] for k in ("replayed", "split", "zarr")
    }
    assert commands == {"demokit"}


def test_the_program_is_never_rebased(tmp_path):
    """Run from the checkout (which holds a ``demokit/`` folder), the program stays ``demokit``."""
    from fixture_files import REPO

    from demokit.portable import PathBase

    b = PathBase(tmp_path / "out", DATASET_BASE, REPO)
    assert b.command("demokit card demokit", typed_here=True).split()[0] == "demokit"
