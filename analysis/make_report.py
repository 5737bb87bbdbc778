"""Regenerate every figure and table of ``analysis/REPORT.md`` from fresh runs.

    python -m analysis            # full mode: writes analysis/REPORT.md and analysis/figures/
    python -m analysis --quick    # minutes: writes analysis/quick/REPORT.md (not the report)
    python -m analysis --only gridworld   # the grid-world section alone, replaced inside REPORT.md

Studies run through :func:`quicr_traffic.study.run_study` into ``<out>/data/<study>/``
(resumable: rerunning reuses finished runs). Every number in the report is computed
here from those tables; verdicts on the seed's claims follow the rules written next to
each claim below, not hand edits.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pandas as pd

from analysis import figures
from analysis import gridworld
from analysis.studies import SUMO, abstract_counterpart, studies
from quicr_traffic import __version__
from quicr_traffic import plots
from quicr_traffic.optimum import optimal_allocation
from quicr_traffic.scenario import Scenario, to_toml
from quicr_traffic.executors import default_workers
from quicr_traffic.study import run_study

ROOT = Path(__file__).resolve().parents[1]
ALGORITHMS = ("q", "local", "quicr", "dl")


@dataclass
class Report:
    """Markdown being assembled, and where its figures go."""

    out: Path
    quick: bool
    svg: bool = False
    lines: list[str] = field(default_factory=list)

    @property
    def figures(self) -> Path:
        path = self.out / "figures"
        path.mkdir(parents=True, exist_ok=True)
        return path

    def add(self, *lines: str) -> None:
        self.lines.extend(lines)

    def figure(self, fig, name: str, caption: str) -> None:
        plots.save(fig, self.figures / name, svg=self.svg)
        self.add(f"![{caption}](figures/{name})", "", f"*{caption}*", "")

    def table(self, frame: pd.DataFrame, floatfmt: str = ".3f") -> None:
        self.add(markdown_table(frame, floatfmt), "")


def markdown_table(frame: pd.DataFrame, floatfmt: str = ".3f") -> str:
    """A DataFrame as a GitHub-flavoured Markdown table."""
    # A column whose finite values are all whole (counts, episodes) prints as integers; any other
    # float column keeps ``floatfmt`` for every value, so 1.0 next to 0.937 reads "1.000".
    whole = {
        column: all(isinstance(v, float) and (not math.isfinite(v) or v.is_integer()) for v in frame[column])
        for column in frame.columns
    }

    def cell(value, column) -> str:
        if isinstance(value, float):
            if math.isinf(value):
                return "never"
            if math.isnan(value):
                return "—"
            return format(value, ".0f") if whole[column] else format(value, floatfmt)
        return str(value)

    header = "| " + " | ".join(str(c) for c in frame.columns) + " |"
    rule = "|" + "|".join("---" for _ in frame.columns) + "|"
    body = ["| " + " | ".join(cell(v, c) for v, c in zip(row, frame.columns)) + " |"
            for row in frame.itertuples(index=False)]
    return "\n".join([header, rule, *body])


def verdict(ok: bool, partly: bool = False) -> str:
    """The verdict words used throughout the report."""
    return "**reproduced**" if ok else ("**partly**" if partly else "**not reproduced**")


# --------------------------------------------------------------------------- curve statistics


def mean_curve(episodes: pd.DataFrame, algorithm: str, drivers: int | None = None) -> np.ndarray:
    """Seed-averaged performance per episode."""
    rows = episodes[episodes["algorithm"] == algorithm]
    if drivers is not None:
        rows = rows[rows["drivers"] == drivers]
    return rows.groupby("episode")["performance"].mean().to_numpy()


def window_mean(curve: np.ndarray, start: float, stop: float) -> float:
    """Mean of a curve over the fraction ``[start, stop)`` of its episodes."""
    n = len(curve)
    return float(curve[int(start * n) : max(int(start * n) + 1, int(stop * n))].mean())


def smoothed(curve: np.ndarray) -> np.ndarray:
    """Centred running mean over 2 % of the episodes (at least 5)."""
    window = max(5, len(curve) // 50)
    return pd.Series(curve).rolling(window, center=True, min_periods=1).mean().to_numpy()


def episodes_to_level(curve: np.ndarray, level: float = 0.9) -> float:
    """Learning speed: first episode where the smoothed seed-averaged curve reaches ``level`` of G*.

    ``inf`` if it never does. A fixed level, rather than a fraction of each curve's own
    rise, because a learner like QUICR makes most of its rise within the first few
    episodes and then creeps, which would make "90 % of its rise" land late.
    """
    hit = np.flatnonzero(smoothed(curve) >= level)
    return float(hit[0]) if hit.size else math.inf


def speed_text(value: float) -> str:
    return "never" if math.isinf(value) else f"episode {value:.0f}"


def slower(q: float, quicr: float) -> bool:
    """Q "learns slowly": it reaches the level at least 3x later than QUICR, or never while QUICR does."""
    return not math.isinf(quicr) and (math.isinf(q) or q > 3 * max(quicr, 1.0))


def curve_stats(episodes: pd.DataFrame, summary: pd.DataFrame, drivers: int | None = None) -> pd.DataFrame:
    """Per algorithm: early, peak (and where), final ± σ, episodes to 90 % of optimum."""
    rows = []
    for algorithm in [a for a in ALGORITHMS + ("per_driver",) if a in set(episodes["algorithm"])]:
        curve = mean_curve(episodes, algorithm, drivers)
        smooth = smoothed(curve)
        s = summary[(summary["algorithm"] == algorithm) & ((summary["drivers"] == drivers) if drivers else True)].iloc[0]
        rows.append({
            "algorithm": algorithm,
            "early (first 5 %)": window_mean(curve, 0.0, 0.05),
            "peak": float(smooth.max()),
            "peak episode": int(smooth.argmax()),
            "final": f"{s['final_performance_mean']:.3f} ± {s['final_performance_std']:.3f}",
            "final_mean": float(s["final_performance_mean"]),
            "episodes to 90 % of G*": (f"{s['episodes_to_90_mean']:.0f} ({int(s['reached_90'])}/{int(s['seeds'])} seeds)"
                                       if int(s["reached_90"]) else f"never (0/{int(s['seeds'])})"),
            "mean curve reaches 0.9": episodes_to_level(curve),
        })
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- sections


def section_fig8(report: Report, key: str, episodes: pd.DataFrame, summary: pd.DataFrame, s: Scenario, label: str) -> dict:
    """Seed Fig. 8 (multi-step, one driver count): curves, table, claims."""
    drivers = int(s.drivers.count[0])
    stats = curve_stats(episodes, summary)
    report.figure(plots.learning_curves(episodes, title=f"{label}: {drivers} drivers"), f"{key}_curves.png",
                  f"{label}, {drivers} drivers: performance G/G* vs episode, mean ± σ over {s.learning.seeds} seeds")
    report.table(stats.drop(columns=["final_mean"]))
    by = stats.set_index("algorithm")
    final = by["final_mean"]
    claims = [
        ("QUICR ends highest", f"QUICR {final['quicr']:.3f}; best other {final.drop('quicr').max():.3f} "
         f"({final.drop('quicr').idxmax()})", verdict(final.idxmax() == "quicr")),
        ("Local Q rises early, then falls (Tragedy of the Commons)",
         f"peak {by.loc['local', 'peak']:.3f} at episode {by.loc['local', 'peak episode']}, final {final['local']:.3f}",
         verdict(by.loc["local", "peak"] - final["local"] > 0.05 and by.loc["local", "peak episode"] < 0.5 * s.learning.episodes)),
        ("Q learns slowly", f"seed-averaged curve reaches 0.9·G*: Q {speed_text(by.loc['q', 'mean curve reaches 0.9'])}, "
         f"QUICR {speed_text(by.loc['quicr', 'mean curve reaches 0.9'])}",
         verdict(slower(by.loc["q", "mean curve reaches 0.9"], by.loc["quicr", "mean curve reaches 0.9"]))),
        ("DL learns fast early, then stagnates below QUICR",
         f"early: DL {by.loc['dl', 'early (first 5 %)']:.3f} vs Q {by.loc['q', 'early (first 5 %)']:.3f}, "
         f"QUICR {by.loc['quicr', 'early (first 5 %)']:.3f}; final DL {final['dl']:.3f} vs QUICR {final['quicr']:.3f}",
         verdict(final["dl"] < final["quicr"] and by.loc["dl", "early (first 5 %)"] > by.loc["q", "early (first 5 %)"],
                 partly=final["dl"] < final["quicr"])),
    ]
    claims_table(report, claims)
    return {"final": final.to_dict()}


def claims_table(report: Report, claims: list[tuple[str, str, str]]) -> None:
    report.table(pd.DataFrame(claims, columns=["seed's claim", "measured here", "verdict"]))


def section_scaling(report: Report, key: str, episodes: pd.DataFrame, summary: pd.DataFrame, s: Scenario, label: str) -> None:
    """Seed Fig. 9: final performance vs drivers, QUICR/Q ratios, claims."""
    report.figure(plots.scaling(summary, title=label), f"{key}_scaling.png",
                  f"{label}: final performance (last 10 % of episodes) vs drivers, mean ± σ over {s.learning.seeds} seeds")
    pivot = summary.pivot(index="drivers", columns="algorithm", values="final_performance_mean")
    initial = episodes[episodes["episode"] < max(1, int(0.02 * s.learning.episodes))].groupby("drivers")["performance"].mean()
    table = pd.DataFrame({"drivers": pivot.index})
    for algorithm in ALGORITHMS:
        table[algorithm] = pivot[algorithm].to_numpy()
    table["first 2 % of episodes (all)"] = initial.reindex(pivot.index).to_numpy()
    table["QUICR / Q"] = (pivot["quicr"] / pivot["q"]).to_numpy()
    q_gain = (pivot["q"] - initial).reindex(pivot.index)
    # A ratio of gains means nothing when Q gained (almost) nothing over its start.
    gain = ((pivot["quicr"] - initial).reindex(pivot.index) / q_gain).where(q_gain > 0.01)
    table["QUICR gain / Q gain over start"] = gain.to_numpy()
    report.table(table)
    ratio = table["QUICR / Q"]
    q = pivot["q"]
    local = pivot["local"]
    quicr = pivot["quicr"]
    claims = [
        ("QUICR up to ten times better than Q", f"QUICR/Q between {ratio.min():.2f} and {ratio.max():.2f}"
         + gain_text(gain), verdict(ratio.max() >= 10, partly=bool((gain >= 10).any()))),
        ("Q scales badly, ending below its initial level as drivers grow",
         f"Q final {q.iloc[0]:.3f} at {q.index[0]} → {q.iloc[-1]:.3f} at {q.index[-1]}; below its start at "
         f"{int((q.to_numpy() < initial.reindex(q.index).to_numpy()).sum())} of {len(q)} sizes",
         verdict(q.iloc[-1] < q.iloc[0] - 0.02, partly=q.iloc[-1] < q.iloc[0])),
        ("Local Q is mostly unaffected by scaling, constant and low", f"Local final from {local.min():.3f} to {local.max():.3f}",
         verdict(local.max() - local.min() < 0.05 and local.max() < quicr.min())),
        ("QUICR scales well, improving with more drivers", f"QUICR final {quicr.iloc[0]:.3f} at {quicr.index[0]} → "
         f"{quicr.iloc[-1]:.3f} at {quicr.index[-1]}", verdict(quicr.iloc[-1] >= quicr.iloc[0], partly=quicr.min() > q.max())),
    ]
    claims_table(report, claims)


def gain_text(gain: pd.Series) -> str:
    valid = gain.dropna()
    text = f"; gain over the start up to {valid.max():.1f}×" if len(valid) else ""
    if len(valid) < len(gain):
        text += f" (Q gained ≤ 0.01 over its start at {len(gain) - len(valid)} sizes: no ratio)"
    return text


def section_single(report: Report, key: str, episodes: pd.DataFrame, summary: pd.DataFrame, s: Scenario, label: str) -> dict:
    """Seed Fig. 10: the single-step problem."""
    stats = curve_stats(episodes, summary)
    report.figure(plots.learning_curves(episodes, title=label), f"{key}_curves.png",
                  f"{label}: performance vs episode, mean ± σ over {s.learning.seeds} seeds")
    report.table(stats.drop(columns=["final_mean"]))
    by = stats.set_index("algorithm")
    final = by["final_mean"]
    std = summary.set_index("algorithm")["final_performance_std"]
    gap = abs(final["dl"] - final["quicr"])
    claims = [
        ("DL performs nearly identically to QUICR", f"DL {final['dl']:.3f}, QUICR {final['quicr']:.3f} (|Δ| = {gap:.3f})",
         verdict(gap <= 0.02 or gap <= std["dl"] + std["quicr"], partly=gap <= 0.05)),
        ("Local Q reaches a reasonable level, then declines", f"peak {by.loc['local', 'peak']:.3f} at episode "
         f"{by.loc['local', 'peak episode']}, final {final['local']:.3f}", verdict(by.loc["local", "peak"] - final["local"] > 0.05)),
        ("Q learns slowly", f"seed-averaged curve reaches 0.9·G*: Q {speed_text(by.loc['q', 'mean curve reaches 0.9'])}, "
         f"QUICR {speed_text(by.loc['quicr', 'mean curve reaches 0.9'])}",
         verdict(slower(by.loc["q", "mean curve reaches 0.9"], by.loc["quicr", "mean curve reaches 0.9"]))),
        ("QUICR learns quickly to a high value", f"QUICR early {by.loc['quicr', 'early (first 5 %)']:.3f}, final {final['quicr']:.3f}",
         verdict(final["quicr"] >= final.drop(["quicr", "dl"]).max())),
    ]
    claims_table(report, claims)
    return {"final": final.to_dict()}


def section_sumo(report: Report, data: dict, specs: dict[str, Scenario]) -> None:
    """SUMO versions of the three experiments, side by side with the abstract model."""
    ep50, sum50 = data["sumo_50"]
    report.add("### 4.1 Fig. 8 on SUMO", "")
    section_fig8(report, "sumo_50", ep50, sum50, specs["sumo_50"], "SUMO highway")
    report.add("### 4.2 Fig. 9 on SUMO", "")
    eps, sums = data["sumo_scaling"]
    section_scaling(report, "sumo_scaling", eps, sums, specs["sumo_scaling"], "SUMO highway scaling")
    report.add("### 4.3 Fig. 10 on SUMO", "")
    ep1, sum1 = data["sumo_single"]
    section_single(report, "sumo_single", ep1, sum1, specs["sumo_single"], "SUMO single step")

    report.add(
        "### 4.4 Abstract model and SUMO side by side", "",
        "Each SUMO study is paired with an abstract run of the *same* scenario (roads, drivers, episodes, "
        "seeds). Both draw start roads and exploration from the same random streams, so where they differ, "
        "SUMO's dynamics (refused or delayed lane changes, car following) made the difference.", "",
    )
    rows = []
    for key in SUMO:
        sumo_ep, sumo_sum = data[key]
        abs_ep, abs_sum = data[key + "_abstract"]
        for _, srow in sumo_sum.iterrows():
            arow = abs_sum[(abs_sum["algorithm"] == srow["algorithm"]) & (abs_sum["drivers"] == srow["drivers"])].iloc[0]
            mine = sumo_ep[(sumo_ep["algorithm"] == srow["algorithm"]) & (sumo_ep["drivers"] == srow["drivers"])]
            requested = mine["requested_shifts"].sum()
            rows.append({
                "study": f"{key} (n={int(srow['drivers'])})",
                "algorithm": srow["algorithm"],
                "abstract_mean": arow["final_performance_mean"], "abstract_std": arow["final_performance_std"],
                "sumo_mean": srow["final_performance_mean"], "sumo_std": srow["final_performance_std"],
                "SUMO − abstract": srow["final_performance_mean"] - arow["final_performance_mean"],
                "shifts completed": mine["completed_shifts"].sum() / requested if requested else float("nan"),
                "requested / episode": requested / len(mine),
                "collisions": int(mine["collisions"].sum()),
                "teleports": int(mine["teleports"].sum()),
                "mean speed (m/s)": mine["mean_speed"].mean(),
            })
    side = pd.DataFrame(rows)
    focus = side[side["study"].str.startswith(("sumo_50", "sumo_single"))]
    report.figure(figures.abstract_vs_sumo(focus), "abstract_vs_sumo.png",
                  "Final performance, abstract model (light) vs SUMO (hatched), same seeds and draws")
    report.table(side.drop(columns=["abstract_std", "sumo_std"]).rename(
        columns={"abstract_mean": "abstract final", "sumo_mean": "SUMO final"}))
    side["drivers"] = side["study"].str.extract(r"n=(\d+)")[0].astype(int)
    completion = side[side["study"].str.startswith(("sumo_50", "sumo_scaling"))].groupby("drivers")["shifts completed"].mean()
    worst = side.loc[side["SUMO − abstract"].abs().idxmax()]
    report.add(
        "Blocked lane changes grow with density: SUMO completed "
        + ", ".join(f"{rate:.1%} at {n} drivers" for n, rate in completion.items())
        + " of the requested shifts (multi-step studies, all algorithms). What this cost the learners: "
        f"the mean |SUMO − abstract| gap in final performance is {side['SUMO − abstract'].abs().mean():.3f}, "
        f"the largest {worst['SUMO − abstract']:+.3f} ({worst['algorithm']}, {worst['study']}); "
        f"QUICR's largest is {side[side['algorithm'] == 'quicr']['SUMO − abstract'].abs().max():.3f}. "
        f"No collisions or teleports occurred ({int(side['collisions'].sum())} and {int(side['teleports'].sum())}).",
        "",
    )
    report.figure(figures.shift_completion(ep50), "sumo_shift_completion.png",
                  "SUMO, 50 drivers: fraction of requested lane shifts that SUMO completed within the decision interval")


def section_tragedy(report: Report, data: dict, specs: dict[str, Scenario]) -> None:
    """Tragedy of the Commons in numbers: occupancy heatmaps, Nash equilibrium, price of anarchy."""
    from quicr_traffic import equilibrium as nash

    ep50, _ = data["abstract_50"]
    s50 = specs["abstract_50"]
    drivers = int(s50.drivers.count[0])
    capacity, weight = s50.roads.road_set(drivers).arrays()
    report.figure(figures.occupancy_heatmaps(ep50, capacity, ("local", "quicr")), "tragedy_heatmap.png",
                  f"Occupancy over capacity per road during learning, {drivers} drivers (mean over seeds)")
    last = ep50[ep50["episode"] >= int(0.9 * s50.learning.episodes)]
    columns = [f"k_{j}" for j in range(len(capacity))]
    optimum = optimal_allocation(drivers, capacity, weight)
    table = pd.DataFrame({"road": range(len(capacity)), "weight w_j": weight, "capacity c_j": capacity,
                          "optimum k_j": optimum.occupancy})
    for algorithm in ("local", "quicr"):
        table[f"{algorithm} k_j (final)"] = last[last["algorithm"] == algorithm][columns].mean().to_numpy()
        table[f"{algorithm} k_j / c_j"] = table[f"{algorithm} k_j (final)"] / capacity
    report.add("End of learning (last 10 % of episodes, mean over seeds) against the exact optimum:", "")
    report.table(table, ".2f")
    heavy = weight == weight.max()
    local_heavy = table.loc[heavy, "local k_j (final)"].sum()
    quicr_heavy = table.loc[heavy, "quicr k_j (final)"].sum()
    report.add(
        f"Local Q puts {local_heavy:.1f} drivers on the weight-{weight.max():g} roads (the optimum puts "
        f"{optimum.occupancy[heavy].sum()}, QUICR {quicr_heavy:.1f}): "
        f"{local_heavy / optimum.occupancy[heavy].sum():.2f}× the optimal load on the \"beneficial\" roads.", "",
    )

    ep1, _ = data["abstract_single"]
    s1 = specs["abstract_single"]
    n1 = int(s1.drivers.count[0])
    cap1, w1 = s1.roads.road_set(n1).arrays()
    star = optimal_allocation(n1, cap1, w1).value
    equilibria = nash.equilibria_from_random_starts(n1, cap1, w1, np.random.default_rng(0), starts=20)
    final1 = {a: window_mean(mean_curve(ep1, a), 0.9, 1.0) for a in sorted(set(ep1["algorithm"]))}
    selfish_ep, _ = data["abstract_single_selfish"]
    final1["per_driver"] = window_mean(mean_curve(selfish_ep, "per_driver"), 0.9, 1.0)
    report.figure(figures.nash_convergence(equilibria.trajectories, star, final1), "nash_convergence.png",
                  f"Single-step game, {n1} drivers: best-response dynamics of selfish drivers (payoff w_j e^(-k_j/c_j)) "
                  "from 20 random starts, and where the learners end")
    report.table(pd.DataFrame([
        {"quantity": "system optimum G*", "value": f"{star:.3f}"},
        {"quantity": "worst Nash equilibrium G (of 20 starts)", "value": f"{equilibria.worst:.3f} ({equilibria.worst / star:.3f} of G*)"},
        {"quantity": "best Nash equilibrium G", "value": f"{equilibria.best:.3f} ({equilibria.best / star:.3f} of G*)"},
        {"quantity": "price of anarchy G* / G(worst NE)", "value": f"{star / equilibria.worst:.3f}"},
        {"quantity": "best-response moves to converge (median)", "value": f"{np.median(equilibria.iterations):.0f}"},
    ] + [{"quantity": f"learned {a}: final G / G*", "value": f"{v:.3f}"} for a, v in final1.items()]))


def section_alignment(report: Report, data: dict, specs: dict[str, Scenario], quick: bool) -> None:
    """Alignment and sensitivity measured on learned trajectories of both models."""
    from quicr_traffic import alignment

    s = specs["abstract_50"]
    n = int(s.drivers.count[0])
    episodes = 300 if quick else 2000
    rng = np.random.default_rng(1)
    tables = []
    for algorithm in ALGORITHMS:
        sample = alignment.sample_learned_episodes(s.problem(n), algorithm, episodes=episodes, seeds=2 if quick else 5,
                                                   samples=100 if quick else 200, config=s.learning_config())
        t = alignment.measure(s.problem(n), sample, rng)
        tables.append(t.assign(model="abstract", policy=algorithm))
    sumo_samples = sumo_learned_episodes(specs["sumo_50"], episodes=30 if quick else 300, keep=10 if quick else 100)
    for algorithm, sample in sumo_samples.items():
        t = alignment.measure(specs["sumo_50"].problem(n), sample, rng)
        tables.append(t.assign(model="sumo", policy=algorithm))
    measured = pd.concat(tables, ignore_index=True)
    pooled = measured.groupby(["model", "scheme"], sort=False)[["alignment", "alignment_last_step", "sensitivity"]].mean().reset_index()
    report.figure(figures.alignment_sensitivity(pooled), "alignment_sensitivity.png",
                  "Measured alignment (sign agreement of the driver's reward change with ΔG) and sensitivity "
                  "(own-deviation effect over others'-deviation effect), pooled over the four learned policies")
    report.table(pooled)
    report.add("Per learned policy:", "")
    report.table(measured[["model", "policy", "scheme", "alignment", "alignment_samples", "alignment_last_step",
                           "sensitivity", "own_mean_abs", "others_mean_abs"]])


def sumo_learned_episodes(s: Scenario, *, episodes: int, keep: int) -> dict:
    """Roads and actions of the last ``keep`` of ``episodes`` SUMO episodes, per algorithm (seed 0)."""
    from quicr_traffic.scenario import with_overrides
    from quicr_traffic.sumo.training import run_sumo

    s = with_overrides(s, episodes=episodes)
    n = int(s.drivers.count[0])
    out = {}
    for algorithm in ALGORITHMS:
        roads, actions = [], []

        def collect(e, played, roads=roads, actions=actions):
            if e >= episodes - keep:
                roads.append(played.roads)
                actions.append(played.actions)

        run_sumo(s, algorithm, n, 0, on_episode=collect)
        out[algorithm] = (np.stack(roads), np.stack(actions))
    return out


def section_performance(report: Report, timings: dict[str, dict], quick: bool, *, benchmarks: bool = True) -> None:
    """The software's own speed: core kernel, SUMO overhead, study times."""
    if benchmarks:
        report.add("### 7.1 Core learners", "", "`python benchmarks/bench_core.py" + (" --quick" if quick else "") + "`:", "")
        report.add("```", run_benchmark([sys.executable, "benchmarks/bench_core.py"] + (["--quick"] if quick else [])), "```", "")
        report.add("### 7.2 SUMO: learning loop against raw libsumo, and TraCI", "")
        command = [sys.executable, "-m", "benchmarks.bench_sumo", "--reps", "3" if quick else "15"]
        report.add(f"`python -m benchmarks.bench_sumo --reps {command[-1]}`:", "")
        report.add("```", run_benchmark(command), "```", "")
    else:
        report.add("(Benchmarks skipped: `--skip-benchmarks`.)", "")
    report.add("### 7.3 Time of the studies", "")
    rows = [{"study": k, "runs": v["runs"], "wall seconds": v["seconds"], "workers": v["workers"],
             "computed in one go": "yes" if v.get("complete") else "no (resumed)"} for k, v in timings.items()]
    frame = pd.DataFrame(rows)
    report.table(frame, ".1f")
    report.add(f"Total wall time of the studies: {frame['wall seconds'].sum():.0f} s.", "")


