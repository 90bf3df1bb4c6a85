"""Remembered facts about unchanged files (demokit.filecache): SHA-256 and .json/.h5 agreement."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time

import pytest
from fixture_files import PICK, write_subset

from demokit import filecache
from demokit.formats.maniskill.read import ManiSkillSource
from demokit.formats.maniskill.validate import agreement_problems
from demokit.hashing import sha256_file


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A private cache, with the clock moved past the racy window of files written just now."""
    monkeypatch.setenv("DEMOKIT_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("DEMOKIT_FILE_CACHE", "1")
    real = time.time
    monkeypatch.setattr(filecache.time, "time", lambda: real() + 60)
    return tmp_path / "cache" / "facts"


def _sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_hash_is_remembered_and_forgotten_on_change(tmp_path, cache):
    f = tmp_path / "a.bin"
    f.write_bytes(b"x" * 1000)
    assert sha256_file(f) == _sha(f)
    assert len(list(cache.rglob("*.json"))) == 1
    assert filecache.lookup("sha256", [f]) == _sha(f)
    f.write_bytes(b"y" * 999)  # another size
    assert sha256_file(f) == _sha(f)
    st = os.stat(f)
    f.write_bytes(b"z" * 999)  # same size; a later modification time
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert sha256_file(f) == _sha(f)


def test_a_wrong_remembered_value_is_used_only_for_the_same_identity(tmp_path, cache):
    """The cache is trusted for the identity it was stored under, and only that one."""
    f = tmp_path / "a.bin"
    f.write_bytes(b"abc")
    ids = filecache.identities([f])
    filecache.remember("sha256", [f], "planted", ids)
    assert sha256_file(f) == "planted"
    g = tmp_path / "b.bin"
    shutil.copy(f, g)  # same bytes, another file: computed, not looked up
    assert sha256_file(g) == _sha(g)


def test_recently_changed_files_are_not_remembered(tmp_path, monkeypatch):
    monkeypatch.setenv("DEMOKIT_CACHE", str(tmp_path / "cache"))
    f = tmp_path / "fresh.bin"
    f.write_bytes(b"new")
    assert sha256_file(f) == _sha(f)
    assert filecache.identities([f]) is None
    assert not (tmp_path / "cache").exists()


def test_cache_can_be_turned_off(tmp_path, cache, monkeypatch):
    monkeypatch.setenv("DEMOKIT_FILE_CACHE", "0")
    f = tmp_path / "a.bin"
    f.write_bytes(b"abc")
    sha256_file(f)
    assert not cache.exists()


def test_agreement_is_remembered_until_the_json_changes(tmp_path, cache):
    h5 = tmp_path / "t.h5"
    shutil.copy(PICK, h5)
    shutil.copy(PICK.with_suffix(".json"), h5.with_suffix(".json"))
    with ManiSkillSource(h5) as src:
        assert agreement_problems(src) == []
    assert filecache.lookup("agreement-problems", [h5, h5.with_suffix(".json")]) == []
    meta = json.loads(h5.with_suffix(".json").read_text())
    meta["episodes"][1]["elapsed_steps"] += 5
    js = h5.with_suffix(".json")
    st = os.stat(js)
    js.write_text(json.dumps(meta))  # an edit a second later (the racy window is what covers same-tick edits)
    os.utime(js, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    with ManiSkillSource(h5) as src:
        probs = agreement_problems(src)
    assert probs and "the .json says" in probs[0].line()


def test_structure_is_remembered_until_the_h5_changes(tmp_path, cache):
    import h5py

    from demokit.formats.maniskill.validate import structural_problems

    h5 = write_subset(PICK, tmp_path / "t.h5", [0, 1, 2])
    with ManiSkillSource(h5) as src:
        assert structural_problems(src, check_env=False) == []
    assert filecache.lookup("schema-headers", [h5, h5.with_suffix(".json")]) == []
    st = os.stat(h5)
    with h5py.File(h5, "a") as f:
        del f["traj_1/actions"]
    os.utime(h5, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    with ManiSkillSource(h5) as src:
        probs = structural_problems(src, check_env=False)
    assert [p.line() for p in probs] == [f"{h5}: episode 1: no 'actions' dataset"]


@pytest.mark.parametrize("size", [0, 1, 2**18 + 7])
def test_sha256_of_empty_small_and_multi_chunk_files(tmp_path, monkeypatch, size):
    monkeypatch.setenv("DEMOKIT_FILE_CACHE", "0")
    f = tmp_path / "blob"
    f.write_bytes(os.urandom(size))
    assert sha256_file(f) == _sha(f)
