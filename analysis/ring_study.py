"""The ring study: learners on the congestible SUMO ring, judged on SUMO-measured flow.

    python -m analysis.ring_study                       # the budget stated in the section; inserts it into REPORT.md
    python -m analysis.ring_study --quick --out DIR     # minutes; writes DIR/data/ring/ring_section.md only

It runs on its own (the whole report takes ~24 minutes) and writes one section of
``analysis/REPORT.md``, between the markers ``<!-- ring-study:start -->`` and
``<!-- ring-study:end -->`` (replaced if present, else put before the Tragedy section), plus
its figures in ``analysis/figures/ring_*.png``. Parts:

1. learning on the ring at 50 and 500 drivers: the four learners and
   ``per_driver``, trained on the calibrated table, judged by model ``G/G*`` and
   by SUMO's measured utility over the measured optimum;
2. model against SUMO: ``model_utility`` vs ``measured_utility`` over random
   allocations (placed, no lane changes; spread to concentrated), learned ones
   (the learners' final episodes, with their lane changes) and the optimum;
3. the Tragedy of the Commons in real speeds: the selfish game's equilibria from
   the calibrated table (best-response dynamics), placed in SUMO, against the
   measured optimum: the placed DP optimum over each equilibrium, measured in SUMO;
4. refused lane changes against density, per learner;
5. the highway (``highway9``, free flow) and the ring side by side: density per
   lane, mean speed spread over the lanes and all on one lane, and per learner
   G/G*, measured/measured optimum and mean speed.

The headline comparisons (QUICR against each rival) are paired by seed
(:func:`quicr_traffic.stats.paired_comparison`: sign-flip test and bootstrap CI).

Runs go through :func:`quicr_traffic.study.run_study` into ``--data`` (resumable).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.markers import insert_between
from analysis.outline import subtitle, title

ROOT = Path(__file__).resolve().parents[1]
ALGORITHMS = ("q", "local", "quicr", "dl", "per_driver")
#: The ring's congestion aim: a lane with every driver on it drives at most this share of its free speed.
CONGESTED = 0.5
START, END = "<!-- ring-study:start -->", "<!-- ring-study:end -->"


@dataclass(frozen=True)
class Budget:
    """What the study runs: seeds x episodes per driver count, and the SUMO measurements."""

    runs: dict[int, tuple[int, int]]
    """drivers -> (seeds, episodes) of the learning runs."""
    random_allocations: dict[int, int]
    """drivers -> random allocations measured for model-vs-SUMO."""
    measure_seeds: int = 2
    """SUMO seeds per measured random allocation."""
    equilibrium_starts: int = 16
    """Random starts of the best-response dynamics."""
    highway: tuple[int, int] = (2, 300)
    """(seeds, episodes) of the ``sumo_highway`` runs (50 drivers) set beside the ring."""


#: The issue's budget for the learning runs: at least this many seeds x episodes.
ASKED = (10, 2000)
# 50 drivers: 14 seeds, not 10, so that the exact sign-flip test's floor 2/2^14 = 1.2e-4 lies below what Holm's
# correction over the verdict table keeps (p <= 0.00018); at 10 seeds the floor 2/2^10 = 0.002 does not (fixed by
# that arithmetic before the 4 new seeds ran; seeds 0-9 are reused bit for bit, trial i's streams depend on (seed, i)).
# 500 drivers: a ring episode costs ~10x a 50-driver one, so 10 x 2000 there (~9 core-hours) is out of reach.
FULL = Budget(runs={50: (14, 2000), 500: (10, 150)}, random_allocations={50: 40, 500: 20})
QUICK = Budget(runs={50: (1, 10), 500: (1, 2)}, random_allocations={50: 6, 500: 2}, measure_seeds=1,
               equilibrium_starts=4, highway=(1, 5))


def scenario_for(drivers: int, seeds: int, episodes: int):
    """The shipped ring scenario for ``drivers`` with the study's algorithms and budget."""
    from quicr_traffic import scenario as scenario_io

    base = scenario_io.builtin("sumo_ring" if drivers == 50 else "sumo_ring_scaling")
    s = scenario_io.with_overrides(base, seeds=seeds, episodes=episodes, drivers=(drivers,), algorithms=ALGORITHMS)
    return replace(s, name=f"ring-study-n{drivers}")


def highway_scenario(seeds: int, episodes: int, drivers: int = 50):
    """The shipped ``sumo_highway`` (highway9) with the study's algorithms and budget."""
    from quicr_traffic import scenario as scenario_io

    s = scenario_io.with_overrides(scenario_io.builtin("sumo_highway"), seeds=seeds, episodes=episodes,
                                   drivers=(drivers,), algorithms=ALGORITHMS)
    return replace(s, name=f"ring-study-highway-n{drivers}")


# --------------------------------------------------------------------------- SUMO measurements


def random_allocations(drivers: int, roads: int, count: int, rng: np.random.Generator) -> np.ndarray:
    """Allocations from spread to concentrated: Dirichlet shares of concentration 0.1 ... 10, multinomial counts."""
    alphas = np.geomspace(0.1, 10.0, 5)
    out = [rng.multinomial(drivers, rng.dirichlet(np.full(roads, alphas[i % alphas.size]))) for i in range(count)]
    return np.asarray(out, dtype=np.int64)


def measure_many(s, drivers: int, allocations: np.ndarray, seeds: list[int]) -> np.ndarray:
    """SUMO's measured utility of each allocation (mean over ``seeds``), shape ``(len(allocations),)``."""
    from quicr_traffic.sumo.measure import measure_allocation
    from quicr_traffic.sumo.ring import SumoRing
    weight = np.asarray(s.roads.weight)
    with SumoRing(s.sumo.config(drivers), roads=len(weight), drivers=drivers, seed=1) as ring:
        return np.array([
            measure_allocation(ring, occ, horizon=s.episode.horizon, weight=weight, seeds=seeds)[0] for occ in allocations
        ])


def equilibria(s, drivers: int, starts: int, rng: np.random.Generator) -> pd.DataFrame:
    """Distinct pure equilibria of the selfish game on the calibrated table, from random starts."""
    from quicr_traffic.equilibrium import best_response_dynamics, random_occupancy

    roads = s.problem(drivers).roads
    cap, wts = roads.arrays()
    speed = np.asarray(roads.speed)
    found = {}
    for _ in range(starts):
        eq = best_response_dynamics(random_occupancy(drivers, cap.size, rng), cap, wts, speed=speed)
        found.setdefault(tuple(eq.occupancy.tolist()), eq.value)
    return pd.DataFrame([{"occupancy": k, "model_utility": v} for k, v in found.items()])


def free_and_loaded(s, drivers: int, seeds: list[int]) -> dict[str, float]:
    """Mean speed (m/s, odometer over simulated time) of the drivers on lane 2 (30 m/s) in one
    episode without lane changes, mean over ``seeds``: with the drivers spread evenly over the
    lanes (``spread``: about n / 9 on lane 2) and with all of them on lane 2 (``one lane``)."""
    from quicr_traffic.errors import ConfigError
    from quicr_traffic.sumo.training import open_backend

    m = len(s.roads.weight)
    out = {}
    with open_backend(s, roads=m, drivers=drivers, seed=1) as backend:
        api = backend.sumo
        for label, lanes in (("spread", np.arange(drivers) % m), ("one lane", np.full(drivers, 2))):
            speeds = []
            for seed in seeds:
                try:
                    backend.reset(lanes, episode_seed=seed)
                except ConfigError:  # the highway's start region cannot hold them on one lane
                    break
                for _ in range(s.episode.horizon):
                    backend.step(lanes)
                elapsed = api.simulation.getTime()
                speeds += [api.vehicle.getDistance(v) / elapsed for v, lane in zip(backend.agent_ids, lanes) if lane == 2]
            out[label] = float(np.mean(speeds)) if speeds else math.nan
    return out