def run_benchmark(command: list[str]) -> str:
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, check=False)
    lines = [line for line in done.stdout.splitlines() if "pyarrow" not in line and "Try to uninstall" not in line]
    if done.returncode != 0:
        lines.append(f"(benchmark failed with exit code {done.returncode}: {done.stderr.strip().splitlines()[-1:]})")
    return "\n".join(lines)


# --------------------------------------------------------------------------- main


def run_all(specs: dict[str, Scenario], data_dir: Path, workers: int | None) -> tuple[dict, dict]:
    """Run (or resume) every study; returns tables and wall times per study."""
    data, timings = {}, {}
    for key, s in specs.items():
        started = time.perf_counter()
        result = run_study(s, data_dir / key, workers=workers, plots=False)
        if result.failed:
            raise SystemExit(f"analysis: {result.failed} runs of {key} failed; see {data_dir / key / 'failures.csv'}")
        timing_file = data_dir / key / "timing.json"
        if result.computed or not timing_file.exists():
            timing_file.write_text(json.dumps({"seconds": time.perf_counter() - started,
                                               "runs": result.computed + result.skipped,
                                               "workers": workers or default_workers(),
                                               "complete": result.skipped == 0}))
        timings[key] = json.loads(timing_file.read_text())
        data[key] = (result.episodes, result.summary)
        print(f"analysis: {key}: {result.computed} runs computed, {result.skipped} reused", file=sys.stderr)
    return data, timings


