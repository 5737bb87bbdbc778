"""Episode tables: their columns and the functions that build, split and summarise them.

One row per episode of one run (long format); every model's trainer builds its rows
here and the runner, the results files, the plots and ``analyze`` read them, so this
module sits below all of them and imports none.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
import pandas as pd

#: One point of a sweep: ``((axis, value), ...)`` for the swept axes, in ``AXES`` order;
#: ``()`` for a scenario that sweeps none.
Point = tuple[tuple[str, "float | int"], ...]

#: Columns every episode table has, in order; per-road occupancy ``k_0..k_{m-1}`` follows,
#: and SUMO runs add ``SUMO_COLUMNS``.
EPISODE_COLUMNS: Final = ("model", "algorithm", "drivers", "seed", "episode", "global_reward", "optimum", "performance")
SUMO_COLUMNS: Final = (
    "requested_shifts", "completed_shifts", "mean_speed", "time_loss", "collisions", "teleports",
    "arrived", "missing", "throughput",
)
#: Sweep axes, in the order their columns follow ``drivers`` in the tables of a swept study.
AXES: Final = ("epsilon", "alpha", "horizon")
#: Short names of the axes in run file names (``quicr-n50-eps0.1-alpha0.5-s3``).
AXIS_TAGS: Final = {"epsilon": "eps", "alpha": "alpha", "horizon": "T"}
#: Columns SUMO runs on the ring add: SUMO's measured utility of the final interval,
#: the model's G of the final counts, and the DP optimum placed on the ring and measured.
RING_COLUMNS: Final = ("measured_utility", "model_utility", "measured_optimum")


def axis_columns(frame: pd.DataFrame) -> list[str]:
    """The sweep-axis columns a result table has (none for an unswept study), in ``AXES`` order."""
    return [axis for axis in AXES if axis in frame.columns]


def point_label(point: Point) -> str:
    """``ε = 0.05, α = 0.5, T = 8`` for titles and messages (``""`` for no point)."""
    names = {"epsilon": "ε", "alpha": "α", "horizon": "T"}
    return ", ".join(f"{names[axis]} = {value:g}" for axis, value in point)


def with_point(table: pd.DataFrame, point: Point) -> pd.DataFrame:
    """A run's table with one column per swept axis (its value on every row), right after ``drivers``."""
    table = table.copy()
    at = table.columns.get_loc("drivers") + 1
    for offset, (axis, value) in enumerate(point):
        table.insert(at + offset, axis, value)
    return table


def with_evaluation(table: pd.DataFrame, evaluation, row: int, *, extra: dict[str, np.ndarray] | None = None) -> pd.DataFrame:
    """A run's training rows (``phase = "train"``) followed by its greedy evaluation rows.

    An evaluation row's ``episode`` is the number of training episodes done before it
    and ``eval_episode`` numbers the greedy episodes of that point (empty on training rows).

    Args:
        table: the run's :func:`episode_table`.
        evaluation: :class:`quicr_traffic.learners.Evaluation` of the task's trials.
        row: the run's trial row in ``evaluation``.
        extra: further columns of the evaluation rows, one value per greedy episode in
            ``(point, episode)`` order (the SUMO measures).
    """
    points, per_point = evaluation.global_reward.shape[1:]
    occupancy = evaluation.occupancy[row].reshape(points * per_point, -1)
    first = table.iloc[0]
    evals = episode_table(
        model=first["model"], algorithm=first["algorithm"], drivers=int(first["drivers"]), seed=int(first["seed"]),
        global_reward=evaluation.global_reward[row].ravel(), optimum=evaluation.optimum[row].ravel(),
        occupancy=occupancy, extra=extra,
    )
    evals["episode"] = np.repeat(evaluation.after, per_point)
    evals.insert(5, "phase", "eval")
    evals.insert(6, "eval_episode", np.tile(np.arange(per_point), points))
    train_rows = table.copy()
    train_rows.insert(5, "phase", "train")
    train_rows.insert(6, "eval_episode", pd.array([pd.NA] * len(train_rows), dtype="Int64"))
    return pd.concat([train_rows, evals.astype({"eval_episode": "Int64"})], ignore_index=True)


def training_rows(episodes: pd.DataFrame) -> pd.DataFrame:
    """The training episodes of a table (all of it when it has no greedy evaluation rows)."""
    return episodes[episodes["phase"] == "train"] if "phase" in episodes.columns else episodes


def evaluation_rows(episodes: pd.DataFrame) -> pd.DataFrame:
    """The greedy evaluation episodes of a table (none when it has no ``phase`` column)."""
    return episodes[episodes["phase"] == "eval"] if "phase" in episodes.columns else episodes.iloc[:0]


def episode_table(
    *,
    model: str,
    algorithm: str,
    drivers: int,
    seed: int,
    global_reward: np.ndarray,
    optimum: np.ndarray,
    occupancy: np.ndarray,
    extra: dict[str, np.ndarray] | None = None,
) -> pd.DataFrame:
    """The tidy table of one run: one row per episode.

    Args:
        global_reward: ``G`` per episode, shape ``(episodes,)``.
        optimum: ``G*`` per episode, shape ``(episodes,)``.
        occupancy: final drivers per road, shape ``(episodes, m)``; becomes ``k_0..k_{m-1}``.
        extra: further per-episode columns (the SUMO measures).
    """
    episodes = len(global_reward)
    data: dict[str, object] = {
        "model": model,
        "algorithm": algorithm,
        "drivers": drivers,
        "seed": seed,
        "episode": np.arange(episodes),
        "global_reward": global_reward,
        "optimum": optimum,
        "performance": np.asarray(global_reward) / np.asarray(optimum),
    }
    for j in range(occupancy.shape[1]):
        data[f"k_{j}"] = occupancy[:, j]
    for key, values in (extra or {}).items():
        data[key] = values
    return pd.DataFrame(data)


