"""Report figures beyond the package's learning curves and scaling plot.

Small functions: tidy table in, matplotlib Figure out (save with
``quicr_traffic.plots.save``), so each can be restyled on its own.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from quicr_traffic.plots import COLORS, LABELS
from analysis.canvas import pyplot as _pyplot


def occupancy_heatmaps(episodes: pd.DataFrame, capacity: np.ndarray, algorithms: tuple[str, ...], *, bins: int = 40,
                       clip: float = 3.0, weight: np.ndarray | None = None, optimum: np.ndarray | None = None):
    """``k_j / c_j`` per road over episodes (mean over seeds, episodes binned), one panel per algorithm.

    Args:
        episodes: one study's episode table with ``k_0..k_{m-1}`` columns (one driver count).
        capacity: scaled capacities ``c_j``, shape ``(m,)``.
        algorithms: the panels.
        bins: episode bins on the x axis.
        clip: top of the colour scale; the first, random episodes overload tiny roads far beyond it.
        weight: ``w_j``, shape ``(m,)``: road labels then read ``j (w_j, c_j)``.
        optimum: the optimal occupancy ``k*_j``, shape ``(m,)``: drawn as a strip (★) right of each panel.
    """
    from quicr_traffic.tables import training_rows

    plt = _pyplot()
    episodes = training_rows(episodes)
    m = len(capacity)
    columns = [f"k_{j}" for j in range(m)]
    n_episodes = int(episodes["episode"].max()) + 1
    edges = np.linspace(0, n_episodes, bins + 1)
    fig, axes = plt.subplots(1, len(algorithms), figsize=(5.6 * len(algorithms), 3.9), squeeze=False, sharey=True)
    vmax = 0.0
    images = []
    for ax, algorithm in zip(axes[0], algorithms):
        rows = episodes[episodes["algorithm"] == algorithm]
        per_bin = rows.groupby(pd.cut(rows["episode"], edges, right=False, labels=False), observed=True)[columns].mean()
        ratio = per_bin.to_numpy().T / capacity[:, None]
        vmax = max(vmax, float(ratio.max()))
        images.append((ax, ratio, algorithm))
    vmax = min(vmax, clip)
    strip = 0.06 * n_episodes
    for ax, ratio, algorithm in images:
        image = ax.imshow(ratio, aspect="auto", origin="lower", cmap="magma", vmin=0, vmax=vmax,
                          extent=(0, n_episodes, -0.5, m - 0.5), interpolation="nearest")
        if optimum is not None:
            ax.imshow((np.asarray(optimum, dtype=float) / capacity)[:, None], aspect="auto", origin="lower", cmap="magma",
                      vmin=0, vmax=vmax, extent=(n_episodes + 0.02 * n_episodes, n_episodes + 0.02 * n_episodes + strip,
                                                 -0.5, m - 0.5), interpolation="nearest")
            ax.text(n_episodes + 0.02 * n_episodes + strip / 2, m - 0.3, "★ opt.", ha="center", va="bottom", fontsize=8)
            ax.set_xlim(0, n_episodes * 1.02 + strip)
        ax.set_title(f"{LABELS.get(algorithm, algorithm)}", fontsize=10)
        ax.set_xlabel("episode")
        ax.set_yticks(range(m))
        if weight is not None:
            ax.set_yticklabels([f"{j} ({weight[j]:g}, {capacity[j]:.1f})" for j in range(m)], fontsize=8)
    axes[0, 0].set_ylabel("road j (w_j, c_j)" if weight is not None else "road j")
    fig.suptitle("Occupancy / capacity during learning")
    fig.colorbar(image, ax=axes[0].tolist(), label=f"k_j / c_j (scale capped at {vmax:g})", extend="max")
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
    """Completed / requested lane shifts over episodes per algorithm (SUMO), one panel per driver count, y from 0 to 1."""
    plt = _pyplot()
    counts = sorted(set(episodes["drivers"]))
    fig, axes = plt.subplots(1, len(counts), figsize=(3.2 * len(counts) + 1.8, 3.4), squeeze=False, sharey=True)
    for ax, drivers in zip(axes[0], counts):
        for algorithm, rows in episodes[episodes["drivers"] == drivers].groupby("algorithm"):
            per_episode = rows.groupby("episode")[["requested_shifts", "completed_shifts"]].sum()
            rate = (per_episode["completed_shifts"].rolling(window, min_periods=1).sum()
                    / per_episode["requested_shifts"].rolling(window, min_periods=1).sum().clip(lower=1))
            ax.plot(per_episode.index, rate, color=COLORS.get(algorithm), label=LABELS.get(algorithm, algorithm))
        ax.set_title(f"{drivers} drivers", fontsize=10)
        ax.set_xlabel("episode")
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("completed / requested shifts")
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8,
               frameon=False)
    fig.suptitle("SUMO: lane shifts completed within the decision interval")
    fig.tight_layout()
    return fig


def alignment_through_time(table: pd.DataFrame, horizon: int):
    """Alignment per deviation step, one line per scheme.

    Args:
        table: columns ``scheme, step, alignment``.
        horizon: T (the x axis runs 0 .. T - 1).
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for scheme, rows in table.groupby("scheme", sort=False):
        algorithm = {"global": "q"}.get(scheme, scheme)
        # Global's line can lie exactly on QUICR's: hollow squares on a dashed line drawn above it keep both seen.
        style = ({"ls": "--", "marker": "s", "mfc": "none", "ms": 9, "mew": 1.6, "lw": 1.8, "zorder": 3}
                 if scheme == "global" else {"ls": "-", "marker": "o", "ms": 5, "zorder": 2})
        ax.plot(rows["step"], rows["alignment"], color=COLORS.get(algorithm), label=scheme, **style)
    ax.axhline(0.5, color="0.3", ls=":", lw=1.0, label="coin flip")
    ax.set_xticks(range(horizon))
    ax.set_xlabel("step t of the deviation (T − 1 = the rewarded step)")
    ax.set_ylabel("alignment")
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    ax.set_title("Alignment through time")
    fig.tight_layout()
    return fig


