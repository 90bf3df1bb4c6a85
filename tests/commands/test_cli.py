import importlib

import pytest

from demokit.cli import COMMANDS


@pytest.mark.parametrize("name", list(COMMANDS))
def test_every_command_imports_and_has_help(name, run_cli):
    module = importlib.import_module(COMMANDS[name][0])
    assert module.command.name == name
    rc, out, _ = run_cli(name, "--help")
    assert rc == 0 and "Usage" in out


def test_unknown_command_is_a_usage_error(run_cli):
    rc, _, err = run_cli("frobnicate")
    assert rc == 2 and "No such command" in err


def test_doctor_reports_render_device(run_cli):
    import json

    rc, out, _ = run_cli("doctor", "--json")
    rows = {r["check"]: r for r in json.loads(out)}
    assert rc == 0 and rows["SAPIEN render device"]["ok"], rows
