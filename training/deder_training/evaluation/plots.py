"""A PNG bar chart of SR and GC (mean ± std over seeds) per evaluation category (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: evaluation runs on robots and CI without a display
import matplotlib.pyplot as plt  # noqa: E402

from deder_training.data.categories import LABELS  # noqa: E402


def plot_categories(results: dict[str, dict], path: str | Path, title: str = "") -> Path:
    """Bars of SR and GC per category from ``{category: EvalResult.summary()}``; returns ``path``."""
    if not results:
        raise ValueError("plot_categories: no results to plot")
    names = list(results)
    xs = range(len(names))
    width = 0.38
    fig, ax = plt.subplots(figsize=(1.9 * len(names) + 2, 3.6))
    for offset, key, color in ((-width / 2, "sr", "#3b75af"), (width / 2, "gc", "#ef8636")):
        means = [results[n][f"{key}_mean"] for n in names]
        stds = [results[n][f"{key}_std"] for n in names]
        bars = ax.bar([x + offset for x in xs], means, width, yerr=stds, capsize=3, label=key.upper(), color=color)
        ax.bar_label(bars, fmt="%.1f", fontsize=8, padding=2)
    ax.set_xticks(list(xs), [LABELS.get(n, n) for n in names])
    ax.set_ylim(0, 125)
    ax.set_ylabel("%")
    ax.set_title(title or "SR / GC per category (mean ± std over seeds)")
    ax.legend(loc="upper center", ncol=2, frameon=False)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
