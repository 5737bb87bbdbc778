"""Figures drawn from the tidy tables alone (``episodes.csv``, ``summary.csv``).

Small functions that take a DataFrame and return a matplotlib Figure, so a user
can restyle any of them; ``save`` writes PNG (and SVG on request). matplotlib
is imported inside the functions with the non-interactive Agg backend.
"""

from __future__ import annotations

from pathlib import Path
from typing import Final

import numpy as np
import pandas as pd

#: One colour per algorithm, the same in every figure.
COLORS: Final = {"q": "#1f77b4", "local": "#d62728", "quicr": "#2ca02c", "dl": "#ff7f0e", "per_driver": "#9467bd"}
LABELS: Final = {"q": "Q (global)", "local": "Local Q", "quicr": "QUICR", "dl": "DL", "per_driver": "Selfish share"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def smoothed_curves(episodes: pd.DataFrame, *, window: int | None = None) -> pd.DataFrame:
    """Per (model, algorithm, drivers, episode): mean and σ over seeds of the smoothed performance.

    Each seed's curve is first smoothed with a centred running mean of
    ``window`` episodes (default: 1 % of the episodes, at least 1).
    """
    n_episodes = int(episodes["episode"].max()) + 1
    window = window or max(1, n_episodes // 100)
    frame = episodes.sort_values(["model", "algorithm", "drivers", "seed", "episode"])
    smooth = (
        frame.groupby(["model", "algorithm", "drivers", "seed"])["performance"]
        .transform(lambda s: s.rolling(window, center=True, min_periods=1).mean())
    )
    frame = frame.assign(smooth=smooth.to_numpy())
    stats = frame.groupby(["model", "algorithm", "drivers", "episode"])["smooth"].agg(["mean", "std"]).reset_index()
    return stats.fillna({"std": 0.0})


def learning_curves(episodes: pd.DataFrame, *, title: str | None = None, window: int | None = None):
    """Performance (G / G*) vs episode, mean ± σ over seeds, one panel per (model, drivers)."""
    plt = _pyplot()
    stats = smoothed_curves(episodes, window=window)
    panels = sorted(stats.groupby(["model", "drivers"]).groups)
    cols = min(3, len(panels))
    rows = int(np.ceil(len(panels) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.8 * rows), squeeze=False, sharey=True)
    for ax, (model, drivers) in zip(axes.flat, panels):
        panel = stats[(stats["model"] == model) & (stats["drivers"] == drivers)]
        for algorithm, curve in panel.groupby("algorithm"):
            color = COLORS.get(algorithm)
            ax.plot(curve["episode"], curve["mean"], color=color, label=LABELS.get(algorithm, algorithm), lw=1.6)
            ax.fill_between(curve["episode"], curve["mean"] - curve["std"], curve["mean"] + curve["std"],
                            color=color, alpha=0.18, lw=0)
        ax.set_title(f"{model}, {drivers} {'agents' if model == 'gridworld' else 'drivers'}")
        ax.set_xlabel("episode")
        ax.grid(alpha=0.3)
    for ax in axes[:, 0]:
        ax.set_ylabel("performance  G / G*")
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    axes.flat[0].legend(loc="lower right", fontsize=9)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def scaling(summary: pd.DataFrame, *, title: str | None = None):
    """Final performance vs number of drivers, mean ± σ over seeds, per algorithm."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    for (model, algorithm), rows in summary.groupby(["model", "algorithm"]):
        rows = rows.sort_values("drivers")
        alone = model in ("abstract", "gridworld")  # the grid world is never drawn beside a traffic model
        style = "-" if alone else "--"
        ax.errorbar(rows["drivers"], rows["final_performance_mean"], yerr=rows["final_performance_std"],
                    color=COLORS.get(algorithm), ls=style, marker="o", capsize=3,
                    label=f"{LABELS.get(algorithm, algorithm)}" + ("" if alone else f" ({model})"))
    ax.set_xlabel("agents" if set(summary["model"]) == {"gridworld"} else "drivers")
    ax.set_ylabel("final performance  G / G*")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=9)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return fig


def save(fig, path: Path, *, svg: bool = False) -> list[Path]:
    """Write a figure as PNG (and SVG), then close it; returns the paths written."""
    plt = _pyplot()
    path = Path(path)
    written = [path.with_suffix(".png")]
    fig.savefig(written[0], dpi=120)
    if svg:
        written.append(path.with_suffix(".svg"))
        fig.savefig(written[1])
    plt.close(fig)
    return written


def standard_figures(
    episodes: pd.DataFrame, summary: pd.DataFrame, out: Path, *, title: str | None = None, svg: bool = False
) -> list[Path]:
    """The figures a results directory gets: learning curves, and scaling for a sweep over drivers."""
    written = save(learning_curves(episodes, title=title), Path(out) / "learning_curves.png", svg=svg)
    if summary["drivers"].nunique() > 1:
        written += save(scaling(summary, title=title), Path(out) / "scaling.png", svg=svg)
    return written