def per_seed_final(episodes: pd.DataFrame) -> pd.DataFrame:
    """Per (algorithm, seed), the mean over the last 10 % of training episodes of model G/G*
    (``performance``), measured / measured optimum (``measured``, NaN off the ring) and ``mean_speed``."""
    from quicr_traffic.tables import training_rows

    rows = training_rows(episodes)
    n = int(rows["episode"].max()) + 1
    last = rows[rows["episode"] >= n - max(1, int(round(0.1 * n)))]
    measured = last["measured_utility"] / last["measured_optimum"] if "measured_utility" in last else np.nan
    last = last.assign(measured=measured)
    return last.groupby(["algorithm", "seed"])[["performance", "measured", "mean_speed"]].mean()


def paired_table(learning: dict) -> pd.DataFrame:
    """QUICR against each rival, paired by seed: n, means, mean difference, 95 % bootstrap CI, sign-flip p."""
    from quicr_traffic.stats import paired_comparison

    rows = []
    for drivers, (episodes, _, _) in learning.items():
        finals = per_seed_final(episodes)
        for metric, label in (("measured", "measured / measured*"), ("performance", "model G/G*")):
            wide = finals[metric].unstack("algorithm")
            for rival in (a for a in ALGORITHMS if a != "quicr" and a in wide):
                pair = wide[["quicr", rival]].dropna()
                if len(pair) < 2:
                    continue
                c = paired_comparison(pair["quicr"].to_numpy(), pair[rival].to_numpy(),
                                      rng=np.random.default_rng(drivers))
                rows.append({"drivers": drivers, "score": label, "QUICR vs": rival, "n (seeds)": c.n,
                             "QUICR": c.mean_a, "rival": c.mean_b, "QUICR − rival": c.difference,
                             "95 % CI": f"[{c.ci[0]:+.3f}, {c.ci[1]:+.3f}]", "p (sign-flip)": c.p_value})
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- the study


def run(budget: Budget, data: Path, workers: int | None) -> dict:
    """Run (or resume) every part; returns the tables the section is written from."""
    from quicr_traffic.optimum import optimal_allocation
    from quicr_traffic.study import run_study
    from quicr_traffic.sumo.measure import measure_seeds
    from quicr_traffic.sumo.ring import read_ring

    results: dict = {"learning": {}, "model_vs_sumo": [], "tragedy": [], "timing": {}, "networks": []}
    rng = np.random.default_rng(20260913)
    # The highway beside the ring: its own learning runs (50 drivers) ...
    s_hw = highway_scenario(*budget.highway)
    started = time.perf_counter()
    study = run_study(s_hw, data / "highway_n50", workers=workers, plots=False, progress=True)
    if study.failed:
        raise SystemExit(f"ring study: {study.failed} highway runs failed; see {data / 'highway_n50' / 'failures.csv'}")
    results["highway"] = (study.episodes, study.summary, s_hw)
    timing_file = data / "highway_n50" / "timing.json"
    if study.computed or not timing_file.exists():
        timing_file.write_text(json.dumps({"learning_s": time.perf_counter() - started, "computed": study.computed}))
    results["timing"]["highway"] = json.loads(timing_file.read_text()) | {"seeds": budget.highway[0],
                                                                         "episodes": budget.highway[1]}
    for drivers, (seeds, episodes) in budget.runs.items():
        s = scenario_for(drivers, seeds, episodes)
        started = time.perf_counter()
        study = run_study(s, data / f"n{drivers}", workers=workers, plots=False, progress=True)
        if study.failed:
            raise SystemExit(f"ring study: {study.failed} runs failed; see {data / f'n{drivers}' / 'failures.csv'}")
        timing_file = data / f"n{drivers}" / "timing.json"
        if study.computed or not timing_file.exists():
            # Only a run that computed everything says how long the learning takes.
            timing_file.write_text(json.dumps({"learning_s": time.perf_counter() - started, "computed": study.computed,
                                               "complete": study.skipped == 0}))
        results["timing"][drivers] = json.loads(timing_file.read_text()) | {"seeds": seeds, "episodes": episodes}
        results["learning"][drivers] = (study.episodes, study.summary, s)

        started = time.perf_counter()
        roads = s.problem(drivers).roads
        cap, wts = roads.arrays()
        speed = np.asarray(roads.speed)
        best = optimal_allocation(drivers, cap, wts, speed=speed)
        allocs = random_allocations(drivers, cap.size, budget.random_allocations[drivers], rng)
        eqs = equilibria(s, drivers, budget.equilibrium_starts, rng)
        eq_allocs = np.array([list(k) for k in eqs["occupancy"]], dtype=np.int64)
        seeds_measure = measure_seeds(s.learning.seed, budget.measure_seeds)
        results["measure_seeds"] = seeds_measure
        # The DP optimum is measured again on the equilibria's own SUMO seeds, so that the two are compared on the
        # same seeds; the learners' scores keep the study's normaliser (its own seeds, in every episode).
        optimum_row = np.asarray(best.occupancy, dtype=np.int64)[None, :]
        measured = measure_many(s, drivers, np.concatenate([allocs, eq_allocs, optimum_row]), seeds_measure)
        optimum_measured = float(study.episodes["measured_optimum"].iloc[0])
        optimum_same_seeds = float(measured[-1])
        for occ, value in zip(allocs, measured[: len(allocs)]):
            results["model_vs_sumo"].append({"drivers": drivers, "kind": "random", "model": float(roads.utility(occ)),
                                             "measured": float(value)})
        last = study.episodes[study.episodes["episode"] >= episodes - max(1, round(0.1 * episodes))]
        for _, row in last.iterrows():
            results["model_vs_sumo"].append({"drivers": drivers, "kind": "learned", "model": row["model_utility"],
                                             "measured": row["measured_utility"], "algorithm": row["algorithm"],
                                             "requested": row["requested_shifts"]})
        results["model_vs_sumo"].append({"drivers": drivers, "kind": "optimal", "model": best.value,
                                         "measured": optimum_measured})
        results["tragedy"].append({
            "drivers": drivers, "allocation": "DP optimum", "occupancy": " ".join(map(str, best.occupancy)),
            "model G": best.value, "G*": best.value, "model PoA": 1.0, "measured": optimum_same_seeds,
            "measured optimum": optimum_same_seeds, "measured PoA": 1.0,
        })
        for (occ, model), value in zip(zip(eq_allocs, eqs["model_utility"]), measured[len(allocs):-1]):
            results["tragedy"].append({
                "drivers": drivers, "allocation": "selfish equilibrium", "occupancy": " ".join(map(str, occ)),
                "model G": model, "G*": best.value,
                "model PoA": best.value / model, "measured": float(value), "measured optimum": optimum_same_seeds,
                "measured PoA": optimum_same_seeds / float(value),
            })
        # ... and both networks' speeds spread over the lanes and all on one lane.
        ring_info = read_ring(s.sumo.network_path(drivers))
        for network, scen in (("ring", s), ("highway9", highway_scenario(1, 1, drivers))):
            speeds = free_and_loaded(scen, drivers, seeds_measure)
            metres = ring_info.lap if network == "ring" else scen.sumo.start_region
            results["networks"].append({"network": network, "drivers": drivers, "metres": metres,
                                        "spread": speeds["spread"], "one lane": speeds["one lane"]})
        results["timing"][drivers]["measure_s"] = time.perf_counter() - started
    if 50 in budget.runs:
        from analysis import ring_selfish

        results["coupling"] = lane_coupling(results["learning"][50][2], budget.measure_seeds)
        # Seconds of model-only runs: why per_driver leads QUICR on the model's objective (quick: 2 x 200).
        results["selfish"] = ring_selfish.run(data / "selfish", quick=budget is QUICK, workers=workers)
    return results


