"""The ``demokit`` command: a thin layer that parses arguments and calls one library function.

Commands load lazily (``demokit --help`` does not import the simulator). Every DemokitError becomes one
line on stderr and its exit code; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import importlib
import sys

import click

from demokit import __version__
from demokit.cli_util import flag_message
from demokit.errors import EXIT_BAD_INPUT, DemokitError
from demokit.outpaths import one_line

# name -> (module, short help). Each module defines ``command``, a click command.
# one-command processes whose own process builds no simulator before its pool: workers are forked
FORKING_COMMANDS = frozenset({"generate", "export", "eval", "study"})
COMMANDS: dict[str, tuple[str, str]] = {
    "init": ("demokit.commands.init", "Create a workspace (demokit.toml and its folders)."),
    "info": ("demokit.commands.info", "Summarize a trajectory file."),
    "validate": ("demokit.commands.validate", "Check a trajectory file; one line per problem."),
    "layout": ("demokit.commands.layout", "Print the (union) layout of one or more tasks."),
    "doctor": ("demokit.commands.doctor", "What works on this machine and what does not."),
    "pipeline": ("demokit.commands.pipeline", "Run the main job end to end in a workspace."),
    "fetch": ("demokit.commands.fetch", "Download ManiSkill's official demos of an env (download_demo)."),
    "generate": ("demokit.commands.generate", "Generate demos with an expert (scripted or ppo:CHECKPOINT)."),
    "expert": ("demokit.commands.expert", "Train RL (PPO) experts: `demokit expert train`."),
    "replay": (
        "demokit.commands.replay",
        "Convert demos to another control/obs mode with ManiSkill's replay.",
    ),
    "merge": ("demokit.commands.merge", "Merge trajectory files of one env/control/obs mode."),
    "subsample": ("demokit.commands.subsample", "Nested seeded subsets (--n, or --sizes/--seeds grids)."),
    "export": (
        "demokit.commands.export",
        "Export to LeRobot v3.0 or Diffusion Policy zarr, padded to a layout.",
    ),
    "train": ("demokit.commands.train", "Train LeRobot's diffusion policy on an export."),
    "eval": ("demokit.commands.eval", "Evaluate a policy in the ManiSkill simulator."),
    "study": ("demokit.commands.study", "Run a grid of train/eval runs from a config."),
    "viz": ("demokit.commands.viz", "Write a Rerun recording of a dataset."),
    "audit": ("demokit.commands.audit", "Automatic quality checks of a dataset."),
    "card": ("demokit.commands.card", "Render a dataset's data card from its manifests."),
}


class LazyGroup(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS:
            return None
        module = importlib.import_module(COMMANDS[name][0])
        return module.command

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(n, h) for n, (_, h) in COMMANDS.items()]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="demokit")
@click.option("--debug", is_flag=True, help="Show tracebacks instead of one-line errors.")
@click.pass_context
def cli(ctx: click.Context, debug: bool) -> None:
    """demokit: demonstration datasets for robot learning."""
    ctx.ensure_object(dict)["debug"] = debug


def invoked_command(args: list[str]) -> click.Command | None:
    """The (sub)command that ``args`` run, found by walking the groups along the non-option words."""
    cmd: click.Command = cli
    ctx = click.Context(cli)
    for word in (a for a in args if not a.startswith("-")):
        if not isinstance(cmd, click.Group):
            break
        try:
            sub = cmd.get_command(ctx, word)
        except Exception:  # a command module that does not import: the error itself says so
            return None
        if sub is None:
            return None
        cmd = sub
    return None if cmd is cli else cmd


def _one_line(text: str, args: list[str]) -> str:
    """An error message on one line, printable in UTF-8: the paths given on the command line that hold a
    character that is not printable (a newline) quoted (``outpaths.one_line``), white space runs as one."""
    text = one_line(text, args)
    try:
        raw = text.encode("utf-8", "surrogateescape")
    except UnicodeEncodeError:
        raw = text.encode("utf-8", "backslashreplace")
    return " ".join(raw.decode("utf-8", "backslashreplace").split())


def _usage_line(e: click.ClickException, argv: list[str]) -> str:
    """A click usage error as one line: the command, the problem and where the help is (``argv``: the
    command line, ``demokit`` first)."""
    ctx = getattr(e, "ctx", None)
    where = ctx.command_path if ctx is not None else "demokit"
    hint = f" (see '{where} --help')" if isinstance(e, click.UsageError) and ctx is not None else ""
    return f"{where}: error: {_one_line(e.format_message(), argv)}{hint}"


def _error_line(message: str) -> str:
    """``demokit: error: MESSAGE``; a message that names its command (``demokit replay: give ...``, as the
    library says it to its own callers) names it once: ``demokit replay: error: give ...``."""
    head, sep, rest = message.partition(": ")
    words = head.split()
    if sep and len(words) == 2 and words[0] == "demokit" and words[1] in COMMANDS:
        return f"{head}: error: {rest}"
    return f"demokit: error: {message}"


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    debug = "--debug" in args
    from demokit.pool import allow_fork

    allow_fork(next((a for a in args if not a.startswith("-")), "") in FORKING_COMMANDS)
    from demokit import children

    try:
        with children.stop_on_signals():  # SIGTERM as SIGINT; every child ends with this command
            rv = cli.main(args=args, prog_name="demokit", standalone_mode=False, obj={"argv": ["demokit", *args]})
    except click.exceptions.Exit as e:
        return int(e.exit_code)
    except click.ClickException as e:
        if debug:
            raise
        click.echo(_usage_line(e, ["demokit", *args]), err=True)
        return EXIT_BAD_INPUT
    except click.Abort as e:  # click's word for a KeyboardInterrupt: SIGINT, or SIGTERM (demokit.children)
        click.echo("demokit: aborted", err=True)
        return children.exit_code(e)
    except DemokitError as e:
        if debug:
            raise
        click.echo(_error_line(_one_line(flag_message(str(e), invoked_command(args)), args)), err=True)
        return e.exit_code
    except OSError as e:
        if debug:
            raise
        from demokit.atomic import settle
        from demokit.ioerrors import os_error_line

        settle(e)
        click.echo(f"demokit: error: {_one_line(os_error_line(e), args)}", err=True)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as e:  # one raised outside click's own handler
        click.echo("demokit: aborted", err=True)
        return children.exit_code(e)
    finally:
        from demokit.outguard import release_all

        release_all()  # the outputs this command locked, also when it stopped before writing them
        allow_fork(False)
    return int(rv or 0)


def run() -> None:
    """The ``demokit`` console command: ``main``, then a fast exit."""
    exit_now(main())


def exit_now(code: int) -> None:
    """Exit with ``code`` after running the atexit handlers (multiprocessing, logging, Rerun, h5py and
    ``weakref.finalize`` clean-ups) and flushing stdio, but without tearing down every module: with torch
    and ManiSkill imported, that teardown alone took 0.9 s at the end of each command."""
    import atexit
    import os

    try:
        atexit._run_exitfuncs()
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):  # a closed pipe: nothing more can be said
                pass
        os._exit(code)


if __name__ == "__main__":
    run()
