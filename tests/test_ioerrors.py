"""I/O errors as one line naming the path and the operation (demokit.ioerrors), whatever library raised them."""

from __future__ import annotations

import errno
from pathlib import Path

import pytest


def test_an_hdf5_error_names_the_final_path_and_the_free_space(tmp_path):
    from demokit.ioerrors import write_error

    out = tmp_path / "split"
    tmp = tmp_path / f".split.tmp-{123}"
    e = RuntimeError(
        "Can't decrement id ref count (file write failed: time = Sat Dec 19 00:47:26 2026\n, filename = "
        f"'{tmp}/trajectory.h5', file descriptor = 7, errno = 28, error message = 'No space left on device')"
    )
    msg = str(write_error(e, out, tmp))
    assert msg.startswith(f"writing {out}/trajectory.h5: no space left on device (") and msg.endswith(
        " MB free)"
    )


def test_a_wrapped_oserror_without_a_file_names_the_output(tmp_path):
    from demokit.ioerrors import write_error

    class DatasetError(Exception):
        pass

    try:
        try:
            raise OSError(errno.EIO, "Input/output error")
        except OSError as inner:
            raise DatasetError("could not write the shard") from inner
    except DatasetError as e:
        assert (
            str(write_error(e, tmp_path / "x", tmp_path / ".x.tmp-1"))
            == f"writing {tmp_path / 'x'}: input/output error"
        )


def test_an_error_that_is_no_io_error_is_left_alone(tmp_path):
    from demokit.ioerrors import write_error

    assert write_error(ValueError("bad shape"), tmp_path / "x") is None


def test_the_cli_names_the_path_of_any_other_oserror(tmp_path, run_cli, monkeypatch):
    """An OSError outside any output's writing (here: reading the input) is one line naming its path."""
    from demokit.formats.maniskill import read as maniskill

    def fail(_path):
        raise OSError(errno.EIO, "Input/output error", str(tmp_path / "in.json"))

    monkeypatch.setattr(maniskill, "trajectory_pair", fail)
    rc, _, err = run_cli("info", tmp_path / "in.h5")
    assert rc == 2 and err == f"demokit: error: {tmp_path / 'in.json'}: input/output error\n", err


@pytest.mark.parametrize("mode", ["file", "dir"])
def test_a_failed_write_removes_the_temporary_sibling_and_says_so(tmp_path, mode):
    from demokit.atomic import atomic_path
    from demokit.errors import BadInput

    out = tmp_path / "out"
    with pytest.raises(BadInput, match=rf"^writing {out}: no space left on device \(\d+ MB free\)$"):
        with atomic_path(out, directory=mode == "dir") as tmp:
            Path(tmp if mode == "file" else tmp / "f").write_text("x")
            raise OSError(errno.ENOSPC, "No space left on device")
    assert sorted(p.name for p in tmp_path.iterdir()) == []


SIZED = {  # the writing commands whose output's size is known before they write
    "subsample": ["subsample", "{h5}", "--sizes", "2,3", "--seeds", "0-1", "--out", "{out}"],
    "merge": ["merge", "{h5}", "{h5}", "--out", "{out}"],
    "export-zarr": ["export", "{h5}", "--format", "zarr", "--out", "{out}"],
    "export-lerobot": ["export", "{h5}", "--format", "lerobot", "--out", "{out}"],
}


@pytest.fixture(scope="module")
def small_state_file(tmp_path_factory) -> Path:
    from stand_in_data import state_obs_file

    return state_obs_file(tmp_path_factory.mktemp("space") / "in" / "trajectory.h5")


@pytest.mark.parametrize("command", list(SIZED))
def test_a_disk_too_small_is_refused_before_writing_with_the_estimate(
    command, small_state_file, tmp_path, run_cli, monkeypatch
):
    """Refused in one line naming the output and the estimate when the disk has less free than the output
    needs; written when it has 10% more than the output takes (the estimate is not far above it)."""
    import collections
    import shutil

    def args(out: Path) -> list[str]:
        return [a.format(h5=small_state_file, out=out) for a in SIZED[command]]

    rc, _, err = run_cli(*args(tmp_path / "real"))
    assert rc == 0, err
    size = sum(p.stat().st_size for p in (tmp_path / "real").rglob("*") if p.is_file())
    usage = collections.namedtuple("usage", "total used free")
    real = shutil.disk_usage
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(real(p).total, real(p).used, 1000))
    out = tmp_path / "small"
    rc, _, err = run_cli(*args(out))
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert f"{out}: needs about " in err and " MB and its disk has 0.0 MB free" in err, err
    assert not out.exists() and not list(tmp_path.glob(".small*"))
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(real(p).total, real(p).used, size * 11 // 10))
    rc, _, err = run_cli(*args(tmp_path / "fits"))
    assert rc == 0, err
