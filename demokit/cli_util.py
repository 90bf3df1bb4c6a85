"""CLI conventions shared by every command: options, progress, tables, JSON output.

- ``--out`` is a directory for commands that write datasets, a file for ``viz`` and ``card``.
- ``--force`` replaces an existing output; without it demokit refuses.
- ``--json`` prints machine-readable output on stdout.
- Exit codes: 0 ok, 1 findings (audit, validate --strict), 2 bad input.
"""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Sequence
from typing import Any, TypeVar

import click

from demokit.names import WORKSPACE_FILE
from demokit.progress import progress

__all__ = ["progress"]  # re-exported: commands use it too

T = TypeVar("T")
_FIELD = re.compile(r"`([a-z][a-z0-9_]*)`")

force_option = click.option("--force", is_flag=True, help="Replace an existing output.")
json_option = click.option("--json", "as_json", is_flag=True, help="Machine-readable output on stdout.")
allow_mixed_option = click.option(
    "--allow-mixed-demonstrators",
    is_flag=True,
    help="Mix inputs of one env whose demonstrators differ (episode length, action range, saturation, "
    "smoothness) without a warning; the manifest records the comparison either way.",
)
workers_option = click.option(
    "--workers", type=click.IntRange(min=1), default=1, show_default=True, help="Worker processes."
)
executor_option = click.option(
    "--executor",
    type=click.Choice(["local", "ray"]),
    default=None,
    help="Where the workers run: local processes, or Ray tasks on the cluster at RAY_ADDRESS (else a local "
    "Ray) [default: the workspace's executor, else local]. The output is the same on either.",
)


def executor_spec(name: str | None) -> Any:
    """The ``ExecutorSpec`` of ``--executor``, else of the workspace's ``executor`` default, else local; the
    ray executor needs Ray installed (one line, exit 2, without it)."""
    from demokit.errors import BadInput
    from demokit.execution import EXECUTORS, ExecutorSpec, require_ray
    from demokit.workspace import find_workspace

    if name is None:
        ws = find_workspace()
        name = ws.defaults.executor if ws is not None else "local"
        if name not in EXECUTORS:
            raise BadInput(
                f"{ws.root / WORKSPACE_FILE}: [defaults] executor {name!r}: choose one of {', '.join(EXECUTORS)}"
            )
    spec = ExecutorSpec(name)
    if spec.kind == "ray":
        require_ray()
    return spec


def on_executor(line: str, spec: Any) -> str:
    """A summary line with the executor's label (the node count on Ray); a local run's line as it was."""
    from demokit.execution import executor_for

    label = executor_for(spec).label() if spec.kind != "local" else ""
    return f"{line} ({label})" if label else line


def out_dir_option(required: bool = False, help: str = "Output directory.") -> Any:
    return click.option("--out", type=click.Path(file_okay=False), required=required, help=help)


def out_file_option(required: bool = False, help: str = "Output file.") -> Any:
    return click.option("--out", type=click.Path(dir_okay=False), required=required, help=help)


def flag_message(message: str, command: click.Command | None) -> str:
    """``message`` with each backquoted field that is an option of ``command`` shown as its flag
    (```max_episode_steps``` -> ``--max-episode-steps``); other backquoted text stays as it is."""
    if command is None:
        return message
    flags = {p.name: max(p.opts, key=len) for p in command.params if isinstance(p, click.Option) and p.name}
    return _FIELD.sub(lambda m: flags.get(m.group(1), m.group(0)), message)


def flagged(message: str) -> str:
    """A library message (a note, a stop reason) as the running command shows it: fields as its flags."""
    ctx = click.get_current_context(silent=True)
    return flag_message(message, ctx.command if ctx is not None else None)


def print_table(rows: Sequence[Sequence[Any]], headers: Sequence[str], title: str | None = None) -> None:
    from rich.console import Console
    from rich.table import Table

    from demokit.outpaths import printable

    t = Table(title=title, show_lines=False)
    for h in headers:
        t.add_column(str(h))
    for r in rows:
        t.add_row(*[printable(str(c)) for c in r])  # a newline in a path would split its row
    Console(width=max(100, Console().width)).print(t)


def print_json(obj: Any) -> None:
    from demokit.manifest import json_default

    click.echo(json.dumps(obj, indent=2, default=json_default))


def command_argv() -> list[str]:
    """The running command's line, ``demokit`` first, as ``demokit.cli.main`` passed it to click (``sys.argv``
    where no demokit command runs)."""
    ctx = click.get_current_context(silent=True)
    obj = ctx.find_root().obj if ctx is not None else None
    return list(obj["argv"]) if isinstance(obj, dict) and "argv" in obj else list(sys.argv)


def command_line() -> str:
    """The running command's line as its manifests record it (``demokit`` and its arguments): what each
    command passes to the job it starts as ``command``."""
    from demokit.manifest import command_text

    return command_text(command_argv()[1:])


def summary(line: str) -> None:
    """The short closing line every long command prints (on one line: ``outpaths.one_line``)."""
    from demokit.outpaths import one_line

    click.secho(one_line(line, command_argv()), fg="green", err=True)
