"""The shape of a study config, checked once before any of it is read: an unknown table or key, or a value
of the wrong kind or range, is one line naming the file, the table and the key, exit 2; every committed
study config passes."""

from __future__ import annotations

import pytest
from fixture_files import REPO

from demokit.errors import BadInput
from demokit.study.config import load_study

GRID = '[datasets]\ntemplate = "x/{task}/n{size}"\n[grid]\ntargets = ["PushCube-v1"]\ntarget_sizes = [3]\n'


def _load(tmp_path, study: str, rest: str = GRID):
    path = tmp_path / "study.toml"
    path.write_text(f"[study]\n{study}\n{rest}")
    return load_study(path)


@pytest.mark.parametrize(
    ("study", "message"),
    [
        ("eval_episode = 10", r"\[study\] eval_episode: unknown key \(known: name, preset"),  # a typo
        ('seeds = "01"', r"\[study\] seeds = '01': expected a list of distinct seeds$"),
        ("seeds = [0, 0]", r"seeds = \[0, 0\]: expected a list of distinct seeds$"),
        ("seeds = []", r"seeds = \[\]: expected a list of distinct seeds$"),
        ('steps = "x"', r"\[study\] steps = 'x': expected a whole number of at least 1$"),
        ("eval_episodes = -1", r"eval_episodes = -1: expected a whole number of at least 1$"),
        ("jobs = 0", r"jobs = 0: expected a whole number of at least 1$"),
        ("test_seed = -5", r"test_seed = -5: expected a seed"),
        ("success_threshold = 80", r"success_threshold = 80: expected a number from 0 to 1$"),
        ("eval_step0 = 1", r"eval_step0 = 1: expected true or false$"),
        ('preset = "huge"', r"\[study\] preset = 'huge': choose one of cpu, paper, small$"),
        ('device = "tpu"', r"\[study\] device = 'tpu': choose one of cpu, cuda$"),
        ("val_episodes = true", r"val_episodes = True: expected a whole number of at least 0$"),
    ],
)
def test_a_wrong_study_key_is_one_line_naming_file_table_and_key(tmp_path, study, message):
    with pytest.raises(BadInput, match=message) as e:
        _load(tmp_path, study)
    assert str(e.value).startswith(f"{tmp_path / 'study.toml'}: ") and "\n" not in str(e.value)


@pytest.mark.parametrize(
    ("rest", "message"),
    [
        (GRID + "[extra]\n", r"\[extra\]: unknown table \(known: study, datasets, grid, chains\)$"),
        (
            GRID.replace("[3]", "[3, 0]"),
            r"\[grid\] target_sizes = \[3, 0\]: expected a list of whole numbers",
        ),
        (
            GRID.replace('["PushCube-v1"]', '"PushCube-v1"'),
            r"\[grid\] targets = 'PushCube-v1': expected a list",
        ),
        (GRID + 'source_sizes = [25, "half"]\n', r"source_sizes = \[25, 'half'\]: expected .* or 'target'$"),
        (GRID.replace("template", "templates"), r"\[datasets\] templates: unknown key"),
        (GRID + "[[chains]]\ntasks = ['A', 'B']\nsize = [1, 2]\n", r"\[\[chains\]\] #1 size: unknown key"),
    ],
)
def test_a_wrong_table_is_one_line_naming_it(tmp_path, rest, message):
    with pytest.raises(BadInput, match=message):
        _load(tmp_path, "steps = 4", rest)


def test_the_cli_refuses_it_with_exit_2(run_cli, tmp_path):
    (tmp_path / "study.toml").write_text("[study]\neval_episode = 10\n" + GRID)
    rc, _, err = run_cli("study", "--config", tmp_path / "study.toml", "--dry-run")
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "eval_episode: unknown key" in err


@pytest.mark.parametrize("name", sorted(p.name for p in (REPO / "studies").glob("*.toml")))
def test_every_committed_study_config_passes(name):
    assert load_study(REPO / "studies" / name).conditions


def test_any_key_of_a_real_config_given_any_wrong_kind_is_refused_or_loaded_never_a_traceback(tmp_path):
    """Every key of studies/transfer_v2.toml, in turn, set to values of other kinds: load_study either
    loads it or refuses it in one line naming the file and the key, never another exception."""
    import tomllib

    import tomli_w

    raw = tomllib.loads((REPO / "studies" / "transfer_v2.toml").read_text())
    raw["datasets"]["root"] = str(REPO / "studies" / "data")
    refused = 0
    for table, keys in raw.items():
        for key in keys:
            for wrong in ("x", -1, 0, 1.5, True, [], ["x"], {"a": 1}):
                bad = {t: dict(v) for t, v in raw.items()}
                bad[table][key] = wrong
                path = tmp_path / "study.toml"
                path.write_text(tomli_w.dumps(bad))
                try:
                    load_study(path)
                except BadInput as e:
                    refused += 1
                    assert str(e).startswith(f"{path}: ") and "\n" not in str(e) and key in str(e), str(e)
    assert refused >= 197  # a name may be any string, 0 is a seed, a missing dataset is refused later ...
