from __future__ import annotations

import click

from demokit.cli_util import json_option, print_json, print_table
from demokit.doctor import diagnose


@click.command("doctor")
@json_option
def command(as_json: bool) -> None:
    """One table of the stack: Python, torch, ManiSkill, SAPIEN render device, CUDA, LeRobot, Rerun, FFmpeg."""
    rows = diagnose()
    if as_json:
        print_json(rows)
        return
    print_table(
        [(r["check"], r["value"], "ok" if r["ok"] else "NO", r["note"]) for r in rows],
        ["check", "value", "", "what it means"],
        title="demokit doctor",
    )