def lane_coupling(s, seeds: int) -> dict[str, float]:
    """Mean speed of 11 vehicles on lane 2 (30 m/s) of the 50-driver ring, with 10 more on
    lane 1 (its right), on lane 3 (its left, 12 m/s) or on lane 5 (not adjacent)."""
    from quicr_traffic.sumo.measure import measure_allocation, measure_seeds
    from quicr_traffic.sumo.ring import SumoRing
    config = s.sumo.config(50)
    only_lane_2 = np.eye(len(s.roads.weight))[2]
    out = {}
    with SumoRing(config, roads=len(only_lane_2), drivers=21, seed=1) as ring:
        for label, other in (("right (lane 1)", 1), ("left (lane 3)", 3), ("lane 5", 5)):
            occ = np.zeros(len(only_lane_2), dtype=np.int64)
            occ[2], occ[other] = 11, 10
            flow, _ = measure_allocation(ring, occ, horizon=s.episode.horizon, weight=only_lane_2,
                                         seeds=measure_seeds(s.learning.seed, seeds))
            out[label] = flow / 11
    return out


# --------------------------------------------------------------------------- the section


def _fig_measured_curves(learning: dict):
    from quicr_traffic import plots

    frames = [plots.measured_performance(ep) for ep, _, _ in learning.values()]
    return plots.learning_curves(pd.concat(frames), ylabel="measured / measured optimum",
                                 title="SUMO ring: SUMO-measured utility over the measured optimum")


def _fig_model_vs_sumo(pairs: pd.DataFrame):
    from analysis.canvas import pyplot as _pyplot

    plt = _pyplot()
    counts = sorted(pairs["drivers"].unique())
    fig, axes = plt.subplots(1, len(counts), figsize=(5.2 * len(counts), 4.4), squeeze=False)
    styles = {"random": ("#7f7f7f", "o"), "learned": ("#2ca02c", "."), "optimal": ("#d62728", "*")}
    for ax, n in zip(axes.flat, counts):
        rows = pairs[pairs["drivers"] == n]
        for kind, (color, marker) in styles.items():
            sel = rows[rows["kind"] == kind]
            ax.scatter(sel["model"], sel["measured"], color=color, marker=marker, s=60 if kind == "optimal" else 14,
                       label=kind, alpha=0.7)
        lo, hi = rows[["model", "measured"]].min().min(), rows[["model", "measured"]].max().max()
        ax.plot([lo, hi], [lo, hi], color="black", lw=0.8, ls="--")
        ax.set_title(f"{n} drivers")
        ax.set_xlabel("model G (calibrated table)")
        ax.set_ylabel("SUMO-measured utility")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _fig_refused(refused: pd.DataFrame):
    from quicr_traffic.plots import COLORS, LABELS
    from analysis.canvas import pyplot as _pyplot

    plt = _pyplot()
    counts = sorted(refused["drivers"].unique())
    fig, axes = plt.subplots(1, len(counts), figsize=(5.2 * len(counts), 4.0), squeeze=False)
    for ax, n in zip(axes.flat, counts):
        rows = refused[refused["drivers"] == n]
        for algorithm, sel in rows.groupby("algorithm"):
            ax.scatter(sel["density"], sel["refused"], s=5, alpha=0.35, color=COLORS.get(algorithm),
                       label=LABELS.get(algorithm, algorithm))
        ax.set_title(f"{n} drivers")
        ax.set_xlabel("density a driver ends in (vehicles per km of its lane)")
        ax.set_ylabel("refused share of requested lane changes")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, markerscale=3)
    fig.tight_layout()
    return fig


def refused_table(learning: dict) -> pd.DataFrame:
    """Per episode: refused share of requested changes and the density drivers end in."""
    rows = []
    for drivers, (episodes, _, s) in learning.items():
        from quicr_traffic.sumo.ring import read_ring

        lap = read_ring(s.sumo.network_path(drivers)).lap
        k = episodes[[c for c in episodes.columns if c.startswith("k_")]].to_numpy(dtype=float)
        density = (k**2).sum(axis=1) / drivers / lap * 1000.0
        req = episodes["requested_shifts"].to_numpy(dtype=float)
        refused = np.where(req > 0, 1.0 - episodes["completed_shifts"] / np.maximum(req, 1), np.nan)
        rows.append(pd.DataFrame({"drivers": drivers, "algorithm": episodes["algorithm"], "episode": episodes["episode"],
                                  "density": density, "refused": refused,
                                  "measured_perf": episodes["measured_utility"] / episodes["measured_optimum"]}))
    return pd.concat(rows, ignore_index=True)


def _corr(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.corrcoef(a, b)[0, 1]) if a.size > 2 and a.std() > 0 and b.std() > 0 else math.nan


