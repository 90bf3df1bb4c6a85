"""One small chain of every card kind, built by the library once per test session in one temp folder: two
PushCube fixture episodes (71 and 72 steps) as a raw ManiSkill file, replayed to state + pd_ee_delta_pos,
one split of both, and its LeRobot and zarr exports, each with its card (``README.md`` in its folder).

It is built as a script inside the checkout would build it (``sys.argv[0]`` in the checkout's
``scripts/``), so a manifest that records the program by its path shows it."""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path

import pytest
from fixture_files import PUSH, REPO, write_subset

IDS = [0, 2]  # 71 and 72 steps
CONTROL_MODE = "pd_ee_delta_pos"
SCRIPT = REPO / "scripts" / "make_chain.py"  # need not exist: only its path is the program's
_MEMO: dict[str, Path] = {}


@contextlib.contextmanager
def _argv(argv: list[str]):
    saved = sys.argv
    sys.argv = argv
    try:
        yield
    finally:
        sys.argv = saved


def chain(factory: pytest.TempPathFactory) -> dict[str, Path]:
    """{"root", "raw", "replayed", "split", "lerobot", "zarr"}: the root and each dataset's folder."""
    if not _MEMO:
        root = factory.mktemp("chain")
        with _argv([str(SCRIPT), "--demo"]):
            _MEMO.update(_build(root))
        _MEMO["root"] = root
    return dict(_MEMO)


def _build(root: Path) -> dict[str, Path]:
    from demokit.cards import write_card
    from demokit.export.run import export_dataset
    from demokit.replay import ReplayOptions, replay_file
    from demokit.splits.subsample import SplitGrid, subsample

    raw = write_subset(PUSH, root / "given" / "trajectory.h5", IDS)
    write_card(raw)
    replayed = replay_file(raw, root / "replayed", ReplayOptions(CONTROL_MODE, "state")).out
    write_card(replayed)
    (split,) = subsample(replayed, root / "splits", SplitGrid.of(len(IDS), 0))
    split_dir = Path(split.dir)
    write_card(split_dir)
    h5 = split_dir / "trajectory.h5"
    export_dataset([h5], "lerobot", root / "lerobot")  # outside a workspace: the card is its README.md
    export_dataset([h5], "zarr", root / "zarr")
    return {"raw": raw.parent, "replayed": replayed, "split": split_dir, "lerobot": root / "lerobot",
            "zarr": root / "zarr"}  # fmt: skip
