"""A dataset demokit wrote against the SHA-256 its manifest records for each output file.

Nothing inside a ManiSkill file or an export catches finite wrong values (flipped floats, a chunk written
over): its manifest can. Every writing command records its data files under ``outputs`` of the
``manifest.json`` it writes beside them (subsample, merge, replay, generate: the trajectory pair; export:
every file of the export); ``demokit validate`` checks them when a manifest is there.
"""

from __future__ import annotations

from pathlib import Path, PurePosixPath

from demokit.errors import BadInput
from demokit.hashing import sha256_path
from demokit.names import MANIFEST_FILE
from demokit.problem import Problem


def dataset_folder(path: Path | str) -> Path:
    """The folder that holds a dataset's files and manifest (a ManiSkill file's own folder)."""
    p = Path(path)
    return p if p.is_dir() else p.parent


def locate(folder: Path, recorded: str) -> Path | None:
    """The file of ``folder`` an ``outputs`` entry names: manifests record paths relative to a workspace or
    to the folder above the dataset (``demokit.portable``), so the longest tail of the recorded path found
    inside ``folder`` is it."""
    parts = [p for p in PurePosixPath(recorded).parts if p not in ("/", "..", ".", "~", "…")]
    for k in range(len(parts)):
        cand = folder.joinpath(*parts[k:])
        if cand.is_file():
            return cand
    return None


def manifest_problems(path: Path | str) -> tuple[list[Problem], Path | None]:
    """(problems, the manifest checked, or None where the dataset has none): each output file the manifest
    beside ``path`` lists is there, with the SHA-256 it records."""
    from demokit.manifest import Manifest

    folder = dataset_folder(path)
    mpath = folder / MANIFEST_FILE
    if not mpath.is_file():
        return [], None
    try:
        outputs = Manifest.read(mpath).outputs
    except BadInput as e:
        return [Problem(str(mpath), str(e).removeprefix(f"{mpath}: "))], mpath
    probs = []
    for entry in outputs:
        recorded, want = str(entry.get("path", "")), entry.get("sha256")
        if not recorded or not want:
            continue
        found = locate(folder, recorded)
        if found is None:
            probs.append(Problem(str(mpath), f"lists the output {recorded}, which is missing from {folder}"))
        elif sha256_path(found) != want:
            msg = f"its SHA-256 differs from the one its manifest {mpath} records: it changed after it was written"
            probs.append(Problem(str(found), msg))
    return probs, mpath


def output_entries(folder: Path, skip: tuple[str, ...] = (MANIFEST_FILE,)) -> list[dict[str, str]]:
    """``outputs`` entries (path relative to ``folder``, SHA-256, role) of every file below ``folder``."""
    from demokit.hashing import sha256_file

    files = sorted(
        p for p in folder.rglob("*") if p.is_file() and p.relative_to(folder).as_posix() not in skip
    )
    return [
        {"path": p.relative_to(folder).as_posix(), "sha256": sha256_file(p), "role": "data"} for p in files
    ]