def figure1_tree(table: pd.DataFrame):
    """The seed's Fig. 1 two-step tree with G, d and dl under each leaf (``alignment.figure1_example``)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    nodes = {"root": (0.5, 1.0), "L": (0.25, 0.6), "R": (0.75, 0.6)}
    leaves = {"left, left": (0.125, 0.2), "left, right": (0.375, 0.2), "right, left": (0.625, 0.2), "right, right": (0.875, 0.2)}
    for parent, kids in (("root", ("L", "R")), ("L", ("left, left", "left, right")), ("R", ("right, left", "right, right"))):
        for kid in kids:
            x0, y0 = nodes[parent]
            x1, y1 = nodes.get(kid, leaves.get(kid))
            ax.plot([x0, x1], [y0, y1], color="0.4", lw=1.2, zorder=1)
    for name, (x, y) in nodes.items():
        ax.scatter(x, y, s=300, color="white", edgecolor="k", zorder=2)
    best = {c: table.loc[table[c].idxmax(), "path"] for c in ("G", "d", "dl")}
    for _, row in table.iterrows():
        x, y = leaves[row["path"]]
        ax.scatter(x, y, s=700, color="#F0E442" if row["path"] == best["G"] else "white", edgecolor="k", zorder=2)
        ax.text(x, y, f"{row['G']:g}", ha="center", va="center", fontsize=9, zorder=3)
        # Each reward's maximum is marked on its own line, so that d's (with G's, the yellow leaf) and dl's
        # (elsewhere) cannot be read as one.
        ax.text(x, y - 0.14, f"d = {row['d']:.0f}", ha="center", va="top", fontsize=9, color="k",
                fontweight="bold" if row["path"] == best["d"] else "normal")
        ax.text(x, y - 0.22, f"dl = {row['dl']:.0f}", ha="center", va="top", fontsize=9,
                color=COLORS["dl"] if row["path"] == best["dl"] else "k",
                fontweight="bold" if row["path"] == best["dl"] else "normal")
    for parent in ("L", "R"):
        x0, y0 = nodes[parent]
        x1, y1 = leaves["left, right" if parent == "L" else "right, right"]
        ax.annotate("", xy=(x1 + 0.02, y1 + 0.06), xytext=(x0 + 0.02, y0 - 0.04),
                    arrowprops=dict(arrowstyle="->", ls=":", color=COLORS["dl"]))
    ax.text(0.5, 1.1, "two steps, actions left / right; leaf value: G (only the last step pays)", ha="center", fontsize=9)
    maxima = (f"G and d (bold) are maximised by {best['G']}" if best["G"] == best["d"] else
              f"G is maximised by {best['G']}, d (bold) by {best['d']}")
    ax.text(0.02, -0.28, f"{maxima}; dl (bold, coloured) by {best['dl']} (dotted: dl's counterfactual, action 0 = "
            "right)", fontsize=8.5)
    ax.set_xlim(0, 1)
    ax.set_ylim(-0.32, 1.18)
    ax.axis("off")
    fig.tight_layout()
    return fig
