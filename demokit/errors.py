"""The error types every command shares, with their exit codes (CLI conventions).

A library message names an input by its field, in backquotes (```max_episode_steps` 0: must be at least 1``),
never by a command-line flag: the library has no flags. The ``demokit`` command shows each such field as the
flag of the command that was run (``--max-episode-steps 0: must be at least 1``); see ``cli_util.flag_message``.
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_FINDINGS = 1
EXIT_BAD_INPUT = 2


class DemokitError(Exception):
    """A problem the user can fix; printed as one line on stderr, exit 2, no traceback."""

    exit_code = EXIT_BAD_INPUT


class BadInput(DemokitError):
    """An input file, flag or value that demokit cannot use."""


class OutputExists(DemokitError):
    """The output already exists and --force was not given."""


class Unavailable(DemokitError):
    """Something this machine lacks (a GPU, a renderer, a download) is needed."""
