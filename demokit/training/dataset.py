"""What training and evaluation need to know about a LeRobot export, read from its files and manifests.

Everything here comes from the dataset itself (``meta/``), its ``layout.json`` and its manifest chain
(export -> split -> replay -> generation), never from flags, so a policy is evaluated the way it was trained.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from demokit.errors import BadInput
from demokit.layout import ENV_STATE, STATE, Layout
from demokit.manifest import Manifest
from demokit.workspace import LAYOUT_FILE, MANIFEST_FILE

CONTROL_MODE_KEYS = ("control_mode", "target_control_mode")
ENV_KEYS = ("env_ids", "env_id", "tasks")


def iter_manifests(m: Manifest | None) -> Iterator[Manifest]:
    """The manifest and its ancestors, nearest first."""
    if m is None:
        return
    yield m
    yield from m.ancestors()


def find_value(m: Manifest | None, keys: Iterable[str]) -> Any:
    """The first of ``keys`` found in the parameters or results of ``m`` or its nearest ancestor."""
    keys = tuple(keys)
    for node in iter_manifests(m):
        for section in (node.parameters, node.results):
            for k in keys:
                if section.get(k) not in (None, "", []):
                    return section[k]
    return None


def _ints(obj: Any) -> Iterator[int]:
    if isinstance(obj, bool):
        return
    if isinstance(obj, int):
        yield obj
    elif isinstance(obj, dict):
        for v in obj.values():
            yield from _ints(v)
    elif isinstance(obj, list | tuple):
        for v in obj:
            yield from _ints(v)


def _seed_fields(obj: Any) -> Iterator[int]:
    """Integers under any ``episode_seed``/``episode_seeds`` key, however deep (episode tables, records)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k in ("episode_seed", "episode_seeds"):
                yield from _ints(v)
            else:
                yield from _seed_fields(v)
    elif isinstance(obj, list | tuple):
        for v in obj:
            yield from _seed_fields(v)


def manifest_seeds(m: Manifest | None) -> set[int]:
    """Every seed recorded anywhere in the chain (episode seeds of every table, split and training seeds):
    all are kept out of evaluation."""
    seeds: set[int] = set()
    for node in iter_manifests(m):
        seeds.update(_ints(node.seeds))
        seeds.update(_seed_fields(node.parameters))
        seeds.update(_seed_fields(node.results))
    return seeds


def dataset_env_ids(m: Manifest | None) -> list[str]:
    """The tasks a dataset's episodes come from (its export's episode table), in first-seen order."""
    for node in iter_manifests(m):
        table = node.results.get("episode_table")
        if isinstance(table, list) and table:
            return list(
                dict.fromkeys(str(e["env_id"]) for e in table if isinstance(e, dict) and "env_id" in e)
            )
    return []


def _input_env_info(m: Manifest | None) -> dict[str, Any]:
    """env_info of the first ManiSkill trajectory named as an input in the chain (when it still exists)."""
    from demokit.sources.maniskill import read_env_info

    for node in iter_manifests(m):
        for entry in node.inputs:
            p = Path(entry.get("path", ""))
            if p.suffix in (".h5", ".json") and p.with_suffix(".json").is_file():
                try:
                    return read_env_info(p)
                except BadInput:
                    continue
    return {}


@dataclasses.dataclass
class DatasetFacts:
    """A LeRobot export as training and evaluation see it."""

    root: Path
    repo_id: str
    fps: float
    features: dict[str, list[int]]  # feature name -> shape
    layout: Layout | None
    manifest: Manifest | None
    env_ids: list[str]
    control_mode: str | None
    seeds: set[int]
    episode_lengths: list[int]
    stats_choice: str | None

    @property
    def max_episode_length(self) -> int:
        return max(self.episode_lengths) if self.episode_lengths else 0

    def shapes(self) -> dict[str, list[int]]:
        """Shapes of the features the policy sees (observations and action)."""
        return {k: v for k, v in self.features.items() if k in (STATE, ENV_STATE, "action")}

    def summary(self) -> dict[str, Any]:
        return {
            "root": str(self.root),
            "repo_id": self.repo_id,
            "env_ids": self.env_ids,
            "control_mode": self.control_mode,
            "fps": self.fps,
            "episodes": len(self.episode_lengths),
            "frames": sum(self.episode_lengths),
            "max_episode_length": self.max_episode_length,
            "shapes": self.shapes(),
            "stats": self.stats_choice,
        }


