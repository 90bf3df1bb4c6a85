"""Render a data card (Markdown with Hugging Face YAML front matter) from a manifest and an audit report."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from demokit.cards.context import card_context
from demokit.manifest import Manifest
from demokit.training.train_command import train_command

TEMPLATE = Path(__file__).with_name("TEMPLATE.md")
DEFAULT_LICENSE = "apache-2.0"  # ManiSkill3's license; the fixtures are generated with it
# The configs a card declares are only those `datasets.load_dataset` loads (tests/cards/test_card_loading.py):
# a LeRobot export's parquet frames. A zarr store has no `datasets` builder, and `datasets`' hdf5 builder
# cannot read ManiSkill's layout (one group per episode, T+1 observations beside T actions): those cards
# declare no config, turn the Hub's viewer off and say how to read the data.
_DATA_FILES = {"lerobot": "data/*/*.parquet"}
_NOT_FOR_DATASETS = (
    "The Hugging Face `datasets` library has no reader for this format (`datasets.load_dataset` fails on "
    "{what}), so this card declares no `configs` and turns the Hub's dataset viewer off; read it as below."
)
_WHAT = {
    "zarr": "a zarr store",
    "maniskill": "ManiSkill's `.h5`: one group per episode, with one more observation than actions",
}
_FORMAT_LINE = {
    "lerobot": "LeRobot dataset v3.0 (parquet frames, `meta/` info, stats and episodes)",
    "zarr": "Diffusion Policy zarr replay buffer (`data/*` arrays, `meta/episode_ends`)",
    "maniskill": "ManiSkill3 trajectory (`.h5` with the `.json` beside it)",
}


def _size_category(n: int | None) -> str:
    n = n or 0
    for bound, label in (
        (1_000, "n<1K"),
        (10_000, "1K<n<10K"),
        (100_000, "10K<n<100K"),
        (1_000_000, "100K<n<1M"),
    ):
        if n < bound:
            return label
    return "n>1M"


def _how_to(ctx: dict[str, Any]) -> str:
    name = ctx["name"]
    if ctx["format"] == "lerobot":
        repo = ctx["repo_id"] or f"demokit/{name}"
        return (
            "```python\n"
            "from lerobot.datasets.lerobot_dataset import LeRobotDataset\n\n"
            f'ds = LeRobotDataset("{repo}", root="./{name}", video_backend="pyav")\n'
            "frame = ds[0]  # observation.state, observation.environment_state, action, ...\n"
            "```\n\n"
            f"Train LeRobot's diffusion policy on it: `demokit train --dataset ./{name} --out runs/{name}`, "
            "or LeRobot's own trainer as written in the export's `lerobot_train.sh` (from any folder; "
            "`--steps=N --output_dir=DIR` added after it) and `lerobot_train.json` "
            "(`lerobot-train --config_path=lerobot_train.json`, run in the export's folder):\n\n"
            f"```bash\n{train_command(repo, f'./{name}')}\n```\n\n"
            "Evaluate in the simulator with `demokit eval`, which pads observations with the same layout."
        )
    if ctx["format"] == "zarr":
        return (
            _NOT_FOR_DATASETS.format(what=_WHAT["zarr"]) + "\n\n"
            "```python\n"
            "import zarr\n\n"
            f'root = zarr.open("./{name}", mode="r")\n'
            'actions, state = root["data/action"][:], root["data/state"][:]\n'
            'ends = root["meta/episode_ends"][:]  # exclusive end index of each episode\n'
            "```\n\n"
            "Diffusion Policy reads it with `ReplayBuffer.copy_from_path(path)`; `state` is "
            "`observation.state` followed by `observation.environment_state`, padded as in the layout below."
        )
    return (
        _NOT_FOR_DATASETS.format(what=_WHAT["maniskill"]) + "\n\n"
        "```python\n"
        "import h5py\n\n"
        f'with h5py.File("./{name}/{ctx["h5_name"]}", "r") as f:  # the .json beside it: seeds, env kwargs\n'
        '    actions = f["traj_0/actions"][:]  # (T, action dims); "traj_0/obs", if recorded: T + 1 rows\n'
        "```\n\n"
        "or with demokit, as episodes:\n\n"
        "```python\n"
        "from demokit.registry import open_source\n\n"
        f'with open_source("./{name}") as src:\n'
        "    for ep in src.episodes():\n"
        "        ep.actions, ep.obs, ep.env_states\n"
        "```\n\n"
        f"Export it for training with `demokit export ./{name} --format lerobot` (or `--format zarr`)."
    )


def render_card(
    manifest: Manifest, audit: dict[str, Any] | None = None, name: str = "", license: str = DEFAULT_LICENSE
) -> str:
    """The card's text; the same manifest and audit report give the same bytes."""
    from huggingface_hub import DatasetCard, DatasetCardData

    ctx = card_context(manifest, audit, name)
    tags = ["demokit", "ManiSkill3", "simulation", *ctx["env_ids"], ctx["control_mode"], ctx["format"]]
    loadable = ctx["format"] in _DATA_FILES
    data = DatasetCardData(
        license=license,
        task_categories=["robotics"],
        tags=list(dict.fromkeys(t for t in tags if t and t != "unknown")),
        configs=[{"config_name": "default", "data_files": _DATA_FILES[ctx["format"]]}] if loadable else None,
        size_categories=[_size_category(ctx["stats"]["frames"])],
        pretty_name=name,
        **({} if loadable else {"viewer": False}),
    )
    kind_line = (
        f"Demonstrations of {', '.join(ctx['env_ids']) or 'ManiSkill tasks'} for robot learning, "
        f"built by demokit: the {manifest.kind} at the end of {len(ctx['steps'])} recorded steps."
    )
    card = DatasetCard.from_template(
        data,
        template_path=TEMPLATE,
        kind_line=kind_line,
        format_line=_FORMAT_LINE.get(ctx["format"], ctx["format"]),
        how_to=_how_to(ctx),
        load_path=f"./{name}",
        **ctx,
    )
    text = str(card)
    return text if text.endswith("\n") else text + "\n"