def _relative(path: Path) -> str:
    """``path`` relative to the repository when it lies inside it (a report names no machine's paths)."""
    try:
        return str(Path(path).resolve().relative_to(ROOT.resolve()))
    except ValueError:
        return Path(path).name


def software_versions() -> str:
    """quicr-traffic, Python, numpy, numba, pandas, SUMO and libsumo versions, as one phrase."""
    from importlib import metadata

    parts = [f"quicr-traffic {__version__}", f"Python {platform.python_version()}"]
    for package in ("numpy", "numba", "pandas", "eclipse-sumo", "libsumo"):
        try:
            parts.append(f"{package} {metadata.version(package)}")
        except metadata.PackageNotFoundError:
            parts.append(f"{package} (not installed)")
    return ", ".join(parts)


def cpu_name() -> str:
    """The CPU model and core count, from /proc/cpuinfo where there is one."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
        model = next(line.split(":", 1)[1].strip() for line in lines if line.startswith("model name"))
    except (OSError, StopIteration):
        model = platform.processor() or platform.machine()
    return f"{model} ({os.cpu_count()} cores)"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m analysis", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="few seeds and episodes; minutes, not the report")
    parser.add_argument("--out", type=Path, help="output folder (default: analysis/, or analysis/quick/ with --quick)")
    parser.add_argument("--workers", type=int, help="local worker processes (default: the machine's cores)")
    parser.add_argument("--svg", action="store_true", help="also write every figure as SVG")
    parser.add_argument("--skip-benchmarks", action="store_true",
                        help="leave out section 7's benchmark runs (the test suite uses this)")
    parser.add_argument("--only", choices=("gridworld",),
                        help="run one section's studies and replace that section in the existing REPORT.md")
    args = parser.parse_args(argv)
    out = args.out or (ROOT / "analysis" / ("quick" if args.quick else ""))
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    if args.only == "gridworld":
        return grid_only(args, out)

    specs = studies(args.quick)
    for key in SUMO:
        specs[key + "_abstract"] = abstract_counterpart(specs[key])
    single = specs["abstract_single"]
    specs["abstract_single_selfish"] = replace(single, name=single.name + "-selfish",
                                               learning=replace(single.learning, algorithms=("per_driver",)))
    data, timings = run_all(specs, out / "data", args.workers)

    report = Report(out=out, quick=args.quick, svg=args.svg)
    mode = "quick (`python -m analysis --quick`): NOT the report's figures" if args.quick else "full (`python -m analysis`)"
    report.add(
        "# QUICR-learning on traffic congestion: what reproduces, abstract and on SUMO", "",
        f"Generated by `analysis/make_report.py`, mode: {mode}, on {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, "
        f"{software_versions()}, on {cpu_name()}. "
        "Every figure and number below was computed from the runs listed in the appendix; nothing is hand-edited.",
        "",
        "Performance is G/G* with G* the exact optimum (1.0 is the best achievable). \"final\" is the mean over seeds of "
        "each seed's mean over the last 10 % of episodes (± σ over seeds); \"early\" the first 5 % of episodes; "
        "\"peak\" the maximum of the seed-averaged curve after a running mean over 2 % of the episodes.", "",
    )
    report.add("## 1. Seed Fig. 8: abstract model, 50 drivers", "")
    section_fig8(report, "abstract_50", *data["abstract_50"], specs["abstract_50"], "Abstract model")
    report.add("## 2. Seed Fig. 9: scaling from 40 to 500 drivers", "")
    section_scaling(report, "abstract_scaling", *data["abstract_scaling"], specs["abstract_scaling"], "Abstract model scaling")
    report.add(SCALING_NOTE, "")
    report.add("## 3. Seed Fig. 10: the single-step problem", "")
    section_single(report, "abstract_single", *data["abstract_single"], specs["abstract_single"], "Abstract single step")
    report.add("## 4. The same on SUMO", "")
    section_sumo(report, data, specs)
    from analysis import ring_study  # it also runs on its own: python -m analysis.ring_study

    report.add(ring_study.report_section(out, args.quick, args.workers))
    report.add("## 5. The Tragedy of the Commons, in numbers", "")
    section_tragedy(report, data, specs)
    report.add("## 6. Alignment and sensitivity, measured", "", ALIGNMENT_NOTE, "")
    section_alignment(report, data, specs, args.quick)
    report.add("## 7. Performance of the software", "")
    section_performance(report, timings, args.quick, benchmarks=not args.skip_benchmarks)
    grid_specs = gridworld.grid_studies(args.quick)
    grid_data, grid_timings = run_all(grid_specs, out / "data", args.workers)
    gridworld_section(report, grid_data, grid_specs, grid_timings, args)
    report.add("## Appendix: the studies", "",
               f"Produced by `python -m analysis{' --quick' if args.quick else ''}`; results under `{_relative(out / 'data')}` "
               "(one folder per study, resumable). Seeds are trial indices 0 … seeds−1 of run seed 0.", "")
    for key, s in specs.items():
        report.add(f"<details><summary>{key}</summary>", "", "```toml", to_toml(s).strip(), "```", "</details>", "")
    report.add(f"Report generated in {time.perf_counter() - started:.0f} s.")
    (out / "REPORT.md").write_text("\n".join(report.lines) + "\n", encoding="utf-8")
    print(f"analysis: wrote {out / 'REPORT.md'}", file=sys.stderr)
    return 0


def gridworld_section(report: Report, data: dict, specs: dict[str, Scenario], timings: dict, args) -> None:
    """Section 8, with the grid benchmark and the grid studies' wall times."""
    gridworld.section(report, data, specs, args.quick)
    report.add("### 8.7 Speed", "")
    if not args.skip_benchmarks:
        command = [sys.executable, "benchmarks/bench_grid.py"] + (["--quick"] if args.quick else [])
        report.add("`python benchmarks/bench_grid.py" + (" --quick" if args.quick else "") + "` (numba kernel vs the "
                   "vectorised numpy reference, one core):", "")
        report.add("```", run_benchmark(command), "```", "")
    rows = [{"study": k, "runs": v["runs"], "wall seconds": v["seconds"], "workers": v["workers"],
             "computed in one go": "yes" if v.get("complete") else "no (resumed)"} for k, v in timings.items()]
    report.table(pd.DataFrame(rows), ".1f")


