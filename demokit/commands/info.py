from __future__ import annotations

import click

from demokit.cli_util import json_option, print_json, print_table
from demokit.trajectory_info import trajectory_info


def _human_bytes(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024:
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TiB"


@click.command("info")
@click.argument("path", type=click.Path())
@json_option
def command(path: str, as_json: bool) -> None:
    """Summarize the ManiSkill trajectory file PATH (.h5 with its .json)."""
    info = trajectory_info(path)
    if as_json:
        print_json(info)
        return
    s = info["steps"]
    dups = info["duplicate_seeds"]
    rows = [
        ("file", info["path"]),
        ("env id", info["env_id"]),
        ("control mode", info["control_mode"]),
        ("obs mode", info["obs_mode"]),
        ("sim backend", info["sim_backend"]),
        ("episodes", info["episodes"]),
        ("steps", f"{s['total']} total; min {s['min']}, median {s['median']:g}, max {s['max']}"),
        (
            "max_episode_steps",
            f"{info['max_episode_steps']} ({info['episodes_over_step_limit']} episodes exceed it)",
        ),
        ("success rate", "unknown" if info["success_rate"] is None else f"{info['success_rate']:.1%}"),
        (
            "duplicate seeds",
            ", ".join(f"{k} (episodes {', '.join(map(str, v))})" for k, v in dups.items()) or "none",
        ),
        ("obs", ", ".join(f"{k} {tuple(v)}" for k, v in info["obs"].items()) or "none stored"),
        ("action dim", info["action_dim"]),
        ("size", _human_bytes(info["file_bytes"])),
        ("sha256", info["sha256"][:16] + "…"),
    ]
    print_table(rows, ["", ""], title=f"demokit info: {info['env_id']}")