def write_section(results: dict, budget: Budget, figures: Path, quick: bool) -> str:
    """The section's Markdown; figures go to ``figures``."""
    from analysis import curves
    from analysis.text import QUICK_DPI, markdown_table, p_floor
    from quicr_traffic import plots

    dpi = QUICK_DPI if quick else plots.SAVE_DPI
    figures.mkdir(parents=True, exist_ok=True)
    learning = results["learning"]
    lines = [START, subtitle("ring", "Real traffic on a congestible SUMO ring"), ""]
    budget_text = "; ".join(f"{n} drivers: {seeds} seed(s) × {episodes} episodes"
                            for n, (seeds, episodes) in budget.runs.items())
    lines += [
        "On the highway above, 50 vehicles on 9 lanes × 8 km are in free flow (measured below, in *The highway and the "
        "ring side by side*). Here the road is a closed 9-lane SUMO ring with 10 m of lane per driver "
        "(`networks/ring9_n{N}.net.xml`, lane limits 12/20/30 m/s for the weights 1/5/10), and the road utility is "
        "`f_j(k) = w_j · k · v̂_j(k)` with `v̂_j` SUMO's own lane speeds "
        "(`networks/ring9_n50_calibration.csv` at 50 drivers, `networks/ring9_calibration.csv` for every ring; how "
        "they were made: `networks/README.md`). "
        "The learners learn from that table (a counterfactual such as QUICR's `G(k) − G(k − e_j)` needs a model); "
        "they are **judged** on SUMO-measured utility `Σ_j w_j Σ_{i on j} v_i` over the final decision interval, "
        "divided by the DP optimum's allocation placed on the ring and measured (4 SUMO seeds).",
        "",
        f"**What was run** (`python -m analysis.ring_study{' --quick' if quick else ''}`): {budget_text}; "
        "algorithms q, local, quicr, dl, per_driver; beside them the highway (`sumo_highway`, 50 drivers): "
        f"{budget.highway[0]} seed(s) × {budget.highway[1]} episodes.",
        "",
    ]
    left_out = [n for n in FULL.runs if n not in budget.runs]
    if left_out and not quick:
        lines += ["Not run for this version of the section: "
                  + ", ".join(f"the {n}-driver ring ({FULL.runs[n][0]} seeds × {FULL.runs[n][1]} episodes in the full "
                              "budget)" for n in left_out)
                  + f" (`python -m analysis.ring_study --drivers {' '.join(map(str, FULL.runs))}` adds it).", ""]
    short = {n: r for n, r in budget.runs.items() if r[0] < ASKED[0] or r[1] < ASKED[1]}
    if short:
        lines += [
            "Below rule 1's ≥ 10 seeds × 2000 episodes at "
            + " and ".join(f"{n} drivers" for n in short)
            + ": at this run's pace the asked budget would take "
            + " and ".join(
                f"{ASKED[0] * ASKED[1] / (seeds * episodes) * results['timing'][n]['learning_s'] / 3600:.1f} hours "
                f"at {n} drivers (this run's {results['timing'][n]['learning_s'] / 60:.0f} minutes of wall time × "
                f"{ASKED[0] * ASKED[1] / (seeds * episodes):.0f})" for n, (seeds, episodes) in short.items())
            + " on this shared 2-core machine, so those learning curves are shorter, and rule 1 gives their claims no "
            "verdict (the paired tests describe them).", ""]
    for name, alt, what in (("ring_fundamental_diagram_50.png", "the 50-driver ring",
                             "`quicr-traffic calibrate sumo_ring` (50 drivers, 3 seeds; `networks/ring9_n50_calibration.csv`)"),
                            ("ring_fundamental_diagram_scaling.png", "every ring size",
                             f"`networks/ring9_calibration.csv` (every ring, {_seed_counts()} SUMO seeds per driver count)"),
                            ("ring_fundamental_diagram_single.png", "the 50-driver ring, single-step timing",
                             "`quicr-traffic calibrate sumo_ring_single` (the 50-driver ring in the single-step timing: one "
                             "60 s interval from a standing start; `networks/ring9_single_calibration.csv`)")):
        if (figures / name).exists():
            lines += [f"![SUMO fundamental diagram per lane, {alt}](figures/{name})", "",
                      f"*The calibration, {what}: per lane, mean speed against density (left) and flow against "
                      "density (right, in the unit its axis names); dots: SUMO's samples of settled intervals, lines: "
                      "the isotonic fit v̂ that the learners' utility uses; the legend gives each lane's speed limit "
                      "and the R² of its fitted speed. The image is the one `quicr-traffic calibrate` drew when the "
                      "calibration ran (the samples are not kept in the repository, so it is not redrawn here).*", ""]

    # 1. learning
    rows = []
    for drivers, (episodes, summary, _) in learning.items():
        ref = refused_table({drivers: learning[drivers]})
        n_episodes = int(episodes["episode"].max()) + 1
        last = episodes[episodes["episode"] >= n_episodes - max(1, round(0.1 * n_episodes))]
        for _, r in summary.iterrows():
            mine = episodes[episodes["algorithm"] == r["algorithm"]]
            lm = last[last["algorithm"] == r["algorithm"]]
            rows.append({
                "drivers": drivers, "algorithm": r["algorithm"],
                "model G/G*": f"{r['final_performance_mean']:.3f} ± {r['final_performance_std']:.3f}",
                "measured/measured*": f"{r['final_measured_mean']:.3f} ± {r['final_measured_std']:.3f}",
                "measured_mean": r["final_measured_mean"],
                "mean speed (m/s)": lm["mean_speed"].mean(),
                "refused changes": float(np.nanmean(ref[ref["algorithm"] == r["algorithm"]]["refused"])),
                "collisions": int(mine["collisions"].sum()),
            })
    table = pd.DataFrame(rows)
    plots.save(_fig_measured_curves(learning), figures / "ring_measured_curves.png", dpi=dpi)
    lines += ["#### Learning on the ring, judged by SUMO", "",
              "![measured curves](figures/ring_measured_curves.png)", "",
              "*SUMO-measured utility over the measured optimum, mean ± σ over seeds.*", "",
              "Final values: mean ± σ over seeds of the last 10 % of episodes.", "",
              markdown_table(table.drop(columns=["measured_mean"])), ""]
    paired = paired_table(learning)
    # Rule 1 withholds the quick budget's verdicts (one seed, a few episodes). Full mode keeps the
    # verdicts it printed before; rule 1 for its 500-driver runs is the ring's rebuild (issue 22, M1).
    # Rule 1 in full mode too: the 500-driver ring's 10 x 150 episodes are below the budget.
    judged = {n: curves.enough(seeds, episodes, ASKED[1]) for n, (seeds, episodes) in budget.runs.items()}
    lines += ["Paired by seed (trial i of every learner sees the same start lanes, draws and SUMO seeds): QUICR's "
              "per-seed final score minus each rival's, the mean difference with its 95 % percentile-bootstrap CI "
              f"and the two-sided sign-flip test ({p_floor(min(s for s, _ in budget.runs.values()))}) — "
              "`quicr_traffic.stats.paired_comparison`.", ""]
    if not paired.empty:
        lines += [markdown_table(paired), ""]
    lines += claim_rows(paired, judged, budget, results.get("selfish"), pd.DataFrame(results["tragedy"]), learning)
    lines.append("")

    # 2. model vs SUMO
    pairs = pd.DataFrame(results["model_vs_sumo"])
    plots.save(_fig_model_vs_sumo(pairs), figures / "ring_model_vs_sumo.png", dpi=dpi)
    stats = []
    for (drivers, kind), sel in list(pairs.groupby(["drivers", "kind"])) + [((d, "all"), g) for d, g in pairs.groupby("drivers")]:
        err = (sel["measured"] - sel["model"]).abs()
        stats.append({"drivers": drivers, "allocations": kind, "count": len(sel),
                      "correlation": _corr(sel["model"], sel["measured"]),
                      "MAE": float(err.mean()), "MAE / mean measured": float(err.mean() / sel["measured"].mean()),
                      "mean(measured − model)": float((sel["measured"] - sel["model"]).mean())})
    stats = pd.DataFrame(stats).sort_values(["drivers", "allocations"])
    lines += ["#### The model against SUMO", "",
              "![model vs SUMO](figures/ring_model_vs_sumo.png)", "",
              "*Model G of the final counts against SUMO's measured utility. Random: allocations from spread to "
              "concentrated (Dirichlet shares), placed with no lane changes, "
              f"{budget.measure_seeds} SUMO seeds each; learned: the learners' final 10 % of episodes (with their lane "
              "changes); optimal: the DP optimum.*", "",
              markdown_table(stats), ""]
    for drivers in learning:
        allr = stats[(stats["drivers"] == drivers) & (stats["allocations"] == "all")].iloc[0]
        rand = stats[(stats["drivers"] == drivers) & (stats["allocations"] == "random")].iloc[0]
        mine = pairs[(pairs["drivers"] == drivers) & (pairs["kind"] == "learned")]
        gap = (mine["measured"] - mine["model"]) / mine["model"]
        per_algo = gap.groupby(mine["algorithm"]).mean()
        lines.append(
            f"- **{drivers} drivers: correlation {allr['correlation']:.3f} over all allocations "
            f"({'meets' if allr['correlation'] >= 0.9 else 'misses'} the 0.9 aim), relative MAE "
            f"{allr['MAE / mean measured']:.1%}.** Placed allocations (no lane changes, what the calibration "
            f"measured): correlation {rand['correlation']:.3f}, relative MAE {rand['MAE / mean measured']:.1%}"
            + (" (closer than over all allocations). " if rand["MAE / mean measured"] < allr["MAE / mean measured"] else ". ")
            + 
            f"In the learners' final episodes SUMO measured {gap.mean():+.1%} against the model on average "
            f"(per learner: " + ", ".join(f"{a} {v:+.1%}" for a, v in per_algo.items()) + "); the learned policies "
            f"still request {mine['requested'].mean():.0f} lane changes per episode of {drivers} drivers × 8 decisions, "
            f"and the correlation of the relative gap with requested changes is {_corr(mine['requested'], gap):+.2f}"
            + (" (more changes, a larger shortfall. Conjecture (this report's, not tested here): changes up to the final "
               "interval disturb the lanes' flow, which the per-lane model does not see)." if _corr(mine["requested"], gap) <= -0.3 else
               " (|r| < 0.3 or positive: the shortfall does not grow with the number of changes).")
        )
    lines.append("")

    # 3. tragedy
    trag = pd.DataFrame(results["tragedy"])
    # Measured, the DP optimum's placement can score below an equilibrium: the ratio is then below 1 and is no
    # price of anarchy (whose optimum is the true one), so it is named for what it is.
    ratio = "placed DP optimum / equilibrium, measured"
    lines += ["#### The Tragedy of the Commons in real speeds", "",
              "The selfish game pays each driver its own weighted speed `w_j v̂_j(k_j)` (the `per_driver` reward). "
              f"Its pure equilibria come from best-response dynamics on the calibrated table ({budget.equilibrium_starts} "
              "random starts); each distinct one is placed on the ring and measured, and the DP optimum with it on the same "
              f"{budget.measure_seeds} SUMO seed(s) (the learners' normaliser above is the optimum measured on the study's "
              "own seeds).", "",
              markdown_table(trag.rename(columns={"measured PoA": ratio})), "",
              "*model PoA*: the model optimum G* over the equilibrium's model G (a price of anarchy of the model's game). "
              f"*{ratio}*: SUMO's measured utility of the placed DP optimum over the equilibrium's; below 1 the "
              "equilibrium measures more, so the model's optimum is not SUMO's and the ratio is no price of anarchy.", ""]
    for drivers in learning:
        sel = trag[(trag["drivers"] == drivers) & (trag["allocation"] != "DP optimum")]
        if sel.empty:
            continue
        worst = sel.loc[sel["measured PoA"].idxmax()]
        t = table[table["drivers"] == drivers].set_index("algorithm")["measured_mean"]
        text = (
            f"- **{drivers} drivers: {ratio} {worst['measured PoA']:.3f}** (model PoA "
            f"{worst['model PoA']:.3f}): the selfish equilibrium with the highest ratio measures {1 / worst['measured PoA']:.3f} "
            f"of the placed DP optimum, against learned QUICR {t.get('quicr', math.nan):.3f}, Local Q "
            f"{t.get('local', math.nan):.3f} and per_driver {t.get('per_driver', math.nan):.3f}."
        )
        if worst["measured PoA"] < 1:
            text += " **Below 1: the model's optimum is not SUMO's optimum.**"
            coupling = results.get("coupling") if drivers == min(learning) else None
            if coupling:
                # Only where the coupling was measured (the smallest ring); elsewhere it is not claimed.
                text += (
                    " Measured beside the equilibrium: lanes are coupled. 11 vehicles on lane 2 (30 m/s) "
                    "drive " + ", ".join(f"{v:.1f} m/s with 10 vehicles on {k}" for k, v in coupling.items())
                    + " (ring of 500 m; 8 intervals, mean over the last), which a per-lane table v̂_j(k_j) cannot "
                    "represent. Conjecture (this report's, not tested here): that coupling is one reason the model's "
                    "optimum is not SUMO's."
                )
            else:
                text += f" Lane coupling was not measured at {drivers} drivers, so no reason is given here."
        lines.append(text)
    lines.append("")

    # 4. refused changes
    refused = refused_table(learning)
    plots.save(_fig_refused(refused.dropna(subset=["refused"])), figures / "ring_refused.png", dpi=dpi)
    lines += ["#### Refused lane changes against density", "",
              "![refused](figures/ring_refused.png)", "",
              "*Per episode: the share of requested lane changes SUMO did not complete within the decision interval, "
              "against the mean density of the lanes the drivers end on.*", ""]
    for drivers in learning:
        sel = refused[(refused["drivers"] == drivers)].dropna(subset=["refused"])
        per = sel.groupby("algorithm").apply(
            lambda g: pd.Series({"refused": g["refused"].mean(), "corr(refused, measured)": _corr(g["refused"], g["measured_perf"])}),
            include_groups=False)
        lines.append(
            f"- **{drivers} drivers:** correlation of refused share with end density {_corr(sel['density'], sel['refused']):.3f}; "
            "per learner, mean refused share and its correlation with the episode's measured performance: "
            + ", ".join(f"{a} {r['refused']:.1%} ({r['corr(refused, measured)']:+.2f})" for a, r in per.iterrows()) + "."
        )
    lines.append("")
    lines += ["- At the densities the learners produce, SUMO completed "
              + ", ".join(f"{1 - np.nanmean(refused[refused['drivers'] == n]['refused']):.1%} of the requested changes "
                          f"at {n} drivers" for n in learning)
              + " (a change is requested with a 5 s duration within a 10 s interval). "
              + refusal_reading(refused), ""]

    # 5. highway and ring side by side
    lines += side_by_side(results, figures, dpi)

    # verdicts
    fit_path = ROOT / "networks" / "ring9_calibration_fit.csv"
    # The test bed's design aims, not the seed's claims: met or not, by the threshold each names.
    lines += ["#### The test bed's aims, checked", ""]
    if fit_path.exists():
        fit = pd.read_csv(fit_path)
        ratio = (fit["full_lane_speed"] / fit["free_speed"]).max()
        congests = "met" if ratio <= CONGESTED else "not met"
        lines.append(f"- **The ring congests ({congests}; aim: every lane's speed with all drivers on it at most "
                     f"{CONGESTED:.0%} of its one-vehicle speed):** on every lane of every ring the speed with all drivers on it is at "
                     f"most {ratio:.0%} of its one-vehicle speed (`networks/ring9_calibration_fit.csv`); flow rises, "
                     f"peaks and falls (figures above). The isotonic fit has R² {fit['r2_flow'].min():.3f}–"
                     f"{fit['r2_flow'].max():.3f} on flow and {fit['r2_speed'].min():.2f}–{fit['r2_speed'].max():.2f} on "
                     "speed (the speed samples scatter at low load; Conjecture (this report's, not tested here): a "
                     "platoon drives at its slowest driver's desired speed); Underwood's exponential fits speed worse "
                     f"(R² {fit['underwood_r2_speed'].min():.2f}–"
                     f"{fit['underwood_r2_speed'].max():.2f}).")
    lines.append("- **The seed's claims on the ring:** the claim table under *Learning on the ring* above (rule 2 on "
                 "the SUMO-measured score, with QUICR's learned test; rule 1 for the budget).")
    def correlation(drivers: int, kind: str) -> float:
        return float(stats[(stats["drivers"] == drivers) & (stats["allocations"] == kind)]["correlation"].iloc[0])

    every = {n: correlation(n, "all") for n in learning}
    placed = {n: correlation(n, "random") for n in learning}
    word = ("met" if min(every.values()) >= 0.9 else
            "met on placed allocations only" if min(placed.values()) >= 0.9 else "not met")
    lines.append(f"- **The model against SUMO ({word}; aim: correlation ≥ 0.9):** correlation over all allocations "
                 + ", ".join(f"{v:.3f} at {n} drivers" for n, v in every.items())
                 + ", over placed allocations (no lane changes) "
                 + ", ".join(f"{v:.3f}" for v in placed.values())
                 + ", against the 0.9 aim. The normaliser, the DP optimum placed and measured, lies below SUMO's true "
                 "optimum wherever the model's optimum is not SUMO's (the equilibria above measure more), so measured / "
                 "measured* *overstates* performance against SUMO's best and can exceed 1.")
    lines.append("")
    def learned(t: dict) -> str:
        what = f"{t['seeds']} seeds × {t['episodes']} episodes × {len(ALGORITHMS)} algorithms"
        runs = t["seeds"] * len(ALGORITHMS)
        if not t["computed"]:
            return f"learning resumed, not timed ({what})"
        if t["computed"] < runs:  # a resumed study: the time is that of its last part only
            return f"learning resumed; its last part, {t['computed']} of the {runs} runs, took {t['learning_s']:.0f} s ({what})"
        return f"learning {t['learning_s']:.0f} s ({what})"

    timing = "; ".join(f"{n} drivers: {learned(t)}, measurements {t['measure_s']:.0f} s"
                       for n, t in results["timing"].items() if n != "highway")
    timing += (f"; highway, 50 drivers: {learned(results['timing']['highway'])}. A learning time is that of the "
               "process that computed the runs; the machine's 2 cores were shared with other work")
    lines += [f"Wall time on this machine: {timing}.", "", END]
    return "\n".join(lines) + "\n"


