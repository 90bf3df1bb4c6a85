"""A card for a ManiSkill trajectory file that no demokit command wrote (no manifest beside it).

``raw_manifest(path)`` describes what the file itself says (env, control and observation modes, counts,
lengths, success, duplicate reset seeds) as a manifest of kind ``source``; where the file came from is
unknown, and the card says so.
"""

from __future__ import annotations

from pathlib import Path

from demokit.formats.maniskill.read import ManiSkillSource
from demokit.manifest import Manifest
from demokit.manifest_types import SourceManifest
from demokit.seeds import duplicate_seeds

PROVENANCE_UNKNOWN = (
    "Provenance unknown: the file has no demokit manifest, so what made it (tool, expert or teleoperation, "
    "versions, command) is only what its .json says; the card describes the file's own contents."
)


def raw_manifest(path: Path | str) -> Manifest:
    """The ``source`` manifest of a ManiSkill file, read from the file alone."""

    with ManiSkillSource(path) as src:
        lengths = [int(n) for n in src.lengths()]
        table = [
            {
                "env_id": src.env_id,
                "episode_id": r.episode_id,
                "episode_seed": r.episode_seed,
                "control_mode": r.control_mode or src.control_mode,
                "length": n,
                "success": r.success,
            }
            for r, n in zip(src.records, lengths, strict=True)
        ]
        dups = duplicate_seeds((r.episode_id, r.episode_seed) for r in src.records)
        m = Manifest.of(
            SourceManifest(
                env_id=src.env_id,
                control_mode=src.control_mode,
                obs_mode=src.obs_mode,
                episodes=len(table),
                frames=sum(lengths),
                file_control_mode=src.control_mode,
                obs_modes=[src.obs_mode or "none"],
                source_type=src.header.source_type or "unknown",
                sim_backend=src.sim_backend or "unknown",
                duplicate_seeds={str(s): ids for s, ids in dups.items()},
                provenance="unknown (no demokit manifest)",
                episode_table=table,
            ),
            command="unknown (no demokit manifest)",
            versions={},
            created_at="unknown",
        )
        m.inputs.append({"path": str(src.h5_path), "sha256": src.sha256, "role": "trajectory"})
    return m


def raw_limitations(m: Manifest) -> list[str]:
    """The card's extra lines for a raw file: provenance and reset seeds used more than once."""
    out = [PROVENANCE_UNKNOWN]
    dups = SourceManifest.from_manifest(m).duplicate_seeds or {}
    if dups:
        shown = "; ".join(
            f"seed {s}: episodes {', '.join(map(str, ids))}" for s, ids in list(dups.items())[:10]
        )
        out.append(f"{len(dups)} reset seeds are used by more than one episode ({shown}).")
    return out
