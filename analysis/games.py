"""The report's Tragedy section: the reward games, their equilibria, and where the learners ended.

Each learner plays a game whose payoff is its own reward
(:func:`quicr_traffic.equilibrium.payoff_table`): Q the global game, local Q
the game paying the whole road's utility ``f_j(k_j)``, QUICR and DL the
marginal game, and the selfish ``per_driver`` learner the per-vehicle share.
The equilibria come from best-response dynamics from many random starts (the
library's :func:`~quicr_traffic.equilibrium.equilibria_from_random_starts`);
this module only tabulates and draws them.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from quicr_traffic import equilibrium as nash
from quicr_traffic.tables import training_rows
from quicr_traffic.optimum import optimal_allocation
from quicr_traffic.plots import COLORS, LABELS
from analysis.canvas import pyplot as _pyplot

#: Learner -> the reward game it plays.
GAME_OF = {"q": "global", "local": "local", "quicr": "quicr", "dl": "dl", "per_driver": "per_driver"}


def equilibria_table(drivers: int, capacity: np.ndarray, weight: np.ndarray, starts: int, seed: int = 0) -> pd.DataFrame:
    """One row per reward game: distinct equilibria found from ``starts`` random starts, their G/G*, the price of anarchy."""
    rows = []
    optimum = optimal_allocation(drivers, capacity, weight)
    for scheme in ("global", "local", "per_driver", "quicr", "dl"):
        spread = nash.equilibria_from_random_starts(drivers, capacity, weight, np.random.default_rng(seed),
                                                    starts=starts, scheme=scheme)
        distinct = np.unique(np.stack([e.occupancy for e in spread.equilibria]), axis=0)
        worst = spread.worst_equilibrium.occupancy
        rows.append({
            "game": scheme,
            "starts": starts,
            "distinct equilibria": len(distinct),
            "worst G/G*": spread.worst / optimum.value,
            "best G/G*": spread.best / optimum.value,
            "price of anarchy": spread.price_of_anarchy,
            "worst equilibrium k": "[" + ", ".join(str(int(x)) for x in worst) + "]",
            "_values": spread.values / optimum.value,
        })
    return pd.DataFrame(rows)


def learned_outcome(episodes: pd.DataFrame, algorithm: str, capacity: np.ndarray, weight: np.ndarray,
                    final_fraction: float = 0.1) -> dict:
    """Where a learner ended (last 10 % of episodes): G/G*, mean occupancy, and its distance from its game's equilibrium.

    From each final episode's allocation, best-response dynamics of the learner's own
    game run to an equilibrium: ``moves`` is the median number of single-driver moves
    that takes (0: the learner sat at an equilibrium), ``equilibrium reached`` the
    mean G/G* of where they end.
    """
    rows = training_rows(episodes)
    rows = rows[rows["algorithm"] == algorithm]
    n_episodes = int(rows["episode"].max()) + 1
    last = rows[rows["episode"] >= n_episodes - max(1, int(round(final_fraction * n_episodes)))]
    m = capacity.size
    k = last[[f"k_{j}" for j in range(m)]].to_numpy().astype(np.int64)
    drivers = int(k[0].sum())
    from quicr_traffic.rewards import reward_tables

    utility, share = reward_tables(drivers, capacity, weight)
    unique, inverse = np.unique(k, axis=0, return_inverse=True)
    # Each distinct allocation counts as often as it occurred.
    weights = np.bincount(inverse.ravel(), minlength=len(unique)) / len(k)
    moves, reached = np.empty(len(unique)), np.empty(len(unique))
    for u, counts in enumerate(unique):
        eq = nash.best_response_dynamics(counts, capacity, weight, scheme=GAME_OF[algorithm])
        moves[u], reached[u] = eq.iterations, eq.value
    order = np.argsort(moves)
    cumulative = np.cumsum(weights[order])
    return {
        "performance": float(last["performance"].mean()),
        "occupancy": k.mean(axis=0),
        "moves": float(moves[order][np.searchsorted(cumulative, 0.5)]),
        "equilibrium reached": float(np.dot(weights, reached)) / optimal_allocation(drivers, capacity, weight).value,
    }


def figure(table: pd.DataFrame, learned: dict[str, dict[str, float]]):
    """G/G* of every equilibrium found, per game, with each learner's end point (single- and multi-step)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.6, 4.0))
    games = list(table["game"])
    for i, row in table.iterrows():
        values = np.unique(np.round(row["_values"], 6))
        ax.scatter(np.full(values.size, i), values, marker="_", s=900, color="0.25", lw=2, zorder=2)
    for algorithm, game in GAME_OF.items():
        if game not in games:
            continue
        x = games.index(game)
        for (problem, value), dx, marker in zip(learned.get(algorithm, {}).items(), (-0.18, 0.18), ("o", "s")):
            ax.scatter(x + dx + (0.08 if algorithm == "dl" else 0), value, color=COLORS[algorithm], marker=marker,
                       edgecolor="k", lw=0.5, s=55, zorder=3)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xticks(range(len(games)), games)
    ax.set_xlabel("reward game (the payoff a driver is given)")
    ax.set_ylabel("G / G*")
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3, axis="y")
    # One short legend beside the axes: the colour names the learner, the marker the problem (proxies, so
    # that the long equilibrium bars and the ten learner-problem pairs do not each take a line).
    from matplotlib.lines import Line2D

    shown = [a for a, g in GAME_OF.items() if g in games and learned.get(a)]
    handles = [Line2D([], [], color="0.25", lw=2, label="equilibria found\n(best response, random starts)")]
    handles += [Line2D([], [], ls="", marker="o", color=COLORS[a], markeredgecolor="k", label=LABELS[a]) for a in shown]
    handles += [Line2D([], [], ls="", marker="o", color="white", markeredgecolor="k", label="learned, single-step"),
                Line2D([], [], ls="", marker="s", color="white", markeredgecolor="k", label="learned, multi-step")]
    ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0,
              frameon=False)
    fig.tight_layout()
    return fig