def _seed_counts() -> str:
    """How many SUMO seeds the shipped all-rings table used per driver count, e.g. ``3`` or ``2–3``."""
    table = pd.read_csv(ROOT / "networks" / "ring9_calibration.csv", usecols=["drivers", "seeds"])
    counts = table.groupby("drivers")["seeds"].first().map(lambda text: len(str(text).split()))
    low, high = int(counts.min()), int(counts.max())
    return str(low) if low == high else f"{low}–{high}"


#: The seed's claims judged on the ring: QUICR against each of the seed's learners, on SUMO's measured score.
RING_CLAIMS = (("q", "QUICR ends above Q (global reward)"), ("local", "QUICR ends above Local Q"),
               ("dl", "QUICR ends above DL"))
MEASURED = "measured / measured*"


def measured_stats(learning: dict | None) -> dict[int, dict]:
    """Per driver count, each learner's :class:`analysis.curves.CurveStats` on SUMO's measured score (measured /
    measured*, every episode): the curves of the learned test and of rule 1's budget test."""
    from analysis import curves
    from quicr_traffic import plots

    out = {}
    for drivers, (episodes, _, _) in (learning or {}).items():
        scored = plots.measured_performance(episodes)
        if scored is not None:
            out[drivers] = {a: curves.curve_stats(scored, a) for a in ALGORITHMS if a in set(scored["algorithm"])}
    return out


