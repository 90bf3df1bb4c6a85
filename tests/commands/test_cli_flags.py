"""The library never names a command-line flag: its messages name fields in backquotes (```val```), and the
``demokit`` command shows each field that is an option of the command that was run as that option's flag."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import click
import pytest
from fixture_files import PUSH, write_subset

from demokit.cli import cli, invoked_command
from demokit.cli_util import flag_message, flagged
from demokit.errors import BadInput

ROOT = Path(__file__).resolve().parents[2] / "demokit"
CLI_MODULES = {"cli.py", "cli_util.py"}  # besides commands/: the modules that know the flags

# A flag in a library message: ``--seed``, or ``--{what}`` (the name filled in, ``{}`` here).
FLAG = re.compile(r"(?<![\w-])--(?:[a-z]|\{\})")
ERRORS = {"BadInput", "OutputExists", "OutputBusy", "Unavailable", "DemokitError"}
# Whole other commands a message suggests running (their flags are that command's, not a field of this call)
# and LeRobot's own option syntax; nothing else in a library message may name a flag.
ALLOWED = (
    "`demokit replay --obs-mode state`",
    "`demokit export --format lerobot`",
    "(demokit export --format lerobot, with one --pad-to layout for transfer)",
    "give options as --name=value",  # the extra options demokit train passes on to lerobot-train
)


def _command(*path: str) -> click.Command:
    ctx = click.Context(cli)
    cmd: click.Command = cli
    for name in path:
        assert isinstance(cmd, click.Group)
        cmd = cmd.get_command(ctx, name)
    return cmd


# --- flag_message, flagged, invoked_command ------------------------------------------------------------
def test_flag_message_shows_a_field_as_the_commands_flag():
    gen, exp = _command("generate"), _command("expert", "train")
    assert (
        flag_message("`max_episode_steps` 0: must be at least 1", gen)
        == "--max-episode-steps 0: must be at least 1"
    )
    assert flag_message("`env_id` is required", gen) == "--env is required"  # the parameter, not the flag
    assert flag_message("`freeze` needs `init_from`", exp) == "--freeze-layers needs --init-from"
    assert flag_message("pass `force` to replace it", gen) == "pass --force to replace it"


def test_flag_message_leaves_other_backquoted_text_alone():
    gen = _command("generate")
    assert flag_message("`n_envs` 0 and `val` 2", gen) == "`n_envs` 0 and `val` 2"  # not options of generate
    suggestion = "run `demokit replay --obs-mode state` first; see `lerobot_train.sh`"
    assert flag_message(suggestion, gen) == suggestion
    assert flag_message("`Out` and `out_dir`", gen) == "`Out` and `out_dir`"  # whole identifiers only
    assert flag_message("`out` x", None) == "`out` x"  # no command: the message as it is


def test_flagged_uses_the_running_command():
    assert flagged("`out` x") == "`out` x"  # outside a command
    with click.Context(_command("subsample")).scope():
        assert flagged("`out` x, `val` 2, `env_id` y") == "--out x, --val 2, `env_id` y"


def test_invoked_command_walks_the_groups():
    assert invoked_command(["--debug", "expert", "train", "--env", "X"]) is _command("expert", "train")
    assert invoked_command(["eval", "--policy", "p", "--episodes", "0"]) is _command("eval")
    assert invoked_command(["--debug"]) is None
    assert invoked_command(["no-such-command"]) is None


# --- end to end: the library says the field, the command shows the flag ---------------------------------
def test_cli_shows_a_library_field_as_its_flag(tmp_path, monkeypatch, run_cli):
    monkeypatch.chdir(tmp_path)  # no workspace around
    h5 = write_subset(PUSH, tmp_path / "push" / "trajectory.h5", [0, 1])
    rc, _, err = run_cli("subsample", h5, "--n", "1", "--val", "abc", "--out", tmp_path / "s")
    assert (rc, err) == (
        2,
        "demokit: error: --val 'abc': give a count (>= 1) or a fraction between 0 and 1\n",
    )
    rc, _, err = run_cli("subsample", h5, "--sizes", "4-0", "--out", tmp_path / "s")
    assert (rc, err) == (2, "demokit: error: --sizes '4-0': range 4-0 runs backwards\n")
    rc, _, err = run_cli("generate", "--env", "PushCube-v1", "--expert", "scripted")
    assert (rc, err) == (2, "demokit: error: --out is required outside a demokit workspace\n")
    rc, _, err = run_cli("init", tmp_path / "ws")
    assert (rc, err) == (2, "demokit init: error: name at least one --env or --source\n")
    assert not (tmp_path / "s").exists()


def test_library_messages_name_the_field(tmp_path, monkeypatch):
    from demokit.experts.generate import GenerationRequest
    from demokit.resolve.generate import generation_out
    from demokit.splits.seed_plan import parse_int_list, parse_val
    from demokit.workspace_init import init_workspace

    monkeypatch.chdir(tmp_path)
    with pytest.raises(BadInput) as e:
        parse_val("abc")
    assert str(e.value) == "`val` 'abc': give a count (>= 1) or a fraction between 0 and 1"
    with pytest.raises(BadInput) as e:
        parse_int_list("4-0", "sizes")
    assert str(e.value) == "`sizes` '4-0': range 4-0 runs backwards"
    with pytest.raises(BadInput) as e:
        generation_out(GenerationRequest("PushCube-v1", "scripted", 1), None)
    assert str(e.value) == "`out` is required outside a demokit workspace"
    with pytest.raises(BadInput) as e:
        init_workspace(tmp_path / "ws", [])
    assert str(e.value) == "demokit init: name at least one `envs` or `sources`"


def test_a_returned_stop_reason_names_fields_the_command_shows_as_flags(tmp_path):
    from demokit.experts.generation_run import MAX_ATTEMPTS, GenerationResult

    res = GenerationResult(tmp_path / "g", 3, 1, 3, False, MAX_ATTEMPTS, 1.0, 1)
    assert res.line().endswith(" - stopped at `max_attempts` 3 with fewer than `n`")
    shown = flag_message(res.line(), _command("generate"))
    assert shown.endswith(" - stopped at --max-attempts 3 with fewer than --n")


# --- the rule ------------------------------------------------------------------------------------------
def _library_modules() -> list[Path]:
    return [
        p
        for p in sorted(ROOT.rglob("*.py"))
        if p.relative_to(ROOT).parts[0] != "commands" and p.relative_to(ROOT).as_posix() not in CLI_MODULES
    ]


def _message_calls(tree: ast.AST) -> list[ast.Call]:
    """``raise X(...)`` calls, and the error types built to be raised later (``bad = BadInput(...)``)."""
    raised = [n.exc for n in ast.walk(tree) if isinstance(n, ast.Raise) and isinstance(n.exc, ast.Call)]
    built = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", None) in ERRORS]
    return list({id(c): c for c in [*raised, *built]}.values())


def _texts(call: ast.Call) -> list[tuple[int, str]]:
    """The string literals of the call's arguments; an f-string with ``{}`` for each value it fills in."""
    out, parts_of_fstrings = [], set()
    for arg in [*call.args, *(k.value for k in call.keywords)]:
        for n in ast.walk(arg):
            if isinstance(n, ast.JoinedStr):
                parts_of_fstrings.update(id(v) for v in n.values)
                parts = [v.value if isinstance(v, ast.Constant) else "{}" for v in n.values]
                out.append((n.lineno, "".join(str(p) for p in parts)))
            elif isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in parts_of_fstrings:
                out.append((n.lineno, n.value))
    return out


def _flags_in(text: str) -> bool:
    for allowed in ALLOWED:
        text = text.replace(allowed, "")
    return bool(FLAG.search(text))


def test_the_library_names_no_flags():
    found = set()
    for path in _library_modules():
        tree = ast.parse(path.read_text(), str(path))
        for call in _message_calls(tree):
            for line, text in _texts(call):
                if _flags_in(text):
                    found.add(f"{path.relative_to(ROOT.parent)}:{line}: {text!r}")
    assert not found, "library messages naming a flag (name the field in backquotes):\n" + "\n".join(
        sorted(found)
    )


def test_the_rule_sees_flags():
    code = (
        'raise BadInput(f"--episodes {n}: bad")\nbad = BadInput("pass --force")\nraise X(f"--{what} {t}")\n'
    )
    texts = sorted(t for c in _message_calls(ast.parse(code)) for _, t in _texts(c))
    assert texts == ["--episodes {}: bad", "--{} {}", "pass --force"] and all(map(_flags_in, texts))
    assert not _flags_in("run `demokit replay --obs-mode state` first") and _flags_in("use `--pad-to X`")
    assert not _flags_in("`max_episode_steps` 0: must be at least 1; a--b")
