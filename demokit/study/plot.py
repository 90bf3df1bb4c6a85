"""Success vs. training step, one line per condition, shaded spread over seeds (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

from demokit.study.metrics import Curve, mean_curve


def plot_curves(
    by_condition: dict[str, dict[int, Curve]],
    out: Path,
    metric: str,
    title: str,
    threshold: float | None = None,
) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=120)
    for name, curves in by_condition.items():
        steps, mean, sd = mean_curve(curves)
        if not steps:
            continue
        (line,) = ax.plot(steps, mean, marker="o", markersize=3, label=f"{name} ({len(curves)} seeds)")
        lo = [max(0.0, m - s) for m, s in zip(mean, sd, strict=True)]
        hi = [min(1.0, m + s) for m, s in zip(mean, sd, strict=True)]
        ax.fill_between(steps, lo, hi, color=line.get_color(), alpha=0.2, linewidth=0)
    if threshold is not None:
        ax.axhline(threshold, color="grey", linestyle=":", linewidth=1, label=f"threshold {threshold:g}")
    ax.set_xlabel("training step (gradient updates)")
    ax.set_ylabel(f"{metric} (mean ± sd over seeds)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(out, format="png")
    plt.close(fig)
    return out