def _floor_note(budget: Budget, judged: dict) -> str:
    """What the exact test's floor at the judged sizes' seeds means for the verdict table's Holm correction: a
    verdict resting on p = 2/2ⁿ can be kept only in a family of at most ALPHA/(2/2ⁿ) tests."""
    from analysis import curves
    from quicr_traffic.stats import EXACT_LIMIT

    seeds = sorted({budget.runs[n][0] for n, ok in judged.items() if ok and budget.runs[n][0] <= EXACT_LIMIT})
    if not seeds:
        return ""
    parts = [f"at {n} seeds the exact sign-flip test cannot print a p below its floor 2/2^{n} = {2 / 2 ** n:.2g}, so "
             f"a verdict resting on it is kept by Holm's correction only in a family of at most "
             f"{int(curves.ALPHA / (2 / 2 ** n))} tests (the verdict table gives the report's family and marks the "
             "verdicts it does not keep)" for n in seeds]
    return "; " + "; ".join(parts)


def claim_rows(paired: pd.DataFrame, judged: dict[int, bool], budget: Budget,
               selfish: dict[str, pd.DataFrame] | None = None, tragedy: pd.DataFrame | None = None,
               learning: dict | None = None) -> list[str]:
    """The ring's claim table (rule 2 on SUMO's measured score, rule 1 per driver count), then per_driver apart.

    per_driver, the selfish learner, is this project's extension, not one of the seed's learners: its
    comparison with QUICR is reported beside the claims, with its effect, and no verdict word. ``tragedy``: the
    Tragedy table's rows (:func:`run`), for how far the normaliser lies below SUMO's optimum. ``learning`` (the
    study's runs) gives each row QUICR's learned test (:func:`analysis.curves.learned_of`, each seed's episode 0
    for the random level: SUMO's score has no exact one; not consistent where QUICR has not learned) and rule 1's
    budget test (:func:`analysis.curves.settle`), whose gains are printed under the table.
    """
    from analysis import curves
    from analysis.text import markdown_table

    rows, extension = [], []
    stats = measured_stats(learning)
    for drivers in sorted(judged):
        words = (curves.word if judged[drivers] else (lambda holds, partly=False: curves.NO_VERDICT))
        seeds, episodes = budget.runs[drivers]
        mine = stats.get(drivers, {})
        quicr = curves.learned_of(mine["quicr"], None, "QUICR") if "quicr" in mine else None
        for rival, claim in RING_CLAIMS + (("per_driver", None),):
            row = paired[(paired["drivers"] == drivers) & (paired["score"] == MEASURED)
                         & (paired["QUICR vs"] == rival)] if not paired.empty else paired
            model = paired[(paired["drivers"] == drivers) & (paired["score"] == "model G/G*")
                           & (paired["QUICR vs"] == rival)] if not paired.empty else paired
            if row.empty:
                evidence, holds = "no paired test (fewer than 2 seeds)", False
            else:
                r = row.iloc[0]
                low = float(r["95 % CI"].strip("[]").split(",")[0])
                holds = bool(r["p (sign-flip)"] < curves.ALPHA and low > 0)
                evidence = (f"QUICR − {rival} = {r['QUICR − rival']:+.3f} (95 % CI {r['95 % CI']}, sign-flip p = "
                            f"{r['p (sign-flip)']:.2g}, n = {r['n (seeds)']})")
                if not model.empty:
                    m = model.iloc[0]
                    evidence += (f"; on the model's G/G*: {m['QUICR − rival']:+.3f} (95 % CI {m['95 % CI']}, "
                                 f"p = {m['p (sign-flip)']:.2g})")
                if claim is not None and quicr is not None and rival in mine:
                    pair = ("quicr", rival)
                    settled, note = curves.settle(lambda f: curves.above(f["quicr"], f[rival])[0],
                                                  {a: mine[a].final for a in pair}, {a: mine[a].half_final for a in pair})
                    outcome = None if settled is None else holds
                    high = float(r["95 % CI"].strip("[]").split(",")[1])
                    contra = bool(r["p (sign-flip)"] < curves.ALPHA and high < 0)
                    holds = curves.favoured(outcome, quicr, contradicted=contra)
                    evidence = ((curves.degenerate_note(outcome, quicr, contradicted=contra) if judged[drivers] else "") + evidence + (f"; {note}" if note else "")
                                + f"; {quicr.text()}")
            if claim is not None and not judged[drivers]:
                # Rule 1's reason first: the budget, not the budget test printed after it.
                short = [f"{episodes} < {ASKED[1]} episodes"] if episodes < ASKED[1] else []
                short += [f"{seeds} < {curves.MIN_SEEDS} seeds"] if seeds < curves.MIN_SEEDS else []
                evidence = (f"no verdict by rule 1: {' and '.join(short) or 'below the budget'} (the budget a verdict "
                            f"needs is {curves.MIN_SEEDS} seeds × {ASKED[1]} episodes); " + evidence)
            if claim is None:
                extension.append({"drivers": drivers, "comparison (this project's extension)": "QUICR against per_driver",
                                  "measured here": evidence})
            else:
                rows.append({"drivers": drivers, "seed's claim": claim, "budget": f"{seeds} seeds × {episodes} episodes",
                             "measured here": evidence, "rule": "2", "verdict": words(holds)})
    lines = ["The seed's claims on the ring, judged on SUMO's measured score (rule 2, with QUICR's learned test; rule 1 "
             f"withholds a verdict below {ASKED[0]} seeds × {ASKED[1]} episodes, and where a still-rising learner's "
             "gain once more would change it)" + _floor_note(budget, judged) + ":", ""]
    if rows:
        lines += [markdown_table(pd.DataFrame(rows)), ""]
        lines += [line for drivers in sorted(stats) for line in
                  (curves.budget_line(stats[drivers], f", SUMO's measured score, {drivers} drivers"), "")]
        beside = beside_verdicts(paired, judged, tragedy)
        lines += [beside, ""] if beside else []
    if extension:
        lines += ["The selfish learner per_driver is this project's extension, not one of the seed's learners; its "
                  "comparison with QUICR, without a verdict word:", "", markdown_table(pd.DataFrame(extension)), ""]
        lines += [selfish_reading(paired), ""]
        if selfish is not None:
            from analysis import ring_selfish

            lines += ring_selfish.reading(selfish)
    return lines


