"""The manifest of a study (``study.json``): its config, the stack, and every condition's curves and metrics.

Unlike the step manifests it is not an envelope with parents: a study is a grid of runs, and each run's
training and evaluation manifests (in its own folders) hold that run's inputs, seeds and hashes.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, ClassVar

from demokit.errors import BadInput

# condition -> training seed (as text, the JSON key) -> [(step, metric value), ...]
Curves = dict[str, dict[str, list[list[float]]]]


OPTIONAL = ("commit", "preset_values", "evaluation")


@dataclasses.dataclass(kw_only=True)
class StudyManifest:
    KIND: ClassVar[str] = "study"
    name: str
    config: str  # the config file's name (no machine path)
    config_sha256: str
    command: str
    versions: dict[str, str]
    metric: str
    success_threshold: float
    metrics: list[dict[str, Any]] = dataclasses.field(default_factory=list)  # one row per condition
    curves: Curves = dataclasses.field(default_factory=dict)
    commit: str = ""  # demokit's git commit ("" outside a checkout; "+dirty" when it had local changes)
    preset_values: dict[str, Any] = dataclasses.field(default_factory=dict)  # the training preset as run
    evaluation: dict[str, Any] = dataclasses.field(default_factory=dict)  # sampler, action steps, seed sets

    def to_json(self) -> str:
        """The file's text: the fields in order, indented, one final newline; the provenance fields added
        since the first studies (``OPTIONAL``) only when set, so an older study.json keeps its bytes."""
        data = dataclasses.asdict(self)
        return json.dumps({k: v for k, v in data.items() if k not in OPTIONAL or v}, indent=2) + "\n"

    @classmethod
    def read(cls, path: Path) -> StudyManifest:
        """A ``study.json``; one clear error when it is not one."""
        try:
            data = json.loads(path.read_text())
            names = {f.name for f in dataclasses.fields(cls)}
            return cls(**{k: v for k, v in data.items() if k in names})
        except (OSError, ValueError, TypeError) as e:
            raise BadInput(f"{path}: not a demokit study.json ({e})") from None

    def seed_curves(self, condition: str) -> list[list[tuple[int, float]]]:
        """One curve per training seed of ``condition``: (step, value) pairs."""
        return [[(int(s), float(v)) for s, v in c] for c in self.curves[condition].values()]

    def reserved_seeds(self) -> set[int]:
        """None of its own: its runs reserve theirs in their training and evaluation manifests."""
        return set()
