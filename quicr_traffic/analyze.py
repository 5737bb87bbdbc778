"""The Tragedy-of-the-Commons analysis of any results folder (``quicr-traffic analyze DIR``).

For each driver count (and sweep point) of the folder's scenario it sets what the learners did
beside what the theory says they may do:

* **occupancy against capacity**: each learner's final occupancy ``k_j`` (mean
  over seeds of the last 10 % of episodes), ``k_j / c_j``, and the exact
  optimum's allocation;
* **the equilibria of each reward game** (:mod:`quicr_traffic.equilibrium`):
  best-response dynamics from many uniform random starts, the distinct
  equilibria found, the worst and best ``G / G*`` and the price of anarchy,
  beside the learner of that reward's final ``G / G*``;
* **alignment and sensitivity** of each scheme (:mod:`quicr_traffic.alignment`),
  on episodes of uniformly random drivers (a policy-free reference) and, when
  asked, on each learner's own policy, retrained on the abstract counterpart.

The equilibria are those of the one-shot game on the road set; in a multi-step
problem whose horizon cannot reach every road (``T < m - 1``) they are a
bound, which the output says. Everything is written to ``DIR/analysis/``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
import pandas as pd

from quicr_traffic import alignment, equilibrium
from quicr_traffic.errors import ScenarioError
from quicr_traffic.tables import AXIS_TAGS, axis_columns, point_label
from quicr_traffic.learners import ALGORITHM_SCHEMES
from quicr_traffic.optimum import optimal_allocation
from quicr_traffic.results import CONFIG_HEADER, MARKER, atomic_write_frame, read_results
from quicr_traffic.rewards import SCHEMES

#: The learner that is paid by each reward scheme.
LEARNER_OF: Final = {scheme: algorithm for algorithm, scheme in ALGORITHM_SCHEMES.items()}
FINAL_FRACTION: Final = 0.1


@dataclass(frozen=True)
class Analysis:
    """What ``analyze`` computed, as tidy tables (also written as CSV).

    Attributes:
        occupancy: one row per (model, algorithm, drivers, road).
        equilibria: one row per (drivers, scheme).
        alignment: one row per (drivers, policy, scheme).
        files: the files written.
    """

    occupancy: pd.DataFrame
    equilibria: pd.DataFrame
    alignment: pd.DataFrame
    files: tuple[Path, ...]


def analyze(
    directory: Path,
    *,
    starts: int = 100,
    seed: int = 0,
    alignment_episodes: int = 200,
    learned_policies: bool = False,
    learned_training_episodes: int | None = None,
    plots: bool = True,
) -> Analysis:
    """Analyse a results folder written by ``quicr-traffic run``.

    Args:
        directory: the results folder (needs ``config.toml`` and ``episodes.parquet``).
        starts: random starts of best-response dynamics per game, ``>= 1``.
        seed: seed of the random starts and of the alignment deviations.
        alignment_episodes: episodes sampled per policy for alignment and sensitivity.
        learned_policies: also measure alignment on each learner's own policy,
            retrained on the abstract model (costs a training run per learner).
        learned_training_episodes: training episodes for that (default: the scenario's).
        plots: draw ``occupancy.png`` and ``equilibria.png``.

    Raises:
        ScenarioError: not a results folder, or its tables hold no runs.
    """
    from quicr_traffic import scenario as scenario_io

    directory = Path(directory)
    config = directory / "config.toml"
    if not config.is_file():
        raise ScenarioError(f"{directory}: no config.toml here; is it a quicr-traffic results directory?")
    if not (directory / MARKER).is_file() and not _written_by_this_tool(config):
        raise ScenarioError(f"{directory}: not a quicr-traffic results directory (no {MARKER} marker, and its "
                            "config.toml was not written by quicr-traffic)")
    analysis_dir = directory / "analysis"
    if analysis_dir.is_symlink() or (analysis_dir.exists() and not analysis_dir.is_dir()):
        raise ScenarioError(f"{analysis_dir}: is {'a symbolic link' if analysis_dir.is_symlink() else 'not a folder'}; "
                            "analyze writes its tables into a plain folder analysis/ inside the results folder")
    s = scenario_io.load(config)
    if "roads" not in s.plugin.reads:
        raise ScenarioError(f"{directory}: analyze studies the road models' reward games (occupancy, equilibria, "
                            f"alignment); this folder's model is {s.model!r}, which has no roads")
    if s.roads.utility == "neighbours":
        raise ScenarioError(f"{directory}: its road utility is \"neighbours\" (each lane's speed reads the next lanes' "
                            "counts), whose reward games have no per-lane tables, so analyze cannot solve them; the "
                            "neighbour model's optimum and selfish equilibrium are what quicr-traffic calibrate "
                            "--neighbours prints (for sumo_freeway: docs/sumo.md), and the report's freeway section measures "
                            "its Tragedy on SUMO")
    episodes, summary = read_results(directory)
    if episodes.empty:
        raise ScenarioError(f"{directory}: episodes.parquet holds no runs")
    strangers = sorted(set(pd.to_numeric(episodes["drivers"], errors="coerce").dropna().astype(int))
                       - set(s.drivers.count))
    if strangers or episodes["drivers"].isna().any():
        raise ScenarioError(f"{directory}: episodes.parquet holds driver counts its config.toml does not run "
                            f"({strangers[:3] or 'not numbers'}); the tables were edited")
    rng = np.random.default_rng(seed)
    occupancy_rows, equilibrium_rows, alignment_tables = [], [], []
    spreads: dict[tuple[int, str], equilibrium.EquilibriumSpread] = {}  # they depend on the road set alone
    axes = axis_columns(episodes)
    for point in s.points():
        at = s.at(point)
        values = tuple(value for _, value in point)
        mine, learned_here = _rows_at(episodes, axes, values), _rows_at(summary, axes, values)
        columns = dict(point)
        for drivers in sorted(set(int(d) for d in mine["drivers"])):
            problem = at.problem(drivers)
            # The folder's own utility: the scaled exponential, or the calibrated table (whose
            # capacities mean nothing), for the optimum, the equilibria and the figure alike.
            capacity, weight = problem.roads.arrays()
            speed = problem.roads.speed_table
            optimum = optimal_allocation(drivers, capacity, weight, speed=speed)
            shown_capacity = capacity if speed is None else np.full_like(capacity, np.nan)
            occupancy_rows += [{**row, **columns} for row in _occupancy_rows(
                mine[mine["drivers"] == drivers], shown_capacity, weight, optimum.occupancy)]
            learned = learned_here[learned_here["drivers"] == drivers].set_index("algorithm")["final_performance_mean"]
            for scheme in SCHEMES:
                if (drivers, scheme) not in spreads:
                    spreads[drivers, scheme] = equilibrium.equilibria_from_random_starts(
                        drivers, capacity, weight, rng, starts=starts, scheme=scheme, speed=speed
                    )
                spread = spreads[drivers, scheme]
                distinct = {tuple(eq.occupancy) for eq in spread.equilibria}
                learner = LEARNER_OF[scheme]
                equilibrium_rows.append({
                    "drivers": drivers, **columns, "scheme": scheme, "learner": learner, "starts": starts,
                    "distinct_equilibria": len(distinct),
                    "worst_G_over_G_star": spread.worst / spread.optimum,
                    "best_G_over_G_star": spread.best / spread.optimum,
                    "price_of_anarchy": spread.price_of_anarchy,
                    "price_of_stability": spread.price_of_stability,
                    "worst_equilibrium": " ".join(str(x) for x in spread.worst_equilibrium.occupancy),
                    "learned_final_G_over_G_star": float(learned.get(learner, np.nan)),
                    "reachable_bound": not problem.all_reachable,
                })
            sample = alignment.random_policy_episodes(problem, alignment_episodes, rng)
            alignment_tables.append(alignment.measure(problem, sample, rng).assign(drivers=drivers, **columns,
                                                                                   policy="random"))
            if learned_policies:
                for algorithm in sorted(set(mine["algorithm"]) & set(ALGORITHM_SCHEMES)):
                    played = alignment.sample_learned_episodes(
                        problem, algorithm, episodes=learned_training_episodes or at.learning.episodes,
                        samples=alignment_episodes, seeds=2, seed=at.learning.seed, config=at.learning_config(),
                    )
                    alignment_tables.append(alignment.measure(problem, played, rng).assign(
                        drivers=drivers, **columns, policy=algorithm))
    result_dir = directory / "analysis"
    result_dir.mkdir(exist_ok=True)  # checked to be a plain folder (or absent) before anything ran
    occupancy = pd.DataFrame(occupancy_rows)
    equilibria = pd.DataFrame(equilibrium_rows)
    aligned = pd.concat(alignment_tables, ignore_index=True)
    files = []
    for name, frame in (("occupancy.csv", occupancy), ("equilibria.csv", equilibria), ("alignment.csv", aligned)):
        atomic_write_frame(result_dir / name, frame)
        files.append(result_dir / name)
    if plots:
        from quicr_traffic.plots import occupancy_against_capacity, save

        for values, rows in occupancy.groupby(["drivers", *axes], sort=True):
            drivers, point = values[0], tuple(zip(axes, values[1:]))
            label = f", {point_label(point)}" if point else ""
            tags = "".join(f"-{AXIS_TAGS[axis]}{value!r}" for axis, value in point)
            figure = occupancy_against_capacity(rows, title=f"{s.name}, {drivers} drivers{label}")
            files += save(figure, result_dir / f"occupancy-n{drivers}{tags}.png")
    return Analysis(occupancy=occupancy, equilibria=equilibria, alignment=aligned, files=tuple(files))


def _written_by_this_tool(config: Path) -> bool:
    try:
        return config.read_text(encoding="utf-8", errors="replace").startswith(CONFIG_HEADER)
    except OSError:
        return False


def _rows_at(frame: pd.DataFrame, keys: list[str], values: tuple) -> pd.DataFrame:
    """The rows whose ``keys`` columns equal ``values`` (all of them for no keys)."""
    mask = np.ones(len(frame), dtype=bool)
    for key, value in zip(keys, values):
        mask &= (frame[key] == value).to_numpy()
    return frame[mask]


def _occupancy_rows(episodes: pd.DataFrame, capacity, weight, optimum_occupancy) -> list[dict]:
    from quicr_traffic.tables import training_rows

    episodes = training_rows(episodes)
    columns = [f"k_{j}" for j in range(capacity.size)]
    rows = []
    for (model, algorithm), group in episodes.groupby(["model", "algorithm"], sort=True):
        n_episodes = int(group["episode"].max()) + 1
        cutoff = n_episodes - max(1, int(round(FINAL_FRACTION * n_episodes)))
        final = group[group["episode"] >= cutoff].groupby("seed")[columns].mean().mean()
        for j, column in enumerate(columns):
            rows.append({
                "model": model, "algorithm": algorithm, "drivers": int(group["drivers"].iloc[0]), "road": j,
                "weight": weight[j], "capacity": capacity[j], "final_k": float(final[column]),
                "final_k_over_capacity": float(final[column]) / capacity[j], "optimum_k": int(optimum_occupancy[j]),
            })
    return rows


def report_text(analysis: Analysis) -> str:
    """A short plain-text summary for the terminal."""
    lines = []
    axes = axis_columns(analysis.equilibria)
    for values, group in analysis.equilibria.groupby(["drivers", *axes], sort=True):
        drivers, point = values[0], tuple(zip(axes, values[1:]))
        label = f" ({point_label(point)})" if point else ""
        lines.append(f"{drivers} drivers{label}: equilibria of each reward game ({int(group['starts'].iloc[0])} random starts)")
        lines.append(f"  {'scheme':<11} {'learner':<11} {'distinct':>8} {'worst G/G*':>11} {'PoA':>7} {'learned G/G*':>13}")
        for _, row in group.iterrows():
            lines.append(
                f"  {row['scheme']:<11} {row['learner']:<11} {row['distinct_equilibria']:>8} "
                f"{row['worst_G_over_G_star']:>11.3f} {row['price_of_anarchy']:>7.3f} "
                + (f"{row['learned_final_G_over_G_star']:>13.3f}" if pd.notna(row['learned_final_G_over_G_star'])
                   else f"{'not run':>13}")
            )
        if bool(group["reachable_bound"].iloc[0]):
            lines.append("  (horizon < m - 1: not every road is reachable, so these equilibria are a bound)")
        aligned = _rows_at(analysis.alignment, ["drivers", *axes], values)
        lines.append("  alignment / sensitivity per scheme and policy:")
        for _, row in aligned.iterrows():
            lines.append(f"    {row['policy']:<10} {row['scheme']:<11} alignment {row['alignment']:.3f}  "
                         f"sensitivity {row['sensitivity']:.3f}")
    lines.append("written: " + ", ".join(str(p) for p in analysis.files))
    return "\n".join(lines)