def beside_verdicts(paired: pd.DataFrame, judged: dict[int, bool], tragedy: pd.DataFrame | None) -> str:
    """What the judged rows leave out, per judged driver count: per_driver's lead over QUICR where it is significant,
    and how far the normaliser (the placed DP optimum) lies below an allocation SUMO measures higher.

    A consistent "QUICR ends above" row says nothing of the extension's selfish learner, and measured / measured*
    divides by the placed model optimum: where a selfish equilibrium measures more, SUMO's own optimum is at least
    that much higher, and every score is overstated by at least that factor.
    """
    from analysis import curves

    said = []
    for drivers in (n for n in sorted(judged) if judged[n]):
        parts = []
        ahead = paired[(paired["drivers"] == drivers) & (paired["score"] == MEASURED)
                       & (paired["QUICR vs"] == "per_driver")] if not paired.empty else paired
        if not ahead.empty:
            r = ahead.iloc[0]
            if r["p (sign-flip)"] < curves.ALPHA and float(r["95 % CI"].strip("[]").split(",")[1]) < 0:
                parts.append(f"the selfish per_driver (compared below, not judged) ends above QUICR (QUICR − per_driver = "
                             f"{r['QUICR − rival']:+.3f}, 95 % CI {r['95 % CI']}, sign-flip p = "
                             f"{r['p (sign-flip)']:.2g}, n = {r['n (seeds)']})")
        equilibria = (tragedy[(tragedy["drivers"] == drivers) & (tragedy["allocation"] != "DP optimum")]
                      if tragedy is not None and not tragedy.empty else pd.DataFrame())
        if not equilibria.empty:
            above = 1 / float(equilibria["measured PoA"].min())
            if above > 1:
                parts.append(f"the normaliser, the placed DP optimum, lies below SUMO's optimum: a selfish equilibrium "
                             f"measures {above:.3f} of it, so measured / measured* overstates every learner's score "
                             f"against SUMO's best by a factor of at least {above:.3f}")
        if parts:
            said.append(f"at {drivers} drivers, " + "; and ".join(parts))
    return ("**Beside the verdicts.** " + "; ".join(said)[0].upper() + "; ".join(said)[1:] + ".") if said else ""


def selfish_reading(paired: pd.DataFrame) -> str:
    """Whether per_driver's lead over QUICR also holds on the model's objective, where no lanes are coupled."""
    from analysis import curves

    model = paired[(paired["score"] == "model G/G*") & (paired["QUICR vs"] == "per_driver")] if not paired.empty else paired
    ahead = [int(r["drivers"]) for _, r in model.iterrows()
             if r["p (sign-flip)"] < curves.ALPHA and float(r["95 % CI"].strip("[]").split(",")[1]) < 0]
    if not ahead:
        text = "On the model's own G/G*, per_driver does not end significantly above QUICR at any size run here."
    else:
        text = (f"On the model's own G/G* too, per_driver ends significantly above QUICR (at {', '.join(map(str, ahead))} "
                "drivers). The model has no coupling between lanes, so that lead does not need lane coupling; the "
                "tests below look for what it does need.")
    return text


def refusal_reading(refused: pd.DataFrame) -> str:
    """What the refused changes say, computed: their link to density and to measured performance, by size."""
    parts = []
    for drivers, sel in refused.dropna(subset=["refused"]).groupby("drivers"):
        with_density = _corr(sel["density"], sel["refused"])
        with_score = _corr(sel["refused"], sel["measured_perf"])
        strength = ("weakly" if abs(with_density) < 0.3 else "moderately" if abs(with_density) < 0.6 else "strongly")
        parts.append(f"at {drivers} drivers they are {strength} correlated with end density (r = {with_density:+.2f}) "
                     f"and correlate r = {with_score:+.2f} with the episode's measured performance")
    return ("Refused shares: " + "; ".join(parts) + " (|r| < 0.3 weak, < 0.6 moderate).") if parts else ""


def side_by_side(results: dict, figures: Path, dpi: int) -> list[str]:
    """The highway and the ring side by side: the networks' speeds, then the learners (figure at ``dpi``)."""
    from analysis.text import markdown_table
    from quicr_traffic import plots

    nets = pd.DataFrame(results["networks"])
    nets = nets.assign(**{
        "veh/km/lane, spread": nets["drivers"] / 9 / (nets["metres"] / 1000.0),
        "veh/km, all on lane 2": nets["drivers"] / (nets["metres"] / 1000.0),
        "loaded / free": nets["one lane"] / nets["spread"],
    }).rename(columns={"spread": "lane 2 speed, spread (m/s)", "one lane": "lane 2 speed, all on it (m/s)",
                       "metres": "lane length (m)"})
    rows = []
    sources = [("highway9", 50, results["highway"])] + [("ring", n, v) for n, v in results["learning"].items()]
    for network, drivers, (episodes, _, s) in sources:
        finals = per_seed_final(episodes).groupby("algorithm").mean()
        lap = None
        if network == "ring":
            from quicr_traffic.sumo.ring import read_ring

            lap = read_ring(s.sumo.network_path(drivers)).lap
        last = per_seed_final_density(episodes, drivers, lap)
        for algorithm in (a for a in ALGORITHMS if a in finals.index):
            rows.append({"network": network, "drivers": drivers, "algorithm": algorithm,
                         "model G/G*": finals.loc[algorithm, "performance"],
                         "measured / measured*": finals.loc[algorithm, "measured"],
                         "mean speed (m/s)": finals.loc[algorithm, "mean_speed"],
                         "density of a driver's final lane (veh/km)": last.get(algorithm, math.nan)})
    learners = pd.DataFrame(rows)
    plots.save(_fig_side_by_side(nets, learners), figures / "ring_vs_highway.png", dpi=dpi)
    lines = ["#### The highway and the ring side by side", "",
             "![highway vs ring](figures/ring_vs_highway.png)", "",
             "*Left: mean speed of the drivers on lane 2 (30 m/s) over an episode without lane changes, with the "
             "drivers spread evenly over the 9 lanes (free) and all on lane 2 (loaded). Right: per learner, model "
             "G/G*, SUMO-measured / measured optimum (ring only) and mean speed over the last 10 % of episodes, divided "
             "by the network's free lane-2 speed.*", "",
             "The networks, measured in SUMO (no lane changes, one episode of 8 × 10 s, odometer over simulated time, "
             f"mean over {len(results['measure_seeds'])} SUMO seeds). On the highway the vehicles start in the first "
             "`start_region` metres (the lane length given) and spread out as they drive; on the ring the density "
             "stays.", "",
             markdown_table(nets), "",
             "The learners (mean over seeds of the last 10 % of episodes; measured / measured* exists on the ring only):",
             "", markdown_table(learners), ""]
    for drivers in sorted(nets["drivers"].unique()):
        hw = nets[(nets["network"] == "highway9") & (nets["drivers"] == drivers)].iloc[0]
        ring = nets[(nets["network"] == "ring") & (nets["drivers"] == drivers)].iloc[0]
        lines.append(
            f"- **{drivers} drivers:** with every driver on lane 2, the highway's lane 2 keeps {hw['loaded / free']:.0%} "
            f"of its free speed ({hw['lane 2 speed, all on it (m/s)']:.1f} against {hw['lane 2 speed, spread (m/s)']:.1f} "
            f"m/s), the ring's {ring['loaded / free']:.0%} ({ring['lane 2 speed, all on it (m/s)']:.1f} against "
            f"{ring['lane 2 speed, spread (m/s)']:.1f} m/s)."
            + (" The highway is in free flow here: with every driver on one lane, that lane keeps more than 80 % of "
               "its free speed; the highway's reward takes its capacities from the abstract model, not from SUMO."
               if hw["loaded / free"] > 0.8 else
               " The highway's lane 2 slows too with every driver on it. Conjecture (this report's, not tested here): "
               "only while the vehicles are packed in the start region; they spread out as they drive, so its density "
               "is not a property of the lane."))
    # In the order the rows were built (the highway, then the ring by size): a set's order would follow the
    # interpreter's string hashing and move the lines between runs.
    for network, drivers in dict.fromkeys((r["network"], r["drivers"]) for r in rows):
        sel = learners[(learners["network"] == network) & (learners["drivers"] == drivers)].set_index("algorithm")
        score = "measured / measured*" if network == "ring" else "model G/G*"
        order = sel[score].sort_values(ascending=False).index.tolist()
        fast = sel["mean speed (m/s)"].sort_values(ascending=False).index.tolist()
        lines.append(f"- {network}, {drivers} drivers: ranked by {score}: {', '.join(order)}; by mean speed: "
                     f"{', '.join(fast)}.")
    lines.append("")
    return lines


