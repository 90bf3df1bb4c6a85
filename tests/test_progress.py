"""demokit.progress: plain progress lines in logs (DEMOKIT_PROGRESS set, stderr not a terminal), else silent."""

from __future__ import annotations

from demokit.progress import bar, progress


def test_progress_lines_in_a_log(monkeypatch, capsys):
    monkeypatch.setenv("DEMOKIT_PROGRESS", "1")
    done = []
    for i in progress(range(25), total=25, desc="generate", postfix=lambda: f"ok {len(done)}/25"):
        done.append(i)
    lines = capsys.readouterr().err.splitlines()
    assert lines[0].startswith("generate: 1/25 ep (4%) in ") and lines[0].endswith("ok 1/25")
    assert lines[-1].startswith("generate: 25/25 ep (100%)") and lines[-1].endswith("ok 25/25")
    assert len(lines) == 11  # the first item, each further tenth (3, 5, 8, ... 25)
    with bar(2000, "train", "steps") as b:
        for _ in range(8):
            b.update(250)
    assert capsys.readouterr().err.splitlines()[-1].startswith("train: 2000/2000 steps (100%)")


def test_progress_is_silent_without_a_terminal_or_the_variable(monkeypatch, capsys):
    monkeypatch.delenv("DEMOKIT_PROGRESS", raising=False)
    assert list(progress(range(5), total=5, desc="x")) == [0, 1, 2, 3, 4]
    with bar(10, "train", "steps") as b:
        b.update(10)
    assert capsys.readouterr().err == ""


def test_progress_with_a_postfix_on_a_terminal(monkeypatch, capsys):
    """On a terminal the bar is tqdm's: the postfix reaches it (both bar kinds share ``disable``)."""
    import sys

    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    seen = list(progress(range(3), total=3, desc="generate", postfix=lambda: "ok 3/3"))
    assert seen == [0, 1, 2]
    assert "ok 3/3" in capsys.readouterr().err
