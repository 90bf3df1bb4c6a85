"""demokit.toml's [defaults]: typed once at load, wrong values refused naming the file and key, and the
file `demokit init` writes unchanged by the typing."""

from __future__ import annotations

import pytest

from demokit.errors import BadInput
from demokit.workspace import WorkspaceDefaults, load_workspace

WRITTEN = """[defaults]
control_mode = "pd_ee_delta_pos"
obs_mode = "state"
align = "fields"
sizes = [
    25,
    50,
    100,
]
split_seeds = [
    0,
    1,
    2,
    3,
    4,
]
formats = [
    "lerobot",
    "zarr",
]
workers = 2
executor = "local"
"""


def _workspace(tmp_path, defaults: str):
    (tmp_path / "demokit.toml").write_text(f'[tasks]\nenvs = ["PushCube-v1"]\n[defaults]\n{defaults}')
    return load_workspace(tmp_path)


def test_defaults_are_typed_and_given_values_win(tmp_path):
    d = _workspace(tmp_path, "sizes = [10, 20]\nworkers = 1\n[defaults.pipeline]\nn_demos = 7\n").defaults
    assert d.sizes == (10, 20) and d.workers == 1 and d.pipeline == {"n_demos": 7}
    assert d.split_seeds == (0, 1, 2, 3, 4) and d.control_mode == "pd_ee_delta_pos"
    assert WorkspaceDefaults.parse(d.to_dict(), tmp_path) == d


@pytest.mark.parametrize(
    "line, message",
    [
        ('sizes = "25,50"', r"\[defaults\] sizes = '25,50': expected a list of whole numbers"),
        ("sizes = [25, true]", r"\[defaults\] sizes = \[25, True\]: expected a list of whole numbers"),
        ('workers = "2"', r"\[defaults\] workers = '2': expected a whole number"),
        ("control_mode = 3", r"\[defaults\] control_mode = 3: expected a string"),
        ("pipeline = 3", r"\[defaults\] pipeline: expected a table"),
        ("worker = 2", r"\[defaults\] worker: unknown \(known: control_mode, obs_mode, align"),
    ],
)
def test_a_wrong_default_is_refused_naming_the_file_and_key(tmp_path, line, message):
    with pytest.raises(BadInput, match=message) as e:
        _workspace(tmp_path, line + "\n")
    assert str(e.value).startswith(str(tmp_path / "demokit.toml"))


def test_init_writes_every_default(tmp_path, run_cli):
    rc, _, err = run_cli("init", tmp_path / "ws", "--env", "PushCube-v1")
    assert rc == 0, err
    text = (tmp_path / "ws" / "demokit.toml").read_text()
    assert WRITTEN in text
    assert load_workspace(tmp_path / "ws").defaults == WorkspaceDefaults()


@pytest.mark.parametrize(
    ("toml", "message"),
    [
        ('[tasks]\nenvs = "PushCube-v1"\n', r"\[tasks\] envs = 'PushCube-v1': expected a list of strings$"),
        ('[tasks]\nenv = ["PushCube-v1"]\n', r"\[tasks\] env: unknown key \(known: envs\)$"),
        (
            '[tasks]\nenvs = ["PushCube-v1"]\n[sources]\nPushCube-v1 = "a.h5"\n',
            r"\[sources\] PushCube-v1 = 'a.h5'",
        ),
        (
            '[tasks]\nenvs = ["PushCube-v1"]\n[layout]\npad_to = "PushCube-v1"\n',
            r"\[layout\] pad_to = 'PushCube-v1'",
        ),
        (
            '[tasks]\nenvs = ["PushCube-v1"]\n[notes]\nx = 1\n',
            r"\[notes\]: unknown table \(known: workspace, tasks",
        ),
    ],
)
def test_a_wrong_workspace_table_is_refused_naming_the_file_and_key(tmp_path, toml, message):
    """Not a list of characters for a string of tasks, not a silently ignored table: one line (exit 2)."""
    (tmp_path / "demokit.toml").write_text(toml)
    with pytest.raises(BadInput, match=message) as e:
        load_workspace(tmp_path)
    assert str(e.value).startswith(f"{tmp_path / 'demokit.toml'}: ")
