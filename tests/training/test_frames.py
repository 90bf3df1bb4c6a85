"""Training items cut from in-memory arrays (demokit.training.frames) are LeRobot's: every item of the small
exports, episode edges and a 6-frame episode shorter than the horizon included, equals
``LeRobotDataset.__getitem__``'s (same keys in the same order, dtypes, shapes, values, is_pad flags, task);
LeRobot's sampler and DataLoader collate them into the same batches; and LeRobot's trainer gives bitwise the
same per-step losses on either path."""

from __future__ import annotations

import pytest
from exports_helpers import SHORT, short_export
from trainkit_data import lerobot_export

from demokit.manifest import Manifest
from demokit.training import frames

# (n_obs_steps, horizon): the presets' windows, and longer ones than the short episode on both sides
WINDOWS = [(2, 16), (3, 32)]


def _repo(root) -> str:
    return Manifest.read(root / "manifest.json").parameters["repo_id"]


def _delta_timestamps(root, n_obs: int, horizon: int) -> dict:
    """The windows lerobot-train asks for a diffusion policy (LeRobot's own resolve_delta_timestamps)."""
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig

    cfg = DiffusionConfig(n_obs_steps=n_obs, horizon=horizon, down_dims=(16, 32))
    return resolve_delta_timestamps(cfg, LeRobotDatasetMetadata(_repo(root), root=root))


def _pair(root, windows, episodes=None):
    """LeRobot's dataset, and the same dataset class with demokit's in-memory items attached."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    class InMemory(LeRobotDataset):  # a subclass: install() leaves LeRobotDataset itself alone here
        pass

    frames.install(InMemory)
    kw = {"delta_timestamps": _delta_timestamps(root, *windows), "episodes": episodes}
    ref, mem = LeRobotDataset(_repo(root), root=root, **kw), InMemory(_repo(root), root=root, **kw)
    path, note = frames.attach(mem)
    assert path == frames.MEMORY, note
    return ref, mem


def _assert_same(a: dict, b: dict, where) -> None:
    import torch

    assert list(a) == list(b), where  # the same keys, in LeRobot's order
    for key, x in a.items():
        y = b[key]
        assert type(x) is type(y), (where, key)
        if isinstance(x, torch.Tensor):
            assert (x.dtype, x.shape) == (y.dtype, y.shape), (where, key)
            assert torch.equal(x, y), (where, key)
        else:
            assert x == y, (where, key)


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    return {"pick": lerobot_export(tmp_path_factory, "PickCube-v1"), "short": short_export(tmp_path_factory)}


@pytest.mark.parametrize("windows", WINDOWS)
@pytest.mark.parametrize("name", ["pick", "short"])
def test_every_item_is_lerobots(exports, name, windows):
    ref, mem = _pair(exports[name], windows)
    assert len(mem) == len(ref) == ref.meta.total_frames
    for i in range(len(ref)):
        _assert_same(ref[i], mem[i], i)
    lengths = [int(n) for n in ref.meta.episodes["length"]]
    if name == "short":
        assert SHORT in lengths  # the episode shorter than every window: padded on both sides at once
        start = int(ref.meta.episodes["dataset_from_index"][lengths.index(SHORT)])
        first = mem[start]
        assert first["observation.state_is_pad"][0] and first["action_is_pad"][0]
        assert first["action_is_pad"][-1]


def test_items_of_an_episode_subset_are_lerobots(exports):
    """``--dataset.episodes``: windows map absolute indices to the loaded rows, as LeRobot does."""
    ref, mem = _pair(exports["short"], WINDOWS[1], episodes=[1, 2])
    assert len(ref) < ref.meta.total_frames and ref._absolute_to_relative_idx is not None
    for i in range(len(ref)):
        _assert_same(ref[i], mem[i], i)


@pytest.mark.parametrize("name", ["pick", "short"])
def test_collated_batches_are_lerobots(exports, name):
    """lerobot-train's sampler (EpisodeAwareSampler, shuffled, drop_n_last_frames) and DataLoader, two
    epochs, the last batch of each partial: the same batches from either dataset."""
    import torch
    from lerobot.datasets.sampler import EpisodeAwareSampler

    batches = []
    for ds in _pair(exports[name], WINDOWS[0]):
        eps = ds.meta.episodes
        sampler = EpisodeAwareSampler(eps["dataset_from_index"], eps["dataset_to_index"],
                                      drop_n_last_frames=7, shuffle=True)  # fmt: skip
        torch.manual_seed(0)
        loader = torch.utils.data.DataLoader(ds, batch_size=8, sampler=sampler, num_workers=0)
        batches.append([b for _ in range(2) for b in loader])
    ref, mem = batches
    assert len(ref) == len(mem) > 2 and len(ref[-1]["index"]) < 8
    for step, (a, b) in enumerate(zip(ref, mem, strict=True)):
        _assert_same(a, b, step)


def test_datasets_it_cannot_hold_keep_lerobots_path(exports):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(_repo(exports["pick"]), root=exports["pick"])
    ds.image_transforms = lambda img: img
    assert frames.attach(ds) == (frames.LEROBOT, "image transforms are on")
    assert frames.ATTR not in ds.__dict__
    assert frames.attach(object())[0] == frames.LEROBOT
    ds.image_transforms = None
    path, note = frames.attach(ds)  # no delta_timestamps: plain frames, still LeRobot's items
    assert path == frames.MEMORY and "windows: none" in note
    ref = LeRobotDataset(_repo(exports["pick"]), root=exports["pick"])
    _assert_same(ref[5], ds.__dict__[frames.ATTR].item(5), 5)


STEPS = 50


def test_per_step_losses_are_identical_on_both_paths(run_cli, exports, tmp_path, monkeypatch):
    """LeRobot's trainer, the small preset, 50 steps (several epochs of the 2-episode export, partial last
    batches): each step's loss is bitwise the same with the in-memory items as with LeRobot's own."""
    losses = {}
    for path in frames.DATA_PATHS:
        monkeypatch.setenv("DEMOKIT_STEP_LOSSES", str(tmp_path / f"{path}.losses"))
        rc, _, err = run_cli(
            "train", "--dataset", exports["pick"], "--preset", "small", "--steps", STEPS,
            "--data-path", path, "--out", tmp_path / path,
        )  # fmt: skip
        assert rc == 0, err
        m = Manifest.read(tmp_path / path / "manifest.json")
        assert m.parameters["data_path"] == path and m.results["data_path_used"] == path
        rows = [line.split() for line in (tmp_path / f"{path}.losses").read_text().splitlines()]
        assert [int(s) for s, _ in rows] == list(range(1, STEPS + 1))
        losses[path] = [float(v) for _, v in rows]
    assert "frames" in Manifest.read(tmp_path / "memory" / "manifest.json").results["data_path_note"]
    assert losses[frames.MEMORY] == losses[frames.LEROBOT]
    assert len(set(losses[frames.MEMORY])) > STEPS // 2  # real, changing losses