def read_dataset(root: Path | str) -> DatasetFacts:
    """Read a LeRobot v3.0 export root (``meta/info.json``, episodes, layout.json, manifest.json)."""
    root = Path(root).resolve()
    info_path = root / "meta" / "info.json"
    if not info_path.is_file():
        raise BadInput(f"{root}: not a LeRobot dataset root (no meta/info.json); pass an export directory")
    try:
        info = json.loads(info_path.read_text())
    except (OSError, ValueError) as e:
        raise BadInput(f"{info_path}: unreadable ({e})") from e
    features = {k: list(v.get("shape", [])) for k, v in info.get("features", {}).items()}
    for need in (STATE, ENV_STATE, "action"):
        if need not in features:
            raise BadInput(
                f"{root}: dataset has no {need!r} feature; diffusion training needs observation.state, "
                "observation.environment_state and action (export it with `demokit export --format lerobot`)"
            )
    manifest = Manifest.read(root / MANIFEST_FILE) if (root / MANIFEST_FILE).is_file() else None
    layout = Layout.read(root / LAYOUT_FILE) if (root / LAYOUT_FILE).is_file() else None
    repo_id = find_value(manifest, ("repo_id",)) or f"demokit/{root.name}"
    env_ids: Any = dataset_env_ids(manifest) or find_value(manifest, ENV_KEYS)
    env_ids = [env_ids] if isinstance(env_ids, str) else list(env_ids or [])
    info_env = _input_env_info(manifest) if not env_ids or not find_value(manifest, CONTROL_MODE_KEYS) else {}
    if not env_ids:
        env_ids = [info_env["env_id"]] if "env_id" in info_env else list(layout.env_ids if layout else [])
    control_mode = find_value(manifest, CONTROL_MODE_KEYS) or info_env.get("env_kwargs", {}).get(
        "control_mode"
    )
    return DatasetFacts(
        root=root,
        repo_id=str(repo_id),
        fps=float(info.get("fps", 0)),
        features=features,
        layout=layout,
        manifest=manifest,
        env_ids=env_ids,
        control_mode=control_mode,
        seeds=manifest_seeds(manifest),
        episode_lengths=_episode_lengths(root, str(repo_id)),
        stats_choice=find_value(manifest, ("stats",)),
    )


def _episode_lengths(root: Path, repo_id: str) -> list[int]:
    """Per-episode frame counts from LeRobot's own metadata loader."""
    from demokit.sources.lerobot import missing_parts

    problem = missing_parts(root)
    if problem:
        raise BadInput(problem)
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    try:
        meta = LeRobotDatasetMetadata(repo_id, root=root)
    except Exception as e:  # LeRobot raises several types for a broken root
        raise BadInput(
            f"{root}: LeRobot cannot read this dataset's metadata ({e.__class__.__name__}: {e})"
        ) from e
    return [int(x) for x in meta.episodes["length"]]


def check_finite_dataset(root: Path) -> None:
    """Refuse an export whose normalization stats hold a NaN or Inf (LeRobot would train on them and print a
    NaN loss). The frames themselves are checked by the export gate, ``validation.check_dataset``."""
    stats = root / "meta" / "stats.json"
    if not stats.is_file():
        return
    try:
        bad = _non_finite_path(json.loads(stats.read_text()))
    except ValueError as e:
        raise BadInput(f"{stats}: not valid JSON ({e})") from e
    if bad:
        raise BadInput(f"{stats}: non-finite normalization statistic at {bad}")


def _non_finite_path(obj: Any, path: str = "") -> str | None:
    if isinstance(obj, float):
        return None if obj == obj and abs(obj) != float("inf") else path or "(top)"
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list) else ()
    for k, v in items:
        hit = _non_finite_path(v, f"{path}/{k}" if path else str(k))
        if hit:
            return hit
    return None
