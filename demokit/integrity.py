"""A dataset demokit wrote against the SHA-256 its manifest records for each output file.

Nothing inside a ManiSkill file or an export catches finite wrong values (flipped floats, a chunk written
over): its manifest can. Every writing command records its data files under ``outputs`` of the
``manifest.json`` it writes beside them (subsample, merge, replay, generate: the trajectory pair; export:
every file of the export); ``demokit validate`` checks them when a manifest is there.
"""

from __future__ import annotations

from pathlib import Path, PurePosixPath

from demokit.errors import BadInput
from demokit.hashing import sha256_file, sha256_path
from demokit.manifest import Manifest
from demokit.names import MANIFEST_FILE
from demokit.problem import Problem


def dataset_folder(path: Path | str) -> Path:
    """The folder that holds a dataset's files and manifest (a ManiSkill file's own folder)."""
    p = Path(path)
    return p if p.is_dir() else p.parent


def _parts(recorded: str) -> list[str]:
    return [p for p in PurePosixPath(recorded).parts if p not in ("/", "..", ".", "~", "…")]


def located(folder: Path, recorded: list[str]) -> dict[str, Path | None]:
    """The file of ``folder`` each ``outputs`` entry names, or None where it is missing. Manifests record paths
    relative to a workspace or to the folder above the dataset (``demokit.portable``), and a dataset may have
    been moved or renamed since: one prefix is dropped from every entry alike, the one under which the most
    entries are found (a missing file cannot match another file of the same bytes elsewhere in the folder)."""
    parts = {r: _parts(r) for r in recorded}
    depth = max((len(p) for p in parts.values()), default=0)
    best: dict[str, Path | None] = dict.fromkeys(recorded)
    for k in range(depth):
        cands = {r: folder.joinpath(*p[k:]) if len(p) > k else None for r, p in parts.items()}
        found = {r: c if c is not None and c.is_file() else None for r, c in cands.items()}
        if sum(f is not None for f in found.values()) > sum(f is not None for f in best.values()):
            best = found
    return best


def manifest_problems(path: Path | str) -> tuple[list[Problem], Path | None]:
    """(problems, the manifest checked, or None where the dataset has none): each output file the manifest
    beside ``path`` lists is there, with the SHA-256 it records."""

    folder = dataset_folder(path)
    mpath = folder / MANIFEST_FILE
    if not mpath.is_file():
        return [], None
    try:
        outputs = Manifest.read(mpath).outputs
    except BadInput as e:
        return [Problem(str(mpath), str(e).removeprefix(f"{mpath}: "))], mpath
    probs = []
    entries = [(str(e.get("path", "")), e.get("sha256")) for e in outputs]
    entries = [(recorded, want) for recorded, want in entries if recorded and want]
    where = located(folder, [recorded for recorded, _ in entries])
    for recorded, want in entries:
        found = where[recorded]
        if found is None:
            probs.append(Problem(str(mpath), f"lists the output {recorded}, which is missing from {folder}"))
        elif sha256_path(found) != want:
            msg = f"its SHA-256 differs from the one its manifest {mpath} records: it changed after it was written"
            probs.append(Problem(str(found), msg))
    return probs, mpath


def output_entries(folder: Path, skip: tuple[str, ...] = (MANIFEST_FILE,)) -> list[dict[str, str]]:
    """``outputs`` entries (path relative to ``folder``, SHA-256, role) of every file below ``folder``."""

    files = sorted(
        p for p in folder.rglob("*") if p.is_file() and p.relative_to(folder).as_posix() not in skip
    )
    return [
        {"path": p.relative_to(folder).as_posix(), "sha256": sha256_file(p), "role": "data"} for p in files
    ]
