"""The repository carries its own demos (demos/maniskill), byte for byte as ManiSkill wrote them, and
nothing it tracks reads a folder beside the clone (a user's machine has only the repository)."""

from __future__ import annotations

import hashlib
import subprocess

import pytest
from fixture_files import FIXTURES, REPO

EMBEDDED_SHA256 = {
    "PickCube-v1/motionplanning/trajectory.h5": "1f08f501eab175216d3b9b46be3042a4909e0415d5f353eabadf44e4c19ba19f",
    "PickCube-v1/motionplanning/trajectory.json": "006271794bd84602013e634cfec72fab8d2dfe16be392ce5997841c93af6e266",
    "PushCube-v1/motionplanning/trajectory.h5": "0835c7e76c57df75239addcc7a74a817377554cabfc4e8e6bcca4de34f52664e",
    "PushCube-v1/motionplanning/trajectory.json": "8625a584418a8013f0f65ead1925eff64ff377cf4a7d7a34db59839e589b6fc1",
}
LIMIT = 5 * 1024 * 1024  # no Git LFS: every tracked file stays under 5 MB


@pytest.mark.parametrize("rel", sorted(EMBEDDED_SHA256))
def test_embedded_demos_are_maniskills_bytes(rel):
    path = FIXTURES / rel
    assert hashlib.sha256(path.read_bytes()).hexdigest() == EMBEDDED_SHA256[rel]
    assert path.stat().st_size < LIMIT
    assert EMBEDDED_SHA256[rel] in (REPO / "demos" / "README.md").read_text()  # the README states it


def _tracked() -> list[str]:
    p = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, text=True)
    if p.returncode != 0:
        pytest.skip("not a git checkout")
    return [f for f in p.stdout.split("\0") if f]


def test_no_tracked_file_names_the_folder_beside_the_clone():
    needles = ("../" + "shared", "DEMOKIT_" + "SHARED", "shared/" + "fixtures")  # split: this file is tracked
    offenders = []
    for rel in _tracked():
        path = REPO / rel
        if not path.is_file() or path.suffix in (".h5", ".png", ".zip", ".rrd", ".parquet", ".mp4"):
            continue
        text = path.read_bytes().decode("utf-8", errors="replace")
        offenders += [f"{rel}: {n}" for n in needles if n in text]
    assert offenders == []


def test_no_tracked_file_is_over_5_mb():
    big = [rel for rel in _tracked() if (REPO / rel).is_file() and (REPO / rel).stat().st_size >= LIMIT]
    assert big == []
