"""Every ``DEMOKIT_*`` environment variable demokit reads, read here and nowhere else.

User settings:

- ``DEMOKIT_CACHE``: the folder every cache lives under (default ``~/.cache/demokit``);
- ``DEMOKIT_FILE_CACHE=0``: remembered file checks off (``demokit.filecache``);
- ``DEMOKIT_PROGRESS``: progress as plain lines in a log (a terminal gets bars whatever it says);
- ``DEMOKIT_TORCH_THREADS``: torch CPU threads of a training (default: the cores shared by the jobs).

Channels between a demokit process and the children it starts (set by the parent, read by the child):

- ``DEMOKIT_PARENT_PID``: the child dies with that parent (``demokit.children``);
- ``TrainerChannel``: what LeRobot's trainer child runs with (threads, EMA power, item path, per-step losses).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

PREFIX = "DEMOKIT_"
PARENT_PID = "DEMOKIT_PARENT_PID"


def cache_root() -> Path:
    return Path(os.environ.get("DEMOKIT_CACHE", Path.home() / ".cache" / "demokit"))


def file_cache_on() -> bool:
    return os.environ.get("DEMOKIT_FILE_CACHE", "1") != "0"


def progress_lines() -> bool:
    return bool(os.environ.get("DEMOKIT_PROGRESS"))


def torch_threads(default: int) -> int:
    """``DEMOKIT_TORCH_THREADS`` (at least 1), else ``default`` (also where it is not a whole number)."""
    try:
        return max(1, int(os.environ.get("DEMOKIT_TORCH_THREADS", str(default))))
    except ValueError:
        return default


def take_parent_pid() -> str | None:
    """``DEMOKIT_PARENT_PID``, taken out of the environment (so the child's own children do not see it)."""
    return os.environ.pop(PARENT_PID, None)


def demokit_vars() -> dict[str, str]:
    """Every ``DEMOKIT_*`` variable set here (what a Ray worker is given to run demokit the same way)."""
    return {k: v for k, v in os.environ.items() if k.startswith(PREFIX)}


@dataclasses.dataclass(frozen=True)
class TrainerChannel:
    """What LeRobot's trainer child (``demokit.training.lerobot_entry``) runs with, passed in its environment."""

    threads: int = 1
    ema_power: float = 0.0
    data_path: str = ""  # "" : the child's default item path
    step_losses: str | None = None  # a file the child writes each step's loss to (tests, the speed bench)

    def to_env(self) -> dict[str, str]:
        env = {"DEMOKIT_TORCH_THREADS": str(self.threads), "DEMOKIT_EMA_POWER": str(self.ema_power)}
        env["DEMOKIT_DATA_PATH"] = self.data_path
        return env | ({"DEMOKIT_STEP_LOSSES": self.step_losses} if self.step_losses else {})

    @classmethod
    def from_env(cls) -> TrainerChannel:
        return cls(
            threads=torch_threads(1),
            ema_power=float(os.environ.get("DEMOKIT_EMA_POWER", "0")),
            data_path=os.environ.get("DEMOKIT_DATA_PATH", ""),
            step_losses=os.environ.get("DEMOKIT_STEP_LOSSES") or None,
        )
