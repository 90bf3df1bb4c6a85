"""Assemble BENCHMARKS.md from the per-area results that each bench script writes to bench/results/*.md."""

from __future__ import annotations

import platform
import subprocess
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ORDER = [
    "summary", "main_job", "scripted", "cpu_preset", "cpu_preset_sweep", "eval_speed", "eval_precision", "train_speed", "generate", "ppo", "replay", "subsample", "export",
    "export_camera", "viz", "train_eval",
]


def machine() -> str:
    cpu = next(
        (
            ln.split(":", 1)[1].strip()
            for ln in Path("/proc/cpuinfo").read_text().splitlines()
            if ln.startswith("model name")
        ),
        platform.processor(),
    )
    cores = subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip()
    mem = next(
        ln.split()[1] for ln in Path("/proc/meminfo").read_text().splitlines() if ln.startswith("MemTotal")
    )
    return f"{cpu}, {cores} cores, {int(mem) // 1024 // 1024} GiB RAM, no GPU, Python {platform.python_version()}"


def demote(md: str) -> str:
    """Shift a result file's headings so its top heading is a section (##) of this page."""
    lines, fence, levels = md.splitlines(), False, []
    for line in lines:
        fence = fence ^ line.startswith("```")
        if line.startswith("#") and not fence:
            levels.append(len(line) - len(line.lstrip("#")))
    shift = 2 - min(levels) if levels else 0
    out, fence = [], False
    for line in lines:
        fence = fence ^ line.startswith("```")
        out.append("#" * shift + line if shift > 0 and line.startswith("#") and not fence else line)
    return "\n".join(out)


def main() -> None:
    results = ROOT / "bench" / "results"
    files = sorted(
        results.glob("*.md"), key=lambda p: (ORDER.index(p.stem) if p.stem in ORDER else 99, p.stem)
    )
    versions = ", ".join(
        f"{n} {metadata.version(n)}"
        for n in ("mani-skill", "sapien", "lerobot", "torch", "zarr", "rerun-sdk", "h5py")
    )
    parts = [
        "# Benchmarks\n",
        "Ratios are measured side by side in one run of each script (these machines are noisy: a ratio from one "
        "run beats absolute times from two). Re-run any of them with `.venv/bin/python bench/<script>.py`; "
        "`.venv/bin/python bench/collect.py` rebuilds this page from `bench/results/`.\n",
        f"- Machine: {machine()}\n- Versions: {versions}\n",
    ]
    parts += [demote(f.read_text().strip()) + "\n" for f in files]
    (ROOT / "BENCHMARKS.md").write_text("\n".join(parts))
    print(f"wrote BENCHMARKS.md from {len(files)} result files")


if __name__ == "__main__":
    main()
