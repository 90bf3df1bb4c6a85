"""The tests exercise the checkout they live in, in this process and in every process they start, even when
the .venv's editable install was made from another checkout (git worktrees sharing one .venv)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import demokit

CHECKOUT = Path(__file__).resolve().parents[2]


def test_this_process_imports_the_checkout():
    assert Path(demokit.__file__).resolve() == CHECKOUT / "demokit" / "__init__.py"


def test_child_processes_import_the_checkout(tmp_path):
    p = subprocess.run(
        [sys.executable, "-c", "import demokit; print(demokit.__file__)"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=True,
    )
    assert Path(p.stdout.strip()).resolve() == CHECKOUT / "demokit" / "__init__.py"
