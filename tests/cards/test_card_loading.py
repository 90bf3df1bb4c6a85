"""Every card kind, read the way a Hugging Face user reads it: ``datasets.load_dataset`` on the dataset's
folder loads every config its card declares; a format `datasets` cannot read declares none, turns the Hub's
viewer off and says how to read it."""

from __future__ import annotations

import pytest
from chain_data import chain
from huggingface_hub import DatasetCard

KINDS = ["raw", "replayed", "split", "lerobot", "zarr"]


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    return chain(tmp_path_factory)


def _card(folder) -> DatasetCard:
    return DatasetCard.load(folder / "README.md")


@pytest.mark.parametrize("kind", KINDS)
def test_every_declared_config_loads(folders, kind):
    import json

    import datasets

    configs = _card(folders[kind]).data.to_dict().get("configs") or []
    for c in configs:
        ds = datasets.load_dataset(str(folders[kind]), c["config_name"], split="train")
        info = json.loads((folders[kind] / "meta" / "info.json").read_text())
        assert ds.num_rows == info["total_frames"] > 0, (kind, c)
        assert {"action", "observation.state", "episode_index"} <= set(ds.column_names)
    assert bool(configs) == (kind == "lerobot")  # the one kind `datasets` reads


@pytest.mark.parametrize("kind", ["raw", "replayed", "split", "zarr"])
def test_unloadable_kinds_say_how_to_read_them(folders, kind):
    card = _card(folders[kind])
    assert card.data.to_dict().get("viewer") is False
    assert "has no reader for this format" in card.text
    assert ("zarr.open" if kind == "zarr" else "h5py.File") in card.text


@pytest.mark.parametrize("kind", ["raw", "replayed", "split"])
def test_datasets_cannot_read_maniskill_h5(folders, kind):
    """Why those cards declare no config: `datasets`' hdf5 builder on episodes of 71 and 72 steps."""
    import datasets

    with pytest.raises(Exception):  # noqa: B017 (ArrowInvalid inside DatasetGenerationError)
        datasets.load_dataset(str(folders[kind]), data_files="*.h5", split="train")