def summarize(episodes: pd.DataFrame, *, final_fraction: float = 0.1) -> pd.DataFrame:
    """Final performance per (model, algorithm, drivers, swept axes): mean and σ over seeds.

    A seed's final performance is its mean over the last ``final_fraction`` of
    episodes; on the SUMO ring, ``final_measured_*`` is the same for SUMO's measured
    utility over the measured optimum (NaN for other runs). ``peak_performance``,
    ``peak_episode``, ``episodes_to_90_median`` (``inf`` when half the seeds or more never
    reach 0.9) and ``reached_90`` (the seeds that do) are the report's, from
    :mod:`quicr_traffic.curves`: trailing smoothing, a censored median over seeds.
    With greedy evaluation rows, also the greedy policy's performance at the last
    evaluation point (``greedy_final_mean``/``_std`` over seeds, ``greedy_after`` episodes).
    """
    from quicr_traffic import curves

    rows = []
    evaluations = evaluation_rows(episodes)
    episodes = training_rows(episodes)
    axes = axis_columns(episodes)
    keys = ["model", "algorithm", "drivers", *axes]
    # Only the columns read below: each group is a copy, and the occupancy columns are most of a row.
    used = [*keys, "seed", "episode", "performance", *(c for c in ("measured_utility", "measured_optimum")
                                                       if c in episodes.columns)]
    for values, group in episodes[used].groupby(keys, sort=True):
        model, algorithm, drivers = values[:3]
        n_episodes = int(group["episode"].max()) + 1
        cutoff = n_episodes - max(1, int(round(final_fraction * n_episodes)))
        per_seed = group[group["episode"] >= cutoff].groupby("seed")["performance"].mean()
        matrix = curve_matrix(group)
        peak, peak_episode = curves.peak(matrix)
        to_90 = curves.episodes_to_level(matrix)
        measured = _final_measured(group, cutoff)
        rows.append({
            "model": model,
            "algorithm": algorithm,
            "drivers": drivers,
            **dict(zip(axes, values[3:])),
            "seeds": int(per_seed.size),
            "episodes": n_episodes,
            "final_performance_mean": float(per_seed.mean()),
            "final_performance_std": float(per_seed.std(ddof=1)) if per_seed.size > 1 else 0.0,
            "peak_performance": peak,
            "peak_episode": peak_episode,
            "episodes_to_90_median": curves.censored_median(to_90),
            "reached_90": int(np.isfinite(to_90).sum()),
            "final_measured_mean": float(measured.mean()) if measured.size else math.nan,
            "final_measured_std": float(measured.std(ddof=1)) if measured.size > 1 else (0.0 if measured.size else math.nan),
        })
        if not evaluations.empty:
            mine = evaluations[(evaluations[keys] == pd.Series(dict(zip(keys, values)))).all(axis=1)]
            last = mine[mine["episode"] == mine["episode"].max()].groupby("seed")["performance"].mean()
            rows[-1].update({
                "greedy_after": int(mine["episode"].max()),
                "greedy_final_mean": float(last.mean()),
                "greedy_final_std": float(last.std(ddof=1)) if last.size > 1 else 0.0,
            })
    return pd.DataFrame(rows)


def curve_matrix(group: pd.DataFrame) -> np.ndarray:
    """Performance per ``(seed, episode)`` of one group's rows, shape ``(seeds, episodes)``, both sorted.

    The matrix of ``pivot_table(index="seed", columns="episode", values="performance",
    aggfunc="mean")``, bit for bit. When every pair occurs once and no value is NaN (every run's
    table), it is filled directly: a cell is then the mean of its one value, which is that value
    (``-0.0`` too), and no row or column is all NaN for pandas to drop. Otherwise pandas' own pivot (0.5 of the summary's time) decides.
    """
    seeds, episodes = group["seed"].to_numpy(), group["episode"].to_numpy()
    values = group["performance"].to_numpy()
    if (seeds.dtype.kind in "iu" and episodes.dtype.kind in "iu" and values.dtype == np.float64
            and not np.isnan(values).any()):
        rows, row = np.unique(seeds, return_inverse=True)
        columns, column = np.unique(episodes, return_inverse=True)
        cell = row * columns.size + column
        if np.bincount(cell, minlength=rows.size * columns.size).max(initial=0) <= 1:
            matrix = np.full((rows.size, columns.size), np.nan)
            matrix[row, column] = values
            return matrix
    return group.pivot_table(index="seed", columns="episode", values="performance", aggfunc="mean").to_numpy()


def _final_measured(group: pd.DataFrame, cutoff: int) -> np.ndarray:
    """Per-seed final ``measured_utility / measured_optimum`` (ring runs), else empty."""
    if "measured_utility" not in group or group["measured_utility"].isna().all():
        return np.zeros(0)
    last = group[group["episode"] >= cutoff]
    ratio = last["measured_utility"] / last["measured_optimum"]
    return ratio.groupby(last["seed"]).mean().to_numpy()
