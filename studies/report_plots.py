"""The v2 studies' learning curves from report.py's numbers: one row of panels per target size,
success_once and success_at_end side by side, a thin line per seed and the mean over seeds (thick) with its
95% bootstrap band; once against target steps and once against total steps (pretraining included)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from report_data import METRICS, parse_condition

AXES = {"step": "target steps", "total_step": "total steps (pretraining included)"}


def _panel(ax, data: dict[str, Any], names: list[str], metric: str, x: str, colors: dict[str, str]) -> None:
    xi = 0 if x == "step" else 1
    for name in names:
        color = colors[name]
        for seed_curve in data["seed_curves"][name].values():
            pts = seed_curve[metric]
            ax.plot([p[xi] for p in pts], [p[2] for p in pts], color=color, linewidth=0.7, alpha=0.35)
        band = data["curves"][name][metric]
        xs = [b[x] for b in band]
        ax.plot(xs, [b["mean"] for b in band], color=color, linewidth=2.2, marker="o", markersize=3,
                label=f"{name} ({data['conditions'][name]['complete_runs']} seeds)")  # fmt: skip
        ax.fill_between(xs, [b["ci"][0] for b in band], [b["ci"][1] for b in band], color=color, alpha=0.18,
                        linewidth=0)  # fmt: skip
    if metric == "success_once":
        ax.axhline(data["design"]["threshold"], color="grey", linestyle=":", linewidth=1)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel(AXES[x])
    ax.set_ylabel(f"test {metric}")
    ax.grid(alpha=0.3)


def plot_axis(data: dict[str, Any], out: Path, x: str) -> Path:
    """One figure: rows = target sizes, columns = metrics, against ``x`` (step or total_step)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(data["curves"])
    sizes = sorted({parse_condition(n)["size"] for n in names})
    palette = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, axes = plt.subplots(len(sizes), 2, figsize=(12, 3.8 * len(sizes)), dpi=100, squeeze=False)
    for row, size in zip(axes, sizes, strict=True):
        here = [n for n in names if parse_condition(n)["size"] == size]
        colors = {n: palette[i % len(palette)] for i, n in enumerate(here)}  # scratch first: the same colour
        for ax, metric in zip(row, METRICS, strict=True):
            _panel(ax, data, here, metric, x, colors)
            ax.set_title(f"target n{size}: {metric}", fontsize=10)
        row[0].legend(fontsize=7, loc="best")
    fig.suptitle(f"{data['study']}: test success vs {AXES[x]} (thin: seeds; band: 95% bootstrap of the mean)")
    fig.tight_layout()
    fig.savefig(out, format="png")
    plt.close(fig)
    return out


def plot_study(data: dict[str, Any], folder: Path) -> list[str]:
    """Both figures into ``folder``; their file names."""
    if not data["curves"]:
        return []
    return [plot_axis(data, folder / f"report_curves_{x}.png", x).name for x in AXES]
