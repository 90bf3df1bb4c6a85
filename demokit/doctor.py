"""``demokit doctor``: what this machine can run, and why not where it cannot."""

from __future__ import annotations

import shutil
import subprocess
import sys
from typing import Any

from demokit import children
from demokit.manifest import stack_versions

_PROBE_RENDER = "import sapien.render as r; print(r.get_device_summary())"


def _render_device() -> tuple[str, str]:
    try:
        out = children.run([sys.executable, "-c", _PROBE_RENDER], timeout=60)
    except subprocess.TimeoutExpired:
        return "none", "probing SAPIEN's Vulkan devices timed out"
    text = out.stdout + out.stderr
    if out.returncode != 0 or "Supported: 1" not in text:
        return "none", "no Vulkan device: run scripts/setup.sh (Vulkan loader, Mesa >= 24.3 lavapipe)"
    if "llvmpipe" in text or "lavapipe" in text:
        return "lavapipe (CPU)", "state observations and slow CPU rendering work; camera obs are slow"
    return "GPU", text.splitlines()[0].strip()


def diagnose() -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    v = stack_versions()

    def add(name: str, value: str, ok: bool, note: str = "") -> None:
        rows.append({"check": name, "value": value, "ok": ok, "note": note})

    add(
        "python",
        v["python"],
        v["python"].startswith("3.11"),
        "" if v["python"].startswith("3.11") else "demokit pins Python 3.11",
    )
    for pkg in ("torch", "mani-skill", "sapien", "lerobot", "rerun-sdk", "zarr", "stable-baselines3"):
        add(
            pkg,
            v[pkg],
            v[pkg] != "not installed",
            "run scripts/setup.sh" if v[pkg] == "not installed" else "",
        )
    device, note = _render_device()
    add("SAPIEN render device", device, device != "none", note)
    try:
        import torch

        cuda = torch.cuda.is_available()
        add(
            "CUDA",
            torch.cuda.get_device_name(0) if cuda else "none",
            True,
            ""
            if cuda
            else "no GPU: GPU simulation (physx_cuda) and --device cuda are unavailable; CPU works",
        )
    except ImportError:
        add("CUDA", "unknown", False, "torch is not installed")
    ff = shutil.which("ffmpeg")
    libs = _ffmpeg_libs()
    add(
        "FFmpeg",
        ff or "none",
        bool(libs),
        "" if libs else "no FFmpeg shared libraries: video decoding needs video_backend='pyav'",
    )
    return rows


def _ffmpeg_libs() -> bool:
    try:
        out = children.run(["ldconfig", "-p"], timeout=10).stdout
    except (OSError, subprocess.TimeoutExpired):
        return False
    return "libavcodec.so" in out
