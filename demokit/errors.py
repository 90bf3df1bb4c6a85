"""The error types every command shares, with their exit codes (CLI conventions)."""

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
