"""Report figures beyond the package's learning curves and scaling plot.

Small functions: tidy table in, matplotlib Figure out (save with
``quicr_traffic.plots.save``), so each can be restyled on its own.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from quicr_traffic.plots import COLORS, LABELS, _pyplot


def occupancy_heatmaps(episodes: pd.DataFrame, capacity: np.ndarray, algorithms: tuple[str, ...], *, bins: int = 40,
                       clip: float = 3.0):
    """``k_j / c_j`` per road over episodes (mean over seeds, episodes binned), one panel per algorithm.

    Args:
        episodes: one study's episode table with ``k_0..k_{m-1}`` columns (one driver count).
        capacity: scaled capacities ``c_j``, shape ``(m,)``.
        algorithms: the panels.
        bins: episode bins on the x axis.
        clip: top of the colour scale; the first, random episodes overload tiny roads far beyond it.
    """
    plt = _pyplot()
    m = len(capacity)
    columns = [f"k_{j}" for j in range(m)]
    n_episodes = int(episodes["episode"].max()) + 1
    edges = np.linspace(0, n_episodes, bins + 1)
    fig, axes = plt.subplots(1, len(algorithms), figsize=(5.4 * len(algorithms), 3.8), squeeze=False, sharey=True)
    vmax = 0.0
    images = []
    for ax, algorithm in zip(axes[0], algorithms):
        rows = episodes[episodes["algorithm"] == algorithm]
        per_bin = rows.groupby(pd.cut(rows["episode"], edges, right=False, labels=False), observed=True)[columns].mean()
        ratio = per_bin.to_numpy().T / capacity[:, None]
        vmax = max(vmax, float(ratio.max()))
        images.append((ax, ratio, algorithm))
    vmax = min(vmax, clip)
    for ax, ratio, algorithm in images:
        image = ax.imshow(ratio, aspect="auto", origin="lower", cmap="magma", vmin=0, vmax=vmax,
                          extent=(0, n_episodes, -0.5, m - 0.5), interpolation="nearest")
        ax.set_title(f"{LABELS.get(algorithm, algorithm)}: occupancy / capacity")
        ax.set_xlabel("episode")
        ax.set_yticks(range(m))
    axes[0, 0].set_ylabel("road j")
    fig.colorbar(image, ax=axes[0].tolist(), label=f"k_j / c_j (scale capped at {vmax:g})", extend="max")
    return fig


def nash_convergence(trajectories: list[np.ndarray], optimum: float, learners: dict[str, float]):
    """Best-response dynamics: G / G* per iteration from several starts, with learners' endpoints.

    Args:
        trajectories: G after each best-response move, one array per start.
        optimum: G*.
        learners: final G / G* of learners, drawn as horizontal lines.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.2, 4.0))
    for i, g in enumerate(trajectories):
        ax.plot(np.arange(len(g)), np.asarray(g) / optimum, color="0.35", lw=1, alpha=0.7,
                label="best-response dynamics" if i == 0 else None)
    for algorithm, value in learners.items():
        ax.axhline(value, color=COLORS.get(algorithm), ls="--", lw=1.2, label=f"{LABELS.get(algorithm, algorithm)} (learned)")
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel("best-response move")
    ax.set_ylabel("G / G*")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return fig


def abstract_vs_sumo(table: pd.DataFrame):
    """Final performance on the abstract model and on SUMO, per study and algorithm (bars, ± σ).

    Args:
        table: columns ``study, algorithm, abstract_mean, abstract_std, sumo_mean, sumo_std``.
    """
    plt = _pyplot()
    studies = list(dict.fromkeys(table["study"]))
    fig, axes = plt.subplots(1, len(studies), figsize=(4.8 * len(studies), 3.8), squeeze=False, sharey=True)
    for ax, study in zip(axes[0], studies):
        rows = table[table["study"] == study]
        x = np.arange(len(rows))
        ax.bar(x - 0.2, rows["abstract_mean"], 0.4, yerr=rows["abstract_std"], color=[COLORS.get(a) for a in rows["algorithm"]],
               alpha=0.45, capsize=3, label="abstract")
        ax.bar(x + 0.2, rows["sumo_mean"], 0.4, yerr=rows["sumo_std"], color=[COLORS.get(a) for a in rows["algorithm"]],
               capsize=3, hatch="//", edgecolor="k", lw=0.5, label="SUMO")
        ax.set_xticks(x, [LABELS.get(a, a) for a in rows["algorithm"]], rotation=20)
        ax.set_title(study)
        ax.grid(alpha=0.3, axis="y")
    axes[0, 0].set_ylabel("final performance  G / G*")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def shift_completion(episodes: pd.DataFrame, *, window: int = 20):
    """Completed / requested lane shifts over episodes per algorithm (SUMO), mean over seeds."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.2, 3.8))
    for algorithm, rows in episodes.groupby("algorithm"):
        per_episode = rows.groupby("episode")[["requested_shifts", "completed_shifts"]].sum()
        rate = (per_episode["completed_shifts"].rolling(window, min_periods=1).sum()
                / per_episode["requested_shifts"].rolling(window, min_periods=1).sum().clip(lower=1))
        ax.plot(per_episode.index, rate, color=COLORS.get(algorithm), label=LABELS.get(algorithm, algorithm))
    ax.set_xlabel("episode")
    ax.set_ylabel("completed / requested shifts")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def alignment_sensitivity(table: pd.DataFrame):
    """Measured alignment and sensitivity per reward scheme and model (two bar panels).

    Args:
        table: columns ``model, scheme, alignment, sensitivity``.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10.0, 3.8))
    models = list(dict.fromkeys(table["model"]))
    schemes = list(dict.fromkeys(table["scheme"]))
    width = 0.8 / len(models)
    for k, model in enumerate(models):
        rows = table[table["model"] == model].set_index("scheme").reindex(schemes)
        x = np.arange(len(schemes)) + (k - (len(models) - 1) / 2) * width
        for ax, column in zip(axes, ("alignment", "sensitivity")):
            ax.bar(x, rows[column], width, label=model, alpha=0.85 if k == 0 else 0.5,
                   color=[COLORS.get({"global": "q"}.get(s, s)) for s in schemes], edgecolor="k", lw=0.4,
                   hatch=None if k == 0 else "//")
    for ax, column in zip(axes, ("alignment", "sensitivity")):
        ax.set_xticks(np.arange(len(schemes)), schemes)
        ax.set_title(column)
        ax.grid(alpha=0.3, axis="y")
    axes[1].set_yscale("log")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    return fig
