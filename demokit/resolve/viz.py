"""Where ``demokit viz`` writes a recording: ``audits/<dataset>.rrd`` of the workspace holding the dataset, else
of the working folder's (beside the audit report), else ``./<dataset>.rrd``."""

from __future__ import annotations

from pathlib import Path

from demokit.audit.report_file import dataset_name
from demokit.formats.maniskill.read import read_env_info
from demokit.resolve.audit import dataset_workspace
from demokit.workspace import working_dir


def recording_out(path: Path | str, out: Path | str | None) -> Path:
    """``out`` as given, else the default above."""

    if out is not None:
        return Path(out)
    p = Path(path).resolve()
    ws = dataset_workspace(p)
    if ws is not None:
        return ws.recording_path(dataset_name(p, ws.root))
    return working_dir() / f"{_default_name(path)}.rrd"


def _default_name(path: Path | str) -> str:
    """``<env id>-<folder>`` for a ManiSkill file (``PickCube-v1-motionplanning``), else the folder name."""

    name = dataset_name(path)
    p = Path(path)
    if p.suffix in (".h5", ".json"):
        env_id = read_env_info(p)["env_id"]
        if env_id not in name:
            name = f"{env_id}-{name}"
    return name