def grid_only(args, out: Path) -> int:
    """``--only gridworld``: the grid studies and section 8, put into ``<out>/REPORT.md``."""
    started = time.perf_counter()
    specs = gridworld.grid_studies(args.quick)
    data, timings = run_all(specs, out / "data", args.workers)
    report = Report(out=out, quick=args.quick, svg=args.svg)
    gridworld_section(report, data, specs, timings, args)
    mode = "quick" if args.quick else "full"
    report.add(f"Section generated by `python -m analysis --only gridworld{' --quick' if args.quick else ''}` ({mode} "
               f"budgets) on {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC in {time.perf_counter() - started:.0f} s.", "")
    path = out / "REPORT.md"
    text = "\n".join(report.lines) + "\n"
    existing = path.read_text(encoding="utf-8") if path.exists() else "# QUICR-learning: report\n\n"
    path.write_text(gridworld.insert_section(existing, text), encoding="utf-8")
    print(f"analysis: wrote the grid-world section into {path}", file=sys.stderr)
    return 0


SCALING_NOTE = (
    "Why no tenfold gap: performance here is G/G*, and drivers that pick roads uniformly at random already score "
    "the value in the \"first 2 % of episodes\" column, so no learner can be ten times better than another unless one "
    "falls far below random. The seed normalises \"the system reward\" without saying how; the ratio of improvements "
    "over the starting level (last column) is the closest reading of its claim we can measure, and it is what can grow large."
)

ALIGNMENT_NOTE = (
    "States are sampled from learned trajectories (the last episodes of trained policies; on SUMO, the lanes SUMO "
    "produced). A deviation changes one driver's action at one random step and replays its later actions on the "
    "abstract dynamics. **Alignment** is the fraction of deviations (with ΔG ≠ 0) where the driver's own reward "
    "changes with the sign of ΔG; `alignment_last_step` restricts to deviations at the final step (aligned within a "
    "step). **Sensitivity** is the mean |Δ reward| from the driver's own deviation over the mean |Δ reward| when all "
    "other drivers deviate once."
)


if __name__ == "__main__":
    raise SystemExit(main())
