"""The output guard (demokit.outguard, demokit.atomic, demokit.rename) for every writing command: a second
writer is refused, an output never is, contains or lies inside an input, a non-UTF-8 or unwritable --out is
refused before any work, stale temporary siblings are cleaned up, and the final rename never replaces."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fixture_files import PUSH, REPO, write_subset

from demokit.atomic import atomic_dir, atomic_file, check_writable
from demokit.errors import OutputExists
from demokit.outguard import release_all
from demokit.rename import rename_noreplace

ENV = "PushCube-v1"
STUDY = """[study]
name = "g"
steps = 2
source_steps = 2
seeds = [0]
[datasets]
template = "ds/{task}/n{size}-seed{seed}"
[grid]
targets = ["PushCube-v1"]
target_sizes = [2]
modes = ["scratch"]
"""


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> dict[str, Path]:
    """Small inputs: two 2-episode ManiSkill files, their merge, a stand-in policy/checkpoint folder, a study."""
    from demokit.splits.merge import merge

    root = tmp_path_factory.mktemp("guard")
    a = write_subset(PUSH, root / "a" / "trajectory.h5", [0, 1])
    b = write_subset(PUSH, root / "b" / "trajectory.h5", [2, 3])
    s = write_subset(PUSH, root / "splits" / "n2-seed0" / "trajectory.h5", [0, 1])
    merged = merge([a, b], root / "merged").out
    policy = root / "policy"
    policy.mkdir()
    (policy / "model.safetensors").write_bytes(b"not a model")
    ds = root / "ds" / ENV / "n2-seed0"
    (ds / "meta").mkdir(parents=True)
    (ds / "meta" / "info.json").write_text("{}\n")
    (root / "study.toml").write_text(STUDY)
    release_all()
    return {
        "A": a,
        "B": b,
        "S": s,
        "M": merged,
        "P": policy,
        "DS": ds,
        "C": root / "study.toml",
        "root": root,
    }


def digest(root: Path) -> str:
    """One hash of every file under ``root`` (names and bytes)."""
    h = hashlib.sha256()
    for p in sorted(q for q in root.rglob("*") if q.is_file()):
        h.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes())
    return h.hexdigest()


def one_clean_line(rc: int, err: str) -> None:
    assert rc == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err


# name -> argv with the output inside, equal to or containing an input (always with --force)
INSIDE = {
    "merge": ["merge", "{A}", "{B}", "--out", "{A.parent}", "--force"],
    "replay": ["replay", "{A}", "-c", "pd_ee_delta_pos", "--out", "{A.parent}", "--force"],
    "export-zarr": ["export", "{A}", "--format", "zarr", "--out", "{A.parent}", "--force"],
    "export-lerobot": ["export", "{M}/trajectory.h5", "--format", "lerobot", "--out", "{M}", "--force"],
    "train": ["train", "--dataset", "{DS}", "--out", "{DS}/run", "--force"],
    "card": ["card", "{M}", "--out", "{M}/manifest.json", "--force"],
    "audit": ["audit", "{A}", "--out", "{A.parent}/trajectory.json", "--force"],
    "subsample": ["subsample", "{S}", "--n", "2", "--seed", "0", "--out", "{S.parent.parent}", "--force"],
    # an output root (one folder per subset) that holds the input: it wrote n2-seed0/ beside it
    "subsample-root": ["subsample", "{A}", "--n", "2", "--seed", "0", "--out", "{A.parent}"],
    "generate": ["generate", "--env", ENV, "--expert", "ppo:{P}", "--n", "2", "--out", "{P}/gen", "--force"],
    "viz": ["viz", "{A}", "--out", "{link}", "--force"],
    "eval-record": ["eval", "--policy", "{P}", "--env", ENV, "--record", "{P}/rec", "--force"],
    "eval-rrd": ["eval", "--policy", "{P}", "--env", ENV, "--rrd", "{P}/x.rrd", "--force"],
    "eval-out": ["eval", "--policy", "{P}", "--env", ENV, "--out", "{P}/report.json", "--force"],
    "study": ["study", "--config", "{C}", "--out", "{DS}", "--force"],
    "expert-train": ["expert", "train", "--env", ENV, "--init-from", "{P}", "--out", "{P}/x", "--force"],
}


def _fill(argv: list[str], values: dict[str, Path]) -> list[str]:
    return [a.format(**values) for a in argv]


@pytest.mark.parametrize("name", sorted(INSIDE))
def test_out_inside_input_is_refused(name, data, run_cli, tmp_path):
    link = tmp_path / "link.rrd"
    link.symlink_to(data["A"])  # the recording would be written over the input through a symlink
    before = digest(data["root"])
    rc, _, err = run_cli(*_fill(INSIDE[name], {**data, "link": link}))
    one_clean_line(rc, err)
    assert "input" in err and "another process" not in err
    assert digest(data["root"]) == before


# name -> (argv writing {O}, the output path a second process holds)
BUSY = {
    "merge": (["merge", "{A}", "{B}", "--out", "{O}"], "{O}"),
    "replay": (["replay", "{A}", "-c", "pd_ee_delta_pos", "--out", "{O}"], "{O}"),
    "export": (["export", "{A}", "--format", "zarr", "--out", "{O}"], "{O}"),
    "train": (["train", "--dataset", "{DS}", "--out", "{O}"], "{O}"),
    "card": (["card", "{M}", "--out", "{O}.md"], "{O}.md"),
    "audit": (["audit", "{A}", "--out", "{O}.json"], "{O}.json"),
    "subsample": (["subsample", "{A}", "--n", "2", "--seed", "0", "--out", "{O}"], "{O}/n2-seed0"),
    "generate": (["generate", "--env", ENV, "--expert", "scripted", "--n", "2", "--out", "{O}"], "{O}"),
    "viz": (["viz", "{A}", "--out", "{O}.rrd"], "{O}.rrd"),
    "eval": (["eval", "--policy", "{P}", "--env", ENV, "--record", "{O}"], "{O}"),
    "study": (["study", "--config", "{C}", "--out", "{O}"], "{O}"),
    "expert-train": (["expert", "train", "--env", ENV, "--out", "{O}"], "{O}"),
    "layout": (["layout", ENV, "--out", "{O}.json"], "{O}.json"),
}

_HOLD = (
    "import sys; from demokit.outguard import claim_output; claim_output(sys.argv[1]); "
    "print('held', flush=True); sys.stdin.read()"
)


def _python_env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}


@pytest.fixture
def holder():
    """Start a second process that holds demokit's lock on a path (as a running writer does)."""
    procs = []

    def hold(path: Path) -> None:
        p = subprocess.Popen(
            [sys.executable, "-c", _HOLD, str(path)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=_python_env(),
            text=True,
        )
        procs.append(p)
        assert p.stdout.readline().strip() == "held"

    yield hold
    for p in procs:
        p.communicate("")


@pytest.mark.parametrize("name", sorted(BUSY))
def test_second_writer_is_refused(name, data, run_cli, tmp_path, holder):
    argv, held = BUSY[name]
    values = {**data, "O": tmp_path / "out"}
    holder(Path(held.format(**values)))
    before = digest(data["root"])
    rc, _, err = run_cli(*_fill(argv, values))
    one_clean_line(rc, err)
    assert "another process is writing" in err
    assert not Path(held.format(**values)).exists() and digest(data["root"]) == before


def _demokit(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "demokit", *map(str, args)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=_python_env(),
        text=True,
    )


def _race(argv: list[str]) -> None:
    """Two processes writing one output at once: one writes it, the other exits 2 with one line."""
    procs = [_demokit(*argv), _demokit(*argv)]
    results = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
    codes = sorted(rc for rc, _ in results)
    assert codes == [0, 2], results
    err = next(e for rc, e in results if rc == 2)
    one_clean_line(2, err.splitlines()[-1] + "\n")
    assert "another process is writing" in err or "already exists" in err or "during this run" in err


def test_two_merges_race(data, tmp_path):
    out = tmp_path / "o"
    _race(["merge", data["A"], data["B"], "--out", out])
    assert (out / "manifest.json").is_file()
    assert [p.name for p in tmp_path.iterdir()] == ["o"]  # no lock file, no temporary sibling


@pytest.mark.parametrize("fmt", ["zarr", "lerobot"])
def test_two_exports_race(fmt, tmp_path_factory, tmp_path):
    from exports_helpers import state_replay

    src = state_replay(tmp_path_factory, ENV)
    out = tmp_path / "o"
    _race(["export", src, "--format", fmt, "--out", out])
    assert (out / "manifest.json").is_file() and (out / "README.md").is_file()
    assert [p.name for p in tmp_path.iterdir()] == ["o"]


def test_output_created_during_the_run_is_kept(tmp_path):
    out = tmp_path / "o"
    check_writable(out, False)
    with pytest.raises(OutputExists, match="created it during this run"):
        with atomic_dir(out) as tmp:
            (tmp / "mine").write_text("mine")
            out.mkdir()
            (out / "theirs").write_text("theirs")
    assert [p.name for p in out.iterdir()] == ["theirs"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


def test_force_replaces_only_what_was_there(tmp_path):
    out = tmp_path / "o.json"
    out.write_text("old")
    check_writable(out, True)
    with pytest.raises(OutputExists, match="changed it during this run"):
        with atomic_file(out, force=True) as tmp:
            tmp.write_text("mine")
            os.replace(tmp_path / _write(tmp_path / "x", "theirs"), out)
    assert out.read_text() == "theirs"
    with atomic_file(out, force=True) as tmp:  # unchanged since the start: replaced
        tmp.write_text("mine")
    assert out.read_text() == "mine" and sorted(p.name for p in tmp_path.iterdir()) == ["o.json"]


def _write(p: Path, text: str) -> str:
    p.write_text(text)
    return p.name


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_stale_siblings_are_cleaned(data, run_cli, tmp_path):
    dead, alive = _dead_pid(), os.getppid()
    stale = tmp_path / f".o.tmp-{dead}"
    stale.mkdir()
    (stale / "half").write_text("x")
    live = tmp_path / f".o.tmp-{alive}"
    live.mkdir()
    other = tmp_path / f".other.tmp-{dead}"
    other.mkdir()
    rc, _, err = run_cli("merge", data["A"], data["B"], "--out", tmp_path / "o")
    assert rc == 0, err
    assert not stale.exists() and live.exists() and other.exists()  # only its own, only the dead's


def test_killed_swap_puts_the_old_output_back(tmp_path):
    old = tmp_path / f".o.json.old-{_dead_pid()}"
    old.write_text("previous")
    with pytest.raises(OutputExists):
        check_writable(tmp_path / "o.json", False)
    assert (tmp_path / "o.json").read_text() == "previous" and not old.exists()


def test_generate_scratch_lives_in_its_sibling():
    import inspect

    from demokit.experts import generate

    src = inspect.getsource(generate.generate_demos)
    assert "mkdtemp" not in src and "/ SCRATCH_DIR" in src  # a killed run leaves nothing in /tmp


@pytest.mark.parametrize(
    "argv",
    [
        ["merge", "{A}", "{B}", "--out", "{bad}"],
        ["export", "{A}", "--format", "zarr", "--out", "{bad}"],
        ["viz", "{A}", "--out", "{bad}.rrd"],
    ],
    ids=["merge", "export", "viz"],
)
def test_non_utf8_out(argv, data, run_cli, tmp_path):
    bad = os.fsdecode(bytes(tmp_path) + b"/o\xff")
    rc, _, err = run_cli(*_fill(argv, {**data, "bad": bad}))
    one_clean_line(rc, err)
    assert "UTF-8" in err and list(tmp_path.iterdir()) == []


def test_viz_into_a_read_only_folder(data, run_cli, tmp_path):
    folder = Path("/sys")  # read-only even for root
    if os.geteuid() != 0:
        folder = tmp_path / "ro"
        folder.mkdir()
        folder.chmod(0o555)
    rc, _, err = run_cli("viz", data["A"], "--out", folder / "x.rrd")
    one_clean_line(rc, err)
    assert "cannot write" in err and not (folder / "x.rrd").exists()


@pytest.mark.parametrize("native", [True, False], ids=["renameat2", "fallback"])
def test_rename_noreplace(native, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.write_text("a")
    b.write_text("b")
    with pytest.raises(FileExistsError):
        rename_noreplace(a, b, native=native)
    assert a.read_text() == "a" and b.read_text() == "b"
    d, e, f = tmp_path / "d", tmp_path / "e", tmp_path / "f"
    d.mkdir()
    e.mkdir()
    with pytest.raises(FileExistsError):
        rename_noreplace(d, e, native=native)  # not even over an empty folder
    with pytest.raises(FileExistsError):
        rename_noreplace(d, b, native=native)
    assert d.is_dir() and e.is_dir() and b.read_text() == "b"
    rename_noreplace(a, f, native=native)
    assert f.read_text() == "a" and not a.exists()
    rename_noreplace(d, tmp_path / "g", native=native)
    assert (tmp_path / "g").is_dir() and not d.exists()


def test_lock_file_is_removed_and_reusable(tmp_path):
    out = tmp_path / "o"
    for _ in range(2):
        with atomic_dir(out, force=True) as tmp:
            (tmp / "x").write_text("x")
        assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]
    t0 = time.perf_counter()
    check_writable(out, True)
    release_all()
    assert time.perf_counter() - t0 < 1.0


def test_a_failed_library_call_releases_its_claim(data, tmp_path):
    from demokit.errors import BadInput
    from demokit.export.run import export_dataset
    from demokit.outguard import held

    with pytest.raises(BadInput, match="no observations"):  # refused after the output was claimed
        export_dataset([data["A"]], "zarr", tmp_path / "o")
    assert held(tmp_path / "o") is None and list(tmp_path.iterdir()) == []


def test_a_sibling_whose_writer_is_still_finishing_is_removed_without_an_error(tmp_path, monkeypatch):
    """zarr's event loop can still write a ``.partial`` file after a failed write: the first removal then
    meets a file that vanished and a folder that comes back; the sibling must still go, with no error."""
    import shutil

    from demokit import outguard

    tmp = tmp_path / ".out.tmp-1"
    tmp.mkdir()
    (tmp / ".zattrs").write_text("{}")
    real, calls = shutil.rmtree, []

    def rmtree_beside_a_late_writer(path, *args, **kwargs):
        calls.append(path)
        real(path)
        if len(calls) == 1:  # the late writer makes the folder again, and its file vanishes mid-removal
            Path(path).mkdir()
            (Path(path) / ".zattrs.1.partial").write_text("{}")
            raise FileNotFoundError(2, "No such file or directory", ".zattrs.0.partial")

    monkeypatch.setattr(outguard.shutil, "rmtree", rmtree_beside_a_late_writer)
    outguard.remove_path(tmp)
    assert not tmp.exists() and len(calls) == 2
