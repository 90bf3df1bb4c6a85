"""What training and evaluation need to know about a LeRobot export, read from its files and manifests.

Everything here comes from the dataset itself (``meta/``), its ``layout.json`` and its manifest chain
(export -> split -> replay -> generation), never from flags, so a policy is evaluated the way it was trained.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from demokit.errors import BadInput
from demokit.formats.lerobot.folder_checks import missing_parts
from demokit.formats.maniskill.read import read_env_info
from demokit.layout import ENV_STATE, STATE, Layout
from demokit.manifest import Manifest
from demokit.manifest_types import (
    KINDS,
    ONE_TASK,
    ExportManifest,
    OtherManifest,
    SourceManifest,
    TrainingManifest,
    reserved_seeds,
    table_env_ids,
    typed_chain,
)
from demokit.names import LAYOUT_FILE, MANIFEST_FILE


def nearest_value(m: Manifest | None, field: str) -> Any:
    """The typed field ``field`` (``control_mode``, ``fps``, ``repo_id`` ...) of the nearest step of the
    chain whose manifest kind has it set."""
    for t in typed_chain(m):
        value = getattr(t, field, None) if field in _FIELDS[type(t)] else None
        if value not in (None, "", [], {}):
            return value
    return None


_FIELDS = {cls: {f.name for f in dataclasses.fields(cls)} for cls in (*KINDS.values(), OtherManifest)}


def dataset_env_ids(m: Manifest | None) -> list[str]:
    """The tasks a dataset's episodes come from: the episode table of its export (or raw source), else the
    nearest step that names its tasks."""
    chain = typed_chain(m)
    for t in chain:
        if isinstance(t, ExportManifest | SourceManifest) and t.episode_table:
            return table_env_ids(t.episode_table)
    for t in chain:
        if isinstance(t, TrainingManifest) and t.env_ids:
            return list(t.env_ids)
        if isinstance(t, ONE_TASK) and t.env_id:
            return [t.env_id]
        if isinstance(t, ExportManifest) and t.tasks:
            return list(t.tasks)
    return []


def _input_env_info(m: Manifest | None) -> dict[str, Any]:
    """env_info of the first ManiSkill trajectory named as an input in the chain (when it still exists)."""

    for node in [m, *m.ancestors()] if m is not None else []:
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
    repo_id = nearest_value(manifest, "repo_id") or f"demokit/{root.name}"
    env_ids = dataset_env_ids(manifest)
    control_mode = nearest_value(manifest, "control_mode")
    info_env = _input_env_info(manifest) if not env_ids or not control_mode else {}
    if not env_ids:
        env_ids = [info_env["env_id"]] if "env_id" in info_env else list(layout.env_ids if layout else [])
    control_mode = control_mode or info_env.get("env_kwargs", {}).get("control_mode")
    return DatasetFacts(
        root=root,
        repo_id=str(repo_id),
        fps=float(info.get("fps", 0)),
        features=features,
        layout=layout,
        manifest=manifest,
        env_ids=env_ids,
        control_mode=control_mode,
        seeds=reserved_seeds(manifest),
        episode_lengths=_episode_lengths(root, str(repo_id)),
        stats_choice=nearest_value(manifest, "stats"),
    )


def _episode_lengths(root: Path, repo_id: str) -> list[int]:
    """Per-episode frame counts from LeRobot's own metadata loader."""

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
    NaN loss). The frames themselves are checked by the export gate, ``registry.check_dataset``."""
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