def per_seed_final_density(episodes: pd.DataFrame, drivers: int, lap: float | None) -> dict[str, float]:
    """Per learner, the mean density (vehicles per km) of the lane a driver ends on, last 10 % of episodes (ring)."""
    if lap is None:
        return {}
    from quicr_traffic.tables import training_rows

    rows = training_rows(episodes)
    n = int(rows["episode"].max()) + 1
    last = rows[rows["episode"] >= n - max(1, int(round(0.1 * n)))]
    k = last[[c for c in last.columns if c.startswith("k_")]].to_numpy(dtype=float)
    density = (k**2).sum(axis=1) / drivers / lap * 1000.0
    return pd.Series(density, index=last.index).groupby(last["algorithm"]).mean().to_dict()


def _fig_side_by_side(nets: pd.DataFrame, learners: pd.DataFrame):
    from quicr_traffic.plots import COLORS, LABELS
    from analysis.canvas import pyplot as _pyplot

    plt = _pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(12.5, 4.4), gridspec_kw={"width_ratios": [1, 2]})
    labels = [f"{r['network']}\nn={r['drivers']}" for _, r in nets.iterrows()]
    x = np.arange(len(nets))
    left.bar(x - 0.2, nets["lane 2 speed, spread (m/s)"], 0.4, label="free: spread over 9 lanes", color="#9ecae1")
    left.bar(x + 0.2, nets["lane 2 speed, all on it (m/s)"], 0.4, label="loaded: all on lane 2", color="#de2d26")
    left.set_xticks(x, labels)
    left.set_ylabel("mean speed on lane 2 (m/s)")
    left.legend(fontsize=8, loc="lower center", bbox_to_anchor=(0.5, 1.01), ncol=2, frameon=False)
    left.grid(alpha=0.3, axis="y")
    groups = [(r["network"], r["drivers"]) for _, r in learners[["network", "drivers"]].drop_duplicates().iterrows()]
    algos = [a for a in ALGORITHMS if a in set(learners["algorithm"])]
    width = 0.8 / len(algos)
    for gi, (network, drivers) in enumerate(groups):
        spread = nets[(nets["network"] == network) & (nets["drivers"] == drivers)]["lane 2 speed, spread (m/s)"]
        for ai, algorithm in enumerate(algos):
            r = learners[(learners["network"] == network) & (learners["drivers"] == drivers)
                         & (learners["algorithm"] == algorithm)]
            if r.empty:
                continue
            r = r.iloc[0]
            values = (r["model G/G*"], r["measured / measured*"],
                      r["mean speed (m/s)"] / float(spread.iloc[0]) if len(spread) else math.nan)
            for mi, v in enumerate(values):
                xpos = gi * 3.4 + mi * 1.1 + ai * width / 1.2
                right.bar(xpos, v, width / 1.2, color=COLORS.get(algorithm),
                          label=LABELS.get(algorithm, algorithm) if gi == 0 and mi == 0 else None)
    ticks = [gi * 3.4 + mi * 1.1 + 0.35 for gi in range(len(groups)) for mi in range(3)]
    right.set_xticks(ticks, [f"{m}\n{n} n={d}" for n, d in groups for m in ("G/G*", "meas./meas.*", "speed/free")],
                     fontsize=7)
    right.set_ylabel("score")
    right.grid(alpha=0.3, axis="y")
    # Above the axes, so that no legend covers a bar.
    right.legend(fontsize=8, ncol=len(algos), loc="lower center", bbox_to_anchor=(0.5, 1.01), frameon=False)
    fig.tight_layout()
    return fig


def report_section(out: Path, quick: bool, workers: int | None) -> str:
    """The section as ``python -m analysis`` includes it: the full (or quick) budget, data in ``out/data/ring``."""
    budget = QUICK if quick else FULL
    results = run(budget, out / "data" / "ring", workers)
    return write_section(results, budget, out / "figures", quick)


def insert(report: Path, section: str) -> None:
    """Put ``section`` into ``report`` between the markers, or before the Tragedy section if they are absent."""
    insert_between(report, section, START, END, before=title("tragedy", "").rstrip())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m analysis.ring_study", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny budget; writes the section to DATA/ring_section.md only")
    parser.add_argument("--out", type=Path, default=ROOT / "analysis", help="folder of REPORT.md and figures/")
    parser.add_argument("--data", type=Path, default=None, help="results folder (default: OUT/data/ring)")
    parser.add_argument("--workers", type=int, default=None, help="worker processes for the learning runs")
    parser.add_argument("--drivers", type=int, nargs="+", default=None, help="only these driver counts (50 and/or 500)")
    args = parser.parse_args(argv)
    budget = QUICK if args.quick else FULL
    if args.drivers:
        budget = replace(budget, runs={n: budget.runs[n] for n in args.drivers},
                         random_allocations={n: budget.random_allocations[n] for n in args.drivers})
    data = args.data or args.out / "data" / "ring"
    results = run(budget, data, args.workers)
    section = write_section(results, budget, args.out / "figures", args.quick)
    (data / "ring_section.md").write_text(section, encoding="utf-8")
    (data / "timing.json").write_text(json.dumps(results["timing"], indent=1))
    if not args.quick:
        insert(args.out / "REPORT.md", section)
        print(f"ring study: inserted into {args.out / 'REPORT.md'}", file=sys.stderr)
    print(section)
    return 0


if __name__ == "__main__":
    sys.exit(main())
