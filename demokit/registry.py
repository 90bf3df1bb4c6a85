"""The registry of formats: which reader opens a dataset path, and the checks of any dataset through it.

``FORMATS`` lists each format (``formats.base.Format``) as its folder ``formats/<name>/`` makes it: a detector
(``detect.py``: told from the files alone) and an opener. ManiSkill files open through
``formats.maniskill.validate.open_consistent`` (the header fits ManiSkill, the ``.json`` and ``.h5`` agree),
LeRobot and zarr exports through their readers (``formats/<name>/read.py``). This module sits above the
formats, so the readers never import the checks that read them. A format's export writer is
``demokit.export.writers``'s (it works from the export's plan, above this module).
"""

from __future__ import annotations

import contextlib
from pathlib import Path

from demokit.errors import BadInput
from demokit.formats.base import Format, Source
from demokit.formats.lerobot.detect import is_lerobot
from demokit.formats.lerobot.folder_checks import info_problem, lerobot_problems, missing_parts
from demokit.formats.lerobot.read import LeRobotSource, is_demokit_export, load_lerobot
from demokit.formats.maniskill.detect import is_maniskill
from demokit.formats.maniskill.validate import open_consistent, validate
from demokit.formats.zarr.detect import is_zarr
from demokit.formats.zarr.read import ZarrSource
from demokit.integrity import manifest_problems
from demokit.problem import Problem, raise_first

__all__ = ["FORMATS", "check_dataset", "claimed", "export_format", "open_source", "validate_dataset"]

# the formats, in the order their detectors are asked; a new format: its folder and one line here
FORMATS: tuple[Format, ...] = (
    Format("maniskill", is_maniskill, open_consistent),
    Format("lerobot", is_lerobot, LeRobotSource),
    Format("zarr", is_zarr, ZarrSource),
)


def export_format(path: Path | str) -> str | None:
    """ "lerobot" or "zarr" for an export folder, else None."""
    p = Path(path)
    return "lerobot" if is_lerobot(p) else "zarr" if is_zarr(p) else None


def claimed(path: Path | str) -> bool:
    """Whether a format reads ``path`` (it exists and a detector claims it)."""
    p = Path(path)
    return p.exists() and any(f.detect(p) for f in FORMATS)


def open_source(path: Path | str) -> Source:
    """Open any supported dataset path as an Episode source; an export with a demokit manifest only while
    its files match the SHA-256 the manifest records (``integrity``: every command that reads an export,
    not only ``validate``, refuses one changed after it was written)."""
    p = Path(path)
    if not p.exists() and not p.with_suffix(".h5").exists():
        raise BadInput(f"{p}: no such file or directory")
    for f in FORMATS:
        if f.detect(p):
            if f.name != "maniskill":  # an export demokit wrote is read only as it was written
                raise_first(manifest_problems(p)[0])
            return f.open(p)
    raise BadInput(
        f"{p}: not a dataset demokit can read (ManiSkill .h5/.json, LeRobot export or zarr export)"
    )


def validate_dataset(path: Path | str, check_data: bool = True) -> list[Problem]:
    """``formats.maniskill.validate.validate`` for any dataset demokit reads: a ManiSkill file, or a zarr or
    LeRobot export (opened by its reader, which checks the store, then every episode read through the export's
    schema check)."""
    p = Path(path)
    fmt = export_format(p)
    if fmt is None:
        try:
            return validate(p, check_data)
        except BadInput as e:
            return [Problem.of(p, e)]
    if fmt == "lerobot":
        found = lerobot_problems(p) if check_data else [x for x in [missing_parts(p) or info_problem(p)] if x]
        if found or not is_demokit_export(p):  # any LeRobot v3.0 dataset: its own checks, then LeRobot's loader
            return [Problem.of(p, BadInput(line)) for line in found] or _loads(p)
    try:
        src = open_source(p)
    except BadInput as e:
        return [Problem.of(p, e)]
    probs: list[Problem] = []
    with contextlib.closing(src):
        for i in src.ids if check_data else []:
            try:
                src.read(i)
            except BadInput as e:
                probs.append(Problem.of(p, e))
    return probs


def _loads(root: Path) -> list[Problem]:
    """[] when LeRobot's own loader opens ``root``, else its failure as a problem."""
    try:
        load_lerobot(root).meta  # noqa: B018  (loading is the check)
    except BadInput as e:
        return [Problem.of(root, e)]
    return []


def check_dataset(path: Path | str) -> bool:
    """BadInput with the first problem ``validate_dataset`` finds; False where no format claims ``path``
    (e.g. a folder holding only manifests), True for a sound dataset."""
    if not claimed(path):
        raise_first(manifest_problems(path)[0])  # a manifest's outputs missing: a damaged dataset, not none
        return False
    probs = validate_dataset(path)
    raise_first(probs)
    return True
