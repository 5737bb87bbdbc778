"""Regenerate the figures and tables of ``analysis/REPORT.md`` from fresh runs, whole or section by section.

    python -m analysis                       # every section: writes analysis/REPORT.md and analysis/figures/
    python -m analysis --quick               # minutes: writes analysis/quick/REPORT.md (not the report)
    python -m analysis --only fig8 tragedy   # these sections alone, replaced in place inside REPORT.md

The report is a sequence of sections (:data:`ORDER`), each written between the
markers ``<!-- section:KEY -->`` and ``<!-- /section:KEY -->``. ``--only``
recomputes the named sections and keeps every other one as it stands in the
existing ``REPORT.md``. The ring (4.5), robustness and rules sections come from
their own modules (``analysis.ring_study``, ``analysis.robustness``,
``analysis.rules_study``), each ``report_section(out, quick, workers) -> str``.

Studies run through :func:`quicr_traffic.study.run_study` into ``<out>/data/<study>/``
(resumable: rerunning reuses finished runs). Every number in the report is computed
here from those tables; verdicts follow the rules of :mod:`analysis.curves`, which
the report prints.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import math
import os
import platform
import re
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pandas as pd

from analysis import curves
from analysis import figures
from analysis import games
from analysis import gridworld
from analysis.studies import SUMO, abstract_counterpart, studies
from quicr_traffic import __version__
from quicr_traffic import plots
from quicr_traffic.executors import default_workers
from quicr_traffic.optimum import optimal_allocation
from quicr_traffic.scenario import Scenario, to_toml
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

    def text(self) -> str:
        return "\n".join(self.lines).rstrip("\n") + "\n"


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


# --------------------------------------------------------------------------- shared per-study quantities


def road_arrays(s: Scenario, drivers: int) -> tuple[np.ndarray, np.ndarray]:
    return s.roads.road_set(drivers).arrays()


def random_level_of(s: Scenario, drivers: int) -> float:
    """Exact E[G_random]/G* for a study's road set at ``drivers`` (see :data:`analysis.curves.DEFINITIONS`)."""
    roads = s.roads.road_set(drivers)
    cap, wts = roads.arrays()
    utility, _ = roads.tables(drivers)
    return curves.random_level(drivers, utility, optimal_allocation(drivers, cap, wts).value)


def budget_text(s: Scenario) -> str:
    return f"{s.learning.seeds} seeds × {s.learning.episodes} episodes"


def window_text(s: Scenario) -> str:
    return f"trailing mean over {plots.default_window(s.learning.episodes)} episodes"


def _bracket(ci: tuple[float, float], digits: int = 3) -> str:
    """`` [lo, hi]`` of a 95 % interval, or nothing where there is none (one seed gives NaN bounds)."""
    lo, hi = ci
    return f" [{lo:.{digits}f}, {hi:.{digits}f}]" if math.isfinite(lo) and math.isfinite(hi) else ""


def claims_table(report: Report, claims: list[tuple[str, str, str, str]]) -> None:
    report.table(pd.DataFrame(claims, columns=["seed's claim", "measured here", "rule", "verdict"]))


def all_stats(episodes: pd.DataFrame, drivers: int | None = None, algorithms=ALGORITHMS) -> dict[str, curves.CurveStats]:
    present = set(episodes["algorithm"])
    return {a: curves.curve_stats(episodes, a, drivers) for a in algorithms if a in present}


# --------------------------------------------------------------------------- sections 1-3 (and 4.1-4.3)


def section_fig8(report: Report, key: str, episodes: pd.DataFrame, s: Scenario, label: str, budget: int) -> dict:
    """Seed Fig. 8 (multi-step, one driver count): curves, table, claims."""
    drivers = int(s.drivers.count[0])
    level = random_level_of(s, drivers)
    stats = all_stats(episodes)
    report.figure(plots.learning_curves(episodes, title=f"{label}: {drivers} drivers", random_level=level),
                  f"{key}_curves.png",
                  f"{label}, {drivers} drivers: performance G/G* per episode, {window_text(s)}; line: mean over "
                  f"{s.learning.seeds} seeds, band: ± σ over seeds of the smoothed curves; dashed: the random level "
                  f"{level:.3f}" + ("; markers: greedy (ε = 0) evaluation, mean of 10 episodes × seeds"
                                     if s.learning.eval_every else ""))
    report.table(curves.stats_table(stats, level))
    claims = fig8_claims(stats, s, budget)
    claims_table(report, claims)
    return stats


def fig8_claims(stats: dict[str, curves.CurveStats], s: Scenario, budget: int) -> list[tuple[str, str, str, str]]:
    ok = curves.enough(s.learning.seeds, s.learning.episodes, budget)
    final = {a: st.final for a, st in stats.items()}
    best_other = max((a for a in final if a != "quicr"), key=lambda a: final[a].mean())
    top, top_cmp = curves.above(final["quicr"], final[best_other])
    falls, falls_cmp = curves.rises_then_falls(stats["local"])
    slow = curves.learns_slowly(stats["q"], stats["quicr"])
    dl_below, dl_cmp = curves.above(final["quicr"], final["dl"])
    n = s.learning.episodes
    v = (lambda x, partly=False: curves.word(x, partly)) if ok else (lambda x, partly=False: curves.NO_VERDICT)
    return [
        ("QUICR ends highest", f"QUICR − {best_other} (the best other): {top_cmp.text()}", "2", v(top)),
        ("Local Q rises early, then falls (Tragedy of the Commons)",
         f"peak {stats['local'].peak:.3f} at episode {stats['local'].peak_episode} of {n}; peak window − final: "
         f"{falls_cmp.text()}", "4", v(falls)),
        ("Q learns slowly", f"episodes to 90 % (median): Q {curves.speed_text(stats['q'].to_level, n)}, QUICR "
         f"{curves.speed_text(stats['quicr'].to_level, n)}", "5", v(slow)),
        ("DL has \"similar problems\" to local Q (not aligned through time): it ends below QUICR",
         f"QUICR − DL: {dl_cmp.text()}; DL's normalised gain ends at "
         f"{(stats['dl'].final_mean - stats['dl'].episode0) / (1 - stats['dl'].episode0):.2f} of QUICR's "
         f"{(stats['quicr'].final_mean - stats['quicr'].episode0) / (1 - stats['quicr'].episode0):.2f}"
         " (each from its own episode 0)", "2", v(dl_below)),
    ]


def dl_early_row(episodes: pd.DataFrame, s: Scenario) -> tuple[str, str, str, str]:
    """The grid world's "DL faster than QUICR at first", which the seed does not claim for traffic: is it seen?"""
    window = plots.default_window(s.learning.episodes)
    mean = {a: curves.trailing(curves.seed_matrix(episodes, a)[0].mean(axis=0), window) for a in ("dl", "quicr")}
    above = int((mean["dl"] > mean["quicr"]).sum())
    return ("(a grid-world claim, not made for traffic) DL learns faster than QUICR at first",
            f"the smoothed DL curve is above QUICR's in {above} of {s.learning.episodes} episodes", "—",
            "**not seen**" if above == 0 else f"**seen in {above} episodes**")


def section_scaling(report: Report, key: str, episodes: pd.DataFrame, summary: pd.DataFrame, s: Scenario,
                    label: str, budget: int) -> None:
    """Seed Fig. 9: final performance vs drivers, each algorithm against its own start, the normalised gain."""
    counts = sorted(int(n) for n in s.drivers.count)
    levels = {n: random_level_of(s, n) for n in counts}
    report.figure(plots.scaling(summary, title=label, random_level=levels), f"{key}_scaling.png",
                  f"{label}: final performance (each seed's mean over the last 10 % of episodes) vs drivers; points: "
                  f"mean over {s.learning.seeds} seeds, bars: ± σ over seeds; dashed: the random level")
    rows, gains = [], {}
    for n in counts:
        st = all_stats(episodes, n)
        level = levels[n]
        ratio, ci = (curves.gain_ratio(st["quicr"].final, st["q"].final, level) if st["q"].seeds > 1 else
                     (float(curves.normalised_gain(st["quicr"].final_mean, level)
                            / curves.normalised_gain(st["q"].final_mean, level)), (math.nan, math.nan)))
        q_vs_start = np.array(st["q"].final) - curves.seed_matrix(episodes, "q", n)[0][:, 0]
        row = {"drivers": float(n), "random level": level, "episode 0 (every algorithm)": st["q"].episode0}
        for a in ALGORITHMS:
            row[a] = st[a].final_mean
        for a in ALGORITHMS:
            row[f"gain {a}"] = float(curves.normalised_gain(st[a].final_mean, level))
        row["QUICR/Q gain ratio [95 % CI]"] = f"{ratio:.2f}{_bracket(ci, 2)}"
        row["Q final − Q episode 0 (mean, seeds above)"] = f"{q_vs_start.mean():+.3f} ({int((q_vs_start > 0).sum())}/{q_vs_start.size})"
        rows.append(row)
        gains[n] = {"ratio": ratio, "ci": ci, "stats": st, "q_vs_start": q_vs_start}
    report.add("\"gain a\" is the normalised gain (G − G_random)/(G* − G_random) of a's final performance; the gain "
               "ratio's interval resamples seeds in pairs (percentile bootstrap, 10,000 resamples).", "")
    report.table(pd.DataFrame(rows))
    ok = curves.enough(s.learning.seeds, s.learning.episodes, budget)
    v = (lambda x, partly=False: curves.word(x, partly)) if ok else (lambda x, partly=False: curves.NO_VERDICT)
    first, last = counts[0], counts[-1]
    ratios = [gains[n]["ratio"] for n in counts]
    highs = [gains[n]["ci"][1] for n in counts if math.isfinite(gains[n]["ci"][1])] or [math.nan]
    q_below = [n for n in counts if gains[n]["q_vs_start"].mean() < 0]
    q_gain = {n: curves.normalised_gain(gains[n]["stats"]["q"].final, levels[n]) for n in (first, last)}
    q_ci = {n: curves.interval(q_gain[n]) for n in (first, last)}
    local = [gains[n]["stats"]["local"].final_mean for n in counts]
    quicr = {n: gains[n]["stats"]["quicr"].final for n in (first, last)}
    quicr_ci = {n: curves.interval(quicr[n]) for n in (first, last)}
    upper = f"largest upper 95 % bound {max(highs):.1f}" if math.isfinite(max(highs)) else "no interval: one seed"
    claims = [
        ("QUICR up to ten times better than Q",
         f"ratio of normalised gains QUICR/Q from {min(ratios):.1f} to {max(ratios):.1f}× ({upper}); "
         f"the ratio of final performances is {min(r['quicr'] / r['q'] for r in rows):.2f}–"
         f"{max(r['quicr'] / r['q'] for r in rows):.2f}", "6", v(max(highs) >= 10)),
        ("Q scales badly, ending below its initial level as drivers grow",
         f"Q's normalised gain {q_gain[first].mean():.3f}{_bracket(q_ci[first])} at {first} → "
         f"{q_gain[last].mean():.3f}{_bracket(q_ci[last])} at {last} drivers; Q ends below its own "
         f"episode 0 at {len(q_below)} of {len(counts)} sizes",
         "below its start (mean paired difference < 0) at the largest size; partly: its gain falls (95 % CIs apart)",
         v(bool(q_below) and q_below[-1] == last, partly=q_ci[last][1] < q_ci[first][0])),
        ("Local Q is mostly unaffected by scaling, constant and low",
         f"Local final from {min(local):.3f} to {max(local):.3f}; QUICR's lowest {min(r['quicr'] for r in rows):.3f}",
         "range ≤ 0.05 and below QUICR at every size", v(max(local) - min(local) <= 0.05 and max(local) < min(r['quicr'] for r in rows))),
        ("QUICR scales well, improving with more drivers",
         f"QUICR final {quicr[first].mean():.3f}{_bracket(quicr_ci[first])} at {first} → "
         f"{quicr[last].mean():.3f}{_bracket(quicr_ci[last])} at {last}",
         "the 95 % CIs at the smallest and largest size apart, rising", v(quicr_ci[last][0] > quicr_ci[first][1])),
    ]
    claims_table(report, claims)
    if not ok:
        report.add(f"**No verdicts here:** {budget_text(s)} is below the rule of {curves.MIN_SEEDS} seeds and the full "
                   f"episode budget ({budget}); the abstract study (section 2) needs about 1,500 episodes before Local Q "
                   "declines. The table is descriptive.", "")


def section_single(report: Report, key: str, episodes: pd.DataFrame, s: Scenario, label: str, budget: int,
                   variants: pd.DataFrame | None = None) -> dict:
    """Seed Fig. 10: the single-step problem."""
    drivers = int(s.drivers.count[0])
    level = random_level_of(s, drivers)
    stats = all_stats(episodes)
    report.figure(plots.learning_curves(episodes, title=label, random_level=level), f"{key}_curves.png",
                  f"{label}, {drivers} drivers: performance per episode, {window_text(s)}; line: mean over "
                  f"{s.learning.seeds} seeds, band: ± σ over seeds; dashed: the random level {level:.3f}"
                  + ("; markers: greedy (ε = 0) evaluation" if s.learning.eval_every else ""))
    report.table(curves.stats_table(stats, level))
    ok = curves.enough(s.learning.seeds, s.learning.episodes, budget)
    v = (lambda x, partly=False: curves.word(x, partly)) if ok else (lambda x, partly=False: curves.NO_VERDICT)
    final = {a: st.final for a, st in stats.items()}
    same, cmp = curves.identical(final["dl"], final["quicr"])
    falls, falls_cmp = curves.rises_then_falls(stats["local"])
    high, high_cmp = curves.above(final["quicr"], final["q"])
    n = s.learning.episodes
    significant = cmp.p_value < curves.ALPHA
    claims = [
        ("DL performs nearly identically to QUICR",
         f"DL − QUICR: {cmp.text()}" + (" — a significant difference" if significant else "")
         + ("; it depends on DL's counterfactual road, see the next table" if variants is not None else ""),
         "3", v(same, partly=significant and abs(cmp.difference) < 2 * curves.MARGIN)),
        ("Local Q reaches a reasonable level, then declines",
         f"peak {stats['local'].peak:.3f} at episode {stats['local'].peak_episode}; peak window − final: {falls_cmp.text()}",
         "4", v(falls)),
        ("Q learns slowly", f"episodes to 90 % (median): Q {curves.speed_text(stats['q'].to_level, n)}, QUICR "
         f"{curves.speed_text(stats['quicr'].to_level, n)}", "5", v(curves.learns_slowly(stats["q"], stats["quicr"]))),
        ("QUICR learns quickly to a high value",
         f"QUICR reaches 90 % at median episode {curves.censored_median(stats['quicr'].to_level):.0f}; QUICR − Q final: "
         f"{high_cmp.text()}", "2 (against Q)", v(high)),
    ]
    claims_table(report, claims)
    if variants is not None:
        report.add(
            "**DL's counterfactual in the single-step problem.** Eq. 10 replaces the driver's state by \"the state entered "
            "by taking action zero\". In the multi-step problem action 0 is *stay*, so the counterfactual is the previous "
            "road. With T = 1 there is no previous decision: the built-in `dl` uses the driver's random *start road* (drawn "
            "each episode, never observed by the learner); read literally, action 0 of the single-step problem is *road 0*; "
            "any other fixed road is as defensible. All are aligned within the step (the counterfactual term does not depend "
            "on the driver's choice), so they share equilibria (section 5), but they differ in variance and sensitivity. "
            "The option is `quicr_traffic.rewards.dl_counterfactual(kind, road)`; same seeds, draws and budget as above:", "")
        report.table(variants)
        verdicts = set(variants["verdict (rule 3)"])
        report.add("The verdict on \"DL ≈ QUICR in the single-step problem\" **depends on this choice**: "
                   + ("the variants disagree (" + ", ".join(sorted(verdicts)) + ")." if len(verdicts) > 1
                      else f"here every variant gives {next(iter(verdicts))}."), "")
    return stats


def dl_variants(s: Scenario, data_dir: Path, quicr_final: np.ndarray, start_final: np.ndarray) -> pd.DataFrame:
    """Single-step DL with its counterfactual at the start road (the study's own runs), road 0, and other fixed roads."""
    from quicr_traffic.learners import train
    from quicr_traffic.rewards import dl_counterfactual

    drivers = int(s.drivers.count[0])
    problem = s.problem(drivers)
    cache = data_dir / "dl_counterfactual"
    cache.mkdir(parents=True, exist_ok=True)
    rows = []
    options = [("start road (built-in `dl`)", None)] + [(f"fixed road {r}" + (" (literal eq. 10)" if r == 0 else ""), r)
                                                        for r in (0, 4, 8)]
    cap, wts = road_arrays(s, drivers)
    for name, road in options:
        if road is None:
            final = start_final
        else:
            path = cache / f"road{road}_{s.digest()[:16]}.npy"
            if path.exists():
                final = np.load(path)
            else:
                result = train(problem, dl_counterfactual("road", road), s.learning.episodes, seed=s.learning.seed,
                               trials=s.learning.seeds, config=s.learning_config())
                final = curves.final_per_seed(result.global_reward / result.optimum)
                np.save(path, final)
        same, cmp = curves.identical(final, quicr_final)
        rows.append({"DL counterfactual": name,
                     "road (w, c)": "—" if road is None else f"{road} ({wts[road]:g}, {cap[road]:.2f})",
                     "final": f"{final.mean():.3f} ± {final.std(ddof=1):.3f}",
                     "DL − QUICR (paired)": cmp.text(),
                     "verdict (rule 3)": curves.word(same, partly=cmp.p_value < curves.ALPHA and abs(cmp.difference) < 2 * curves.MARGIN)})
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- section 4 (4.1-4.4)


#: Each SUMO study's full episode budget (rule 1): the shipped ``sumo_highway``'s 1000, 2000 for the scaling sweep.
SUMO_BUDGET = {"sumo_50": 1000, "sumo_scaling": 2000, "sumo_single": 1000}


def section_sumo(report: Report, data: dict, specs: dict[str, Scenario]) -> None:
    """SUMO versions of the three experiments, side by side with the abstract model."""
    ep50, _ = data["sumo_50"]
    budgets = "; ".join(f"{k}: {budget_text(specs[k])}" for k in SUMO)
    short = [k for k in SUMO if not curves.enough(specs[k].learning.seeds, specs[k].learning.episodes, SUMO_BUDGET[k])]
    report.add(f"**What ran.** The SUMO highway studies ran at {budgets}. Rule 1 asks for ≥ {curves.MIN_SEEDS} seeds and "
               "the scenario's full budget (10 seeds × 1,000 episodes for `sumo_highway`, 10 × 2,000 for scaling).", "")
    if short:
        report.add(
            f"Below it: {', '.join(f'`{k}`' for k in short)}. Those claims get **no verdict** and their numbers, paired CIs "
            "included, are descriptive: on the shared 2-core machine the full budget did not fit this revision's CPU time "
            "(a 500-driver SUMO episode costs about 10× a 50-driver one).", "")
    report.add("### 4.1 Fig. 8 on SUMO", "")
    section_fig8(report, "sumo_50", ep50, specs["sumo_50"], "SUMO highway", budget=SUMO_BUDGET["sumo_50"])
    report.add("### 4.2 Fig. 9 on SUMO", "")
    eps, sums = data["sumo_scaling"]
    s = specs["sumo_scaling"]
    report.add(
        f"This study ran {budget_text(s)} at {', '.join(str(n) for n in s.drivers.count)} drivers: enough for the lane-"
        "change statistics of 4.4 (500 drivers included), not for learning curves; 10 seeds × 2,000 episodes would "
        f"cost {10 * 2000 / (s.learning.seeds * s.learning.episodes):.0f}× its CPU time (§7.3).", "")
    section_scaling(report, "sumo_scaling", eps, sums, s, "SUMO highway scaling", budget=SUMO_BUDGET["sumo_scaling"])
    report.add("### 4.3 Fig. 10 on SUMO", "")
    ep1, _ = data["sumo_single"]
    section_single(report, "sumo_single", ep1, specs["sumo_single"], "SUMO single step", budget=SUMO_BUDGET["sumo_single"])

    report.add(
        "### 4.4 Abstract model and SUMO side by side", "",
        "Each SUMO study is paired with an abstract run of the *same* scenario (roads, drivers, episodes, "
        "seeds). Both draw start roads and exploration from the same random streams, so where they differ, "
        "SUMO's dynamics (refused or delayed lane changes, car following) made the difference. The paired column "
        "compares seed with seed (sign-flip test and 95 % bootstrap CI of SUMO − abstract).", "",
    )
    rows = []
    for key in SUMO:
        sumo_ep, sumo_sum = data[key]
        abs_ep, _ = data[key + "_abstract"]
        for drivers in sorted(set(sumo_ep["drivers"])):
            for algorithm in ALGORITHMS:
                sumo_final = curves.final_per_seed(curves.seed_matrix(sumo_ep, algorithm, drivers)[0])
                abs_final = curves.final_per_seed(curves.seed_matrix(abs_ep, algorithm, drivers)[0])
                mine = sumo_ep[(sumo_ep["algorithm"] == algorithm) & (sumo_ep["drivers"] == drivers)]
                requested = mine["requested_shifts"].sum()
                gap = curves.compare(sumo_final, abs_final).text()
                rows.append({
                    "study": f"{key} (n={drivers})", "algorithm": algorithm,
                    "abstract_mean": abs_final.mean(), "abstract_std": abs_final.std(ddof=1) if abs_final.size > 1 else 0.0,
                    "sumo_mean": sumo_final.mean(), "sumo_std": sumo_final.std(ddof=1) if sumo_final.size > 1 else 0.0,
                    "SUMO − abstract (paired)": gap, "gap": (sumo_final - abs_final).mean(),
                    "shifts completed": mine["completed_shifts"].sum() / requested if requested else float("nan"),
                    "requested / episode": requested / len(mine),
                    "collisions": float(mine["collisions"].sum()), "teleports": float(mine["teleports"].sum()),
                    "mean speed (m/s)": mine["mean_speed"].mean(),
                })
    side = pd.DataFrame(rows)
    focus = side[side["study"].str.startswith(("sumo_50", "sumo_single"))]
    report.figure(figures.abstract_vs_sumo(focus), "abstract_vs_sumo.png",
                  "Final performance (last 10 % of episodes), abstract model (light) vs SUMO (hatched), same seeds and "
                  "draws; bars: mean over seeds, whiskers: ± σ over seeds")
    report.table(side.drop(columns=["abstract_std", "sumo_std", "gap"]).rename(
        columns={"abstract_mean": "abstract final", "sumo_mean": "SUMO final"}))
    side["drivers"] = side["study"].str.extract(r"n=(\d+)")[0].astype(int)
    completion = side[side["study"].str.startswith(("sumo_50", "sumo_scaling"))].groupby("drivers")["shifts completed"].mean()
    worst = side.loc[side["gap"].abs().idxmax()]
    report.add(
        "Blocked lane changes grow with density: SUMO completed "
        + ", ".join(f"{rate:.1%} at {n} drivers" for n, rate in completion.items())
        + " of the requested shifts (multi-step studies, all algorithms). What this cost the learners: "
        f"the mean |SUMO − abstract| gap in final performance is {side['gap'].abs().mean():.3f}, "
        f"the largest {worst['gap']:+.3f} ({worst['algorithm']}, {worst['study']}); "
        f"QUICR's largest is {side[side['algorithm'] == 'quicr']['gap'].abs().max():.3f}. "
        f"Collisions and teleports: {int(side['collisions'].sum())} and {int(side['teleports'].sum())}.",
        "",
    )
    multi = pd.concat([data["sumo_50"][0], data["sumo_scaling"][0]], ignore_index=True)
    window = 20
    report.figure(figures.shift_completion(multi, window=window), "sumo_shift_completion.png",
                  f"SUMO, multi-step studies at every driver count (50: sumo_50; 40–500: sumo_scaling): fraction of "
                  f"requested lane shifts completed within the decision interval, per algorithm, trailing {window}-episode "
                  "window, all seeds pooled")


# --------------------------------------------------------------------------- section 5


def section_tragedy(report: Report, data: dict, specs: dict[str, Scenario], quick: bool) -> None:
    """The reward games: occupancy, equilibria of every game, price of anarchy, where learners ended."""
    ep50, _ = data["abstract_50"]
    s50 = specs["abstract_50"]
    drivers = int(s50.drivers.count[0])
    capacity, weight = road_arrays(s50, drivers)
    optimum = optimal_allocation(drivers, capacity, weight)
    report.figure(figures.occupancy_heatmaps(ep50, capacity, ("local", "quicr"), weight=weight,
                                             optimum=optimum.occupancy),
                  "tragedy_heatmap.png",
                  f"Occupancy over capacity k_j/c_j per road during learning, {drivers} drivers, mean over "
                  f"{s50.learning.seeds} seeds in bins of {s50.learning.episodes // 40} episodes; road labels give "
                  "(w_j, c_j); the right-hand strip (★) is the exact optimum k*_j/c_j")
    last = ep50[(ep50.get("phase", "train") == "train") & (ep50["episode"] >= int(0.9 * s50.learning.episodes))]
    columns = [f"k_{j}" for j in range(len(capacity))]
    table = pd.DataFrame({"road": range(len(capacity)), "weight w_j": weight, "capacity c_j": capacity,
                          "optimum k_j": optimum.occupancy.astype(float)})
    for algorithm in ("local", "quicr"):
        table[f"{algorithm} k_j (final)"] = last[last["algorithm"] == algorithm][columns].mean().to_numpy()
        table[f"{algorithm} k_j / c_j"] = table[f"{algorithm} k_j (final)"] / capacity
    report.add("Multi-step, end of learning (last 10 % of episodes, mean over seeds) against the exact optimum:", "")
    report.table(table, ".2f")

    starts = 20 if quick else 200
    s1 = specs["abstract_single"]
    n1 = int(s1.drivers.count[0])
    cap1, w1 = road_arrays(s1, n1)
    eq = games.equilibria_table(n1, cap1, w1, starts)
    report.add(
        f"**The games.** Each learner is paid its own reward, so it plays its own game: Q the *global* game, local Q "
        "the *local* game (the whole road's utility f_j(k_j)), QUICR the *quicr* game (its marginal contribution), DL "
        "the *dl* game and the selfish learner the *per_driver* game (w_j e^(−k_j/c_j)). Each is a congestion game "
        "with a potential, so best-response dynamics end at a pure Nash equilibrium. Below: the equilibria reached "
        f"from {starts} uniform random starts per game ({n1} drivers; uniqueness means all {starts} runs ended in the "
        "same allocation, which is evidence, not proof), and the price of anarchy G*/G(worst equilibrium found). "
        "global, quicr and dl share one payoff table (a move changes every one of them by ΔG), hence the same "
        "equilibria; for dl this holds for *any* fixed counterfactual road, the start road included, because the "
        "counterfactual term does not depend on the driver's choice.", "")
    learned_rows = []
    selfish_ep, _ = data["abstract_single_selfish"]
    reached: dict[str, dict[str, float]] = {}
    for algorithm in ("q", "local", "quicr", "dl", "per_driver"):
        one = games.learned_outcome(selfish_ep if algorithm == "per_driver" else data["abstract_single"][0],
                                    algorithm, cap1, w1)
        reached.setdefault(algorithm, {})["single-step"] = one["performance"]
        multi = games.learned_outcome(ep50, algorithm, capacity, weight) if algorithm in set(ep50["algorithm"]) else None
        if multi is not None:
            reached[algorithm]["multi-step"] = multi["performance"]
        game = games.GAME_OF[algorithm]
        row = eq.set_index("game").loc[game]
        learned_rows.append({
            "learner": algorithm, "its game": game, "worst equilibrium G/G*": row["worst G/G*"],
            "price of anarchy": row["price of anarchy"],
            "single-step: learned G/G*": one["performance"],
            "single-step: moves to an equilibrium (median)": one["moves"],
            "multi-step: learned G/G*": multi["performance"] if multi else math.nan,
            "multi-step: moves to an equilibrium (median)": multi["moves"] if multi else math.nan,
            "multi-step: G/G* of that equilibrium": multi["equilibrium reached"] if multi else math.nan,
        })
    report.table(eq.drop(columns=["_values"]))
    report.figure(games.figure(eq, reached), "nash_equilibria.png",
                  f"G/G* of every equilibrium found per reward game (bars; best-response dynamics from {starts} random "
                  f"starts, {n1} drivers) and where each learner ended (circle: single-step, square: multi-step "
                  "T = 8; mean over seeds of the last 10 % of episodes)")
    report.add("Each learner beside its game's equilibrium. From every final episode's allocation (last 10 %), "
               "best-response dynamics of the learner's *own* game run to an equilibrium; \"moves\" is the median "
               "number of single-driver moves that takes (0: the learner sat at an equilibrium of its game):", "")
    report.table(pd.DataFrame(learned_rows))
    local_single = games.learned_outcome(data["abstract_single"][0], "local", cap1, w1)
    local_multi = games.learned_outcome(ep50, "local", capacity, weight)
    top = int(np.argmax(local_single["occupancy"]))
    heavy = np.argsort(local_multi["occupancy"])[::-1][:2]
    loc = eq.set_index("game").loc["local"]
    report.add(
        f"**Reading.** Single-step local Q puts {local_single['occupancy'][top]:.1f} of {n1} drivers on road {top}: its "
        f"G/G* of {local_single['performance']:.3f} is the local game's equilibrium (G/G* {loc['worst G/G*']:.3f}, price "
        f"of anarchy {loc['price of anarchy']:.1f}) plus exploration. The Tragedy of the Commons the seed describes is "
        "this game, not the per-driver one (equilibrium "
        f"{eq.set_index('game').loc['per_driver', 'worst G/G*']:.3f} of G*, which the selfish learner approaches). "
        f"In the multi-step problem (T = 8, so every road is reachable from every start and the games on final "
        f"allocations are the same) local Q ends at {local_multi['performance']:.3f} with "
        f"{local_multi['occupancy'][heavy[0]]:.1f} drivers on road {heavy[0]} and {local_multi['occupancy'][heavy[1]]:.1f} "
        f"on road {heavy[1]}: short of its game's equilibrium, a median of {local_multi['moves']:.0f} selfish moves away "
        f"from it (which would end at {local_multi['equilibrium reached']:.3f} of G*). Reaching road 8 takes up to 8 consecutive right moves, each explored with ε = 0.05, and the "
        "learners see only their own (time, road) state; the multi-step learners sit between the random level and "
        "their games' equilibria rather than at them. The aligned learners' equilibria are local optima of G; QUICR "
        "gets closest to the global one. DL's multi-step reward also depends on the road at step T − 1, which a game on "
        "final allocations cannot express; its through-time misalignment is measured in section 6.", "")


# --------------------------------------------------------------------------- section 6


ALIGNMENT_NOTE = (
    "States are sampled from learned trajectories (the last episodes of trained policies; on SUMO, the lanes SUMO "
    "produced). A deviation changes one driver's action at one random step and replays its later actions on the "
    "abstract dynamics. **Alignment** is the fraction of deviations (with ΔG ≠ 0) where the driver's own reward "
    "changes with the sign of ΔG; **sensitivity** is the mean |Δ reward| from the driver's own deviation over the "
    "mean |Δ reward| when all other drivers deviate once.\n\n"
    "**QUICR's alignment of 1.000 is an identity here, not a measurement.** Only the last step pays, and QUICR's "
    "reward is d_i = G(k) − G(k − e_i): the second term does not contain driver i, so any change of driver i alone "
    "changes d_i by exactly ΔG. The same holds for Q (its reward is G). What is measured, not implied, is the "
    "alignment of local and DL, all sensitivities, and how alignment depends on the step of the deviation (alignment "
    "through time)."
)


def section_alignment(report: Report, specs: dict[str, Scenario], quick: bool) -> None:
    """Alignment and sensitivity with CIs over seeds, through time, and the seed's Fig. 1."""
    from quicr_traffic import alignment
    from quicr_traffic.stats import bootstrap_ci, paired_comparison

    s = specs["abstract_50"]
    n = int(s.drivers.count[0])
    problem = s.problem(n)
    seeds = 3 if quick else 10
    episodes = 300 if quick else s.learning.episodes
    per_seed = 10 if quick else 40
    rng = np.random.default_rng(1)
    rows, steps = [], []
    for policy in ALGORITHMS:
        sample = alignment.sample_learned_episodes(problem, policy, episodes=episodes, seeds=seeds,
                                                   samples=per_seed * seeds, config=s.learning_config())
        for seed in range(seeds):
            mask = sample.trial == seed
            roads, actions = sample.roads[mask], sample.actions[mask]
            own = alignment.draw_deviations(actions, problem.actions, rng)
            others = alignment.draw_deviations(actions, problem.actions, rng)
            fx = alignment.deviation_effects(roads, actions, problem, own, others)
            rows.append(alignment.summarize(fx).assign(policy=policy, seed=seed))
            steps.append(alignment.alignment_by_step(fx, own.step).assign(policy=policy, seed=seed))
    measured = pd.concat(rows, ignore_index=True)
    by_step = pd.concat(steps, ignore_index=True)

    def ci_text(values: np.ndarray) -> str:
        values = values[np.isfinite(values)]
        if values.size < 2:
            return "—"
        lo, hi = bootstrap_ci(values)
        return f"{values.mean():.3f} [{lo:.3f}, {hi:.3f}]"

    table = []
    for (policy, scheme), g in measured.groupby(["policy", "scheme"], sort=False):
        table.append({"policy (trained by)": policy, "scheme": scheme,
                      "alignment [95 % CI]": ci_text(g["alignment"].to_numpy()),
                      "within the last step": ci_text(g["alignment_last_step"].to_numpy()),
                      "sensitivity [95 % CI]": ci_text(g["sensitivity"].to_numpy())})
    report.add(f"Abstract model, {n} drivers: {seeds} seeds × {episodes} training episodes per policy, {per_seed} "
               "sampled episodes per seed, one own and one others' deviation per (episode, driver); intervals are 95 % "
               "percentile bootstrap CIs over seeds (the seed is the unit).", "")
    report.table(pd.DataFrame(table))

    own_rows = []
    for policy in ("quicr", "dl"):
        mine = measured[measured["policy"] == policy]
        dl = mine[mine["scheme"] == "dl"].sort_values("seed")["sensitivity"].to_numpy()
        qu = mine[mine["scheme"] == "quicr"].sort_values("seed")["sensitivity"].to_numpy()
        own_rows.append({"states of": policy, "DL sensitivity": ci_text(dl), "QUICR sensitivity": ci_text(qu),
                         "DL − QUICR (paired by seed)": paired_comparison(dl, qu).text()})
    dl_own = measured[(measured["policy"] == "dl") & (measured["scheme"] == "dl")]["sensitivity"].to_numpy()
    qu_own = measured[(measured["policy"] == "quicr") & (measured["scheme"] == "quicr")]["sensitivity"].to_numpy()
    report.add("**DL against QUICR sensitivity.** The comparison depends on whose states are sampled, so both are "
               "shown, and each learner under its *own* policy:", "")
    report.table(pd.DataFrame(own_rows))
    report.add(f"Each under its own policy: DL {ci_text(dl_own)} on DL's states, QUICR {ci_text(qu_own)} on QUICR's "
               "(different states: not paired).", "")

    pooled = by_step.groupby(["scheme", "step"], sort=False).apply(
        lambda g: pd.Series({"alignment": np.average(g["alignment"].fillna(0), weights=g["samples"]) if g["samples"].sum() else np.nan,
                             "samples": g["samples"].sum()}), include_groups=False).reset_index()
    report.figure(figures.alignment_through_time(pooled, problem.horizon), "alignment_through_time.png",
                  "Alignment through time: fraction of deviations at step t whose reward change has the sign of ΔG, per "
                  f"scheme, pooled over the four learned policies and {seeds} seeds each (abstract, {n} drivers, T = "
                  f"{problem.horizon}); a deviation at t < T − 1 changes the final road through the later steps")
    wide = pooled.pivot(index="step", columns="scheme", values="alignment").reset_index()
    wide["step"] = wide["step"].astype(float)
    report.table(wide[["step"] + [c for c in ("global", "local", "quicr", "dl") if c in wide.columns]])
    dl_steps = pooled[pooled["scheme"] == "dl"].set_index("step")["alignment"]
    report.add(f"DL is aligned at the last step ({dl_steps.iloc[-1]:.3f}) and not before it "
               f"({dl_steps.iloc[:-1].min():.3f}–{dl_steps.iloc[:-1].max():.3f}): aligned within a step, not through "
               "time, as seed Sec. 3.4 argues. Local is not aligned at any step.", "")

    fig1 = alignment.figure1_example()
    report.add("**The seed's Fig. 1, exactly.** The figure gives no numbers; `quicr_traffic.alignment.figure1_example` "
               "builds the two-step, two-action tree on the reward layer with leaf rewards G = 10, 8, 5, 0 (an instance "
               "with the caption's properties; action 0 is \"right\", as in the seed), and "
               "`tests/test_alignment.py::test_figure1_example_exactly` asserts every statement of the caption:", "")
    report.table(fig1.rename(columns={"first_step_value_G": "Q(first move) under G", "first_step_value_d": "… under d",
                                      "first_step_value_dl": "… under dl"}))
    report.figure(figures.figure1_tree(fig1), "figure1_example.png",
                  "Seed Fig. 1 reproduced: G, d (QUICR) and dl at the four leaves of the two-step tree; dotted: the dl "
                  "counterfactual (the leaf \"right\" reaches from the same node). G and d are maximised by left, left; "
                  "dl by right, left")

    sumo = sumo_learned_episodes(specs["sumo_50"], episodes=30 if quick else 300, keep=10 if quick else 100)
    srows = []
    for policy, sample in sumo.items():
        t = alignment.measure(specs["sumo_50"].problem(n), sample, rng)
        srows.append(t.assign(policy=policy))
    sumo_table = pd.concat(srows, ignore_index=True)
    report.add(f"SUMO highway, {n} drivers, one seed × {30 if quick else 300} episodes per policy, its last "
               f"{10 if quick else 100} episodes (one seed: no interval):", "")
    report.table(sumo_table[["policy", "scheme", "alignment", "alignment_samples", "alignment_last_step", "sensitivity"]])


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


# --------------------------------------------------------------------------- section 7


def section_benchmarks(report: Report, quick: bool, run: bool) -> None:
    report.add("## 7. Performance of the software", "")
    if not run:
        report.add("(Benchmarks skipped: `--skip-benchmarks`.)", "")
        return
    report.add("### 7.1 Core learners", "", "`python benchmarks/bench_core.py" + (" --quick" if quick else "") + "`:", "")
    report.add("```", run_benchmark([sys.executable, "benchmarks/bench_core.py"] + (["--quick"] if quick else [])), "```", "")
    report.add("### 7.2 SUMO: learning loop against raw libsumo, and TraCI", "")
    command = [sys.executable, "-m", "benchmarks.bench_sumo", "--reps", "3" if quick else "15"]
    report.add(f"`python -m benchmarks.bench_sumo --reps {command[-1]}`:", "")
    report.add("```", run_benchmark(command), "```", "")


def section_timings(report: Report, data_dir: Path) -> None:
    report.add("### 7.3 Time of the studies", "",
               "Wall time of each study's runs as last computed (`timing.json` in its data folder); the machine is "
               "shared, so these are upper bounds of the work:", "")
    rows = []
    for path in sorted(data_dir.glob("*/timing.json")):
        v = json.loads(path.read_text())
        if "seconds" not in v:
            continue
        rows.append({"study": path.parent.name, "runs": float(v["runs"]), "wall seconds": v["seconds"],
                     "workers": float(v["workers"]), "computed in one go": "yes" if v.get("complete") else "no (resumed)"})
    if rows:
        frame = pd.DataFrame(rows)
        report.table(frame, ".1f")
        report.add(f"Total: {frame['wall seconds'].sum():.0f} s.", "")


def run_benchmark(command: list[str]) -> str:
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, check=False)
    lines = [line for line in done.stdout.splitlines() if "pyarrow" not in line and "Try to uninstall" not in line]
    if done.returncode != 0:
        lines.append(f"(benchmark failed with exit code {done.returncode}: {done.stderr.strip().splitlines()[-1:]})")
    return "\n".join(lines)


# --------------------------------------------------------------------------- header and scope


def section_scope(report: Report, quick: bool) -> None:
    mode = "quick (`python -m analysis --quick`): NOT the report's figures" if quick else "full (`python -m analysis`)"
    report.add(
        "# QUICR-learning on traffic congestion: what is consistent with the seed, abstract and on SUMO", "",
        f"Generated by `analysis/make_report.py`, mode: {mode}, on {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, "
        f"{software_versions()}, on {cpu_name()}. Every figure and number below was computed from the runs listed in "
        "the appendix; nothing is hand-edited. Sections can be rebuilt one at a time (`python -m analysis --only KEY`, "
        "keys in the appendix); each section states when it was generated.", "",
        "## Scope", "",
        "* **What \"consistent\" means.** The seed paper (Sections 3–6) has no figure data and no road set; its traffic "
        "results are sentences about curves. A verdict here says whether the qualitative sentence holds in our runs. "
        "None of the seed's numbers can be *reproduced*, so the report says \"consistent with\", never \"reproduced\".",
        "* **Covered:** the traffic experiments (seed Sec. 5–6, Figs. 8–10) on the abstract road model (sections 1–3) "
        "and on SUMO (section 4: a free-flow 9-lane highway, 4.1–4.4, and a congestible ring, 4.5); the reward games "
        "behind the Tragedy of the Commons (section 5); alignment and sensitivity (Sec. 3.3–3.4, Fig. 1; section 6); "
        "the grid world (Sec. 4, Figs. 2–7) in section 8.",
        "* **Not covered:** Sec. 2's centralised and full-state formulations (no experiment in the seed), and the "
        "seed's figures themselves (there is nothing to overlay).",
        "* **The project's choices, not the seed's:** the road set (9 roads, weights [1, 5, 10] repeated, capacities "
        "[167, 83, 33, 17, 9, 17, 33, 83, 167] × n/500) follows the lane domain of the difference-rewards traffic "
        "literature the seed builds on (the seed names weights and capacities but gives no values; we found no source "
        "in the seed to check these numbers against, so they are the project's choice: high-weight roads of every "
        "size, so that selfish drivers crowd the beneficial ones). T = 8 is the smallest horizon at which every one of the 9 roads is "
        "reachable from every start road, so the optimum does not depend on where drivers start; the seed gives no T. "
        "Both are sensitivity-tested in the robustness section.",
        "",
        "### Definitions and verdict rules", "",
        curves.DEFINITIONS, "", curves.RULES, "",
    )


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


def _relative(path: Path) -> str:
    """``path`` relative to the repository when it lies inside it (a report names no machine's paths)."""
    try:
        return str(Path(path).resolve().relative_to(ROOT.resolve()))
    except ValueError:
        return Path(path).name


# --------------------------------------------------------------------------- the section registry


@dataclass(frozen=True)
class Section:
    """One marker-delimited part of REPORT.md: the studies it reads and how it is written."""

    key: str
    studies: tuple[str, ...]
    write: Callable[["Context", Report], None]
    help: str


@dataclass
class Context:
    args: argparse.Namespace
    out: Path
    specs: dict[str, Scenario]
    data: dict = field(default_factory=dict)


def all_specs(quick: bool) -> dict[str, Scenario]:
    specs = studies(quick)
    for key in SUMO:
        specs[key + "_abstract"] = abstract_counterpart(specs[key])
    single = specs["abstract_single"]
    specs["abstract_single_selfish"] = replace(single, name=single.name + "-selfish",
                                               learning=replace(single.learning, algorithms=("per_driver",),
                                                                eval_every=0))
    return specs


def _write_fig8(ctx: Context, report: Report) -> None:
    report.add("## 1. Seed Fig. 8: abstract model, 50 drivers", "")
    episodes, _ = ctx.data["abstract_50"]
    s = ctx.specs["abstract_50"]
    section_fig8(report, "abstract_50", episodes, s, "Abstract model", budget=2000)
    report.table(pd.DataFrame([dl_early_row(episodes, s)], columns=["seed's claim", "measured here", "rule", "verdict"]))


def _write_scaling(ctx: Context, report: Report) -> None:
    report.add("## 2. Seed Fig. 9: scaling from 40 to 500 drivers", "")
    section_scaling(report, "abstract_scaling", *ctx.data["abstract_scaling"], ctx.specs["abstract_scaling"],
                    "Abstract model scaling", budget=2000)
    report.add(SCALING_NOTE, "")


def _write_single(ctx: Context, report: Report) -> None:
    report.add("## 3. Seed Fig. 10: the single-step problem", "")
    episodes, _ = ctx.data["abstract_single"]
    s = ctx.specs["abstract_single"]
    quicr = curves.final_per_seed(curves.seed_matrix(episodes, "quicr")[0])
    start = curves.final_per_seed(curves.seed_matrix(episodes, "dl")[0])
    variants = dl_variants(s, ctx.out / "data", quicr, start)
    section_single(report, "abstract_single", episodes, s, "Abstract single step", budget=2000, variants=variants)


def _write_sumo(ctx: Context, report: Report) -> None:
    report.add("## 4. The same on SUMO", "")
    section_sumo(report, ctx.data, ctx.specs)


def _write_tragedy(ctx: Context, report: Report) -> None:
    report.add("## 5. The Tragedy of the Commons: the reward games", "")
    section_tragedy(report, ctx.data, ctx.specs, ctx.args.quick)


def _write_alignment(ctx: Context, report: Report) -> None:
    report.add("## 6. Alignment and sensitivity, measured", "", ALIGNMENT_NOTE, "")
    section_alignment(report, ctx.specs, ctx.args.quick)


def _write_benchmarks(ctx: Context, report: Report) -> None:
    section_benchmarks(report, ctx.args.quick, run=not ctx.args.skip_benchmarks)


def _write_timings(ctx: Context, report: Report) -> None:
    section_timings(report, ctx.out / "data")


def _write_scope(ctx: Context, report: Report) -> None:
    section_scope(report, ctx.args.quick)


def _external(module: str) -> Callable[[Context, Report], None]:
    """A section written by another module's ``report_section(out, quick, workers) -> str``."""

    def write(ctx: Context, report: Report) -> None:
        if importlib.util.find_spec(f"analysis.{module}") is None:
            return
        text = importlib.import_module(f"analysis.{module}").report_section(ctx.out, ctx.args.quick, ctx.args.workers)
        report.add(text.rstrip("\n"), "")

    return write


def _write_gridworld(ctx: Context, report: Report) -> None:
    grid_specs = gridworld.grid_studies(ctx.args.quick)
    grid_data, grid_timings = run_all(grid_specs, ctx.out / "data", ctx.args.workers)
    gridworld.section(report, grid_data, grid_specs, ctx.args.quick)
    report.add("### 8.7 Speed", "")
    if not ctx.args.skip_benchmarks:
        command = [sys.executable, "benchmarks/bench_grid.py"] + (["--quick"] if ctx.args.quick else [])
        report.add("`python benchmarks/bench_grid.py" + (" --quick" if ctx.args.quick else "") + "` (numba kernel vs the "
                   "vectorised numpy reference, one core):", "")
        report.add("```", run_benchmark(command), "```", "")
    rows = [{"study": k, "runs": v["runs"], "wall seconds": v["seconds"], "workers": v["workers"],
             "computed in one go": "yes" if v.get("complete") else "no (resumed)"} for k, v in grid_timings.items()]
    report.table(pd.DataFrame(rows), ".1f")


def _write_appendix(ctx: Context, report: Report) -> None:
    quick = " --quick" if ctx.args.quick else ""
    report.add("## Appendix: the studies and the sections", "",
               f"Produced by `python -m analysis{quick}`; results under `{_relative(ctx.out / 'data')}` "
               "(one folder per study, resumable). Seeds are trial indices 0 … seeds−1 of run seed 0.", "")
    times = _section_times(ctx.out)

    def study_time(keys: tuple[str, ...]) -> float:
        files = [ctx.out / "data" / k / "timing.json" for k in keys]
        return sum(json.loads(f.read_text())["seconds"] for f in files if f.exists()) if keys else math.nan

    rows = [{"key": s.key, "section": s.help, "studies": ", ".join(s.studies) or "—",
             "its studies: wall s (as last computed)": study_time(s.studies),
             "the section itself: wall s": times.get(s.key, {}).get("seconds", math.nan),
             "last generated (UTC)": times.get(s.key, {}).get("at", "—")} for s in SECTIONS]
    report.add("Sections, rebuilt one at a time with `python -m analysis --only KEY [KEY ...]`: wall time of the "
               "studies each reads (when they were computed; a study shared by two sections is listed under both) and "
               "of the section's own work (tests, training of its own, figures) at its last rebuild, measured on this "
               "shared 2-core machine with other jobs running:", "")
    report.table(pd.DataFrame(rows), ".0f")
    for key, s in ctx.specs.items():
        report.add(f"<details><summary>{key}</summary>", "", "```toml", to_toml(s).strip(), "```", "</details>", "")


SECTIONS: tuple[Section, ...] = (
    Section("scope", (), _write_scope, "title, header, scope, definitions and verdict rules"),
    Section("fig8", ("abstract_50",), _write_fig8, "1. seed Fig. 8, abstract"),
    Section("scaling", ("abstract_scaling",), _write_scaling, "2. seed Fig. 9, abstract"),
    Section("single", ("abstract_single",), _write_single, "3. seed Fig. 10, abstract, DL counterfactuals"),
    Section("sumo", SUMO + tuple(k + "_abstract" for k in SUMO), _write_sumo, "4.1–4.4 the SUMO highway"),
    Section("ring", (), _external("ring_study"), "4.5 the SUMO ring (analysis/ring_study.py)"),
    Section("tragedy", ("abstract_50", "abstract_single", "abstract_single_selfish"), _write_tragedy,
            "5. the reward games and their equilibria"),
    Section("alignment", (), _write_alignment, "6. alignment and sensitivity, seed Fig. 1"),
    # ---- The robustness grid and the rules study are other modules' sections (Major 7 and the rules issue):
    # ---- analysis.robustness.report_section(out, quick, workers) and analysis.rules_study.report_section(...).
    # ---- Each is called only once its module exists (importlib find_spec), so this branch runs without them.
    Section("robustness", (), _external("robustness"), "robustness grid (analysis/robustness.py)"),
    Section("rules", (), _external("rules_study"), "learning rules (analysis/rules_study.py)"),
    Section("benchmarks", (), _write_benchmarks, "7.1–7.2 benchmarks"),
    Section("timings", (), _write_timings, "7.3 time of the studies"),
    Section("gridworld", (), _write_gridworld, "8. the grid world (analysis/gridworld.py)"),
    Section("appendix", (), _write_appendix, "appendix: scenarios and section times"),
)
ORDER = tuple(s.key for s in SECTIONS)
BY_KEY = {s.key: s for s in SECTIONS}


def start_marker(key: str) -> str:
    return f"<!-- section:{key} -->"


def end_marker(key: str) -> str:
    return f"<!-- /section:{key} -->"


def split_sections(text: str) -> dict[str, str]:
    """The marker-delimited sections of a report, by key (markers excluded)."""
    out = {}
    for match in re.finditer(r"<!-- section:([a-z0-9_]+) -->\n(.*?)<!-- /section:\1 -->", text, flags=re.S):
        out[match.group(1)] = match.group(2)
    return out


def legacy_sections(text: str) -> dict[str, str]:
    """Sections recoverable from a report written before the markers: the ring, the benchmarks, the grid world."""
    out = {}
    from analysis.ring_study import END, START

    if START in text and END in text:
        out["ring"] = START + text.split(START, 1)[1].split(END, 1)[0] + END + "\n"
    if gridworld.HEADING in text:
        tail = text.split(gridworld.HEADING, 1)[1]
        out["gridworld"] = gridworld.HEADING + tail.split("\n## Appendix", 1)[0].rstrip("\n") + "\n"
    if "## 7. Performance of the software" in text and "### 7.3" in text:
        out["benchmarks"] = "## 7. Performance of the software" + \
            text.split("## 7. Performance of the software", 1)[1].split("### 7.3", 1)[0].rstrip("\n") + "\n"
    return out


def assemble(existing: str, fresh: dict[str, str]) -> str:
    """The report in :data:`ORDER`: fresh sections, else those of ``existing`` (marked or recoverable legacy)."""
    kept = split_sections(existing) or legacy_sections(existing)
    parts = []
    for key in ORDER:
        body = fresh.get(key, kept.get(key))
        if body is None or not body.strip():
            continue
        parts.append(f"{start_marker(key)}\n{body.rstrip(chr(10))}\n{end_marker(key)}\n")
    return "\n".join(parts)


def _section_times(out: Path) -> dict:
    path = out / "data" / "section_times.json"
    return json.loads(path.read_text()) if path.exists() else {}


def _record_time(out: Path, key: str, seconds: float) -> None:
    times = _section_times(out)
    times[key] = {"seconds": round(seconds, 1), "at": f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M}"}
    path = out / "data" / "section_times.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(times, indent=1, sort_keys=True))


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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m analysis", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="few seeds and episodes; minutes, not the report")
    parser.add_argument("--out", type=Path, help="output folder (default: analysis/, or analysis/quick/ with --quick)")
    parser.add_argument("--workers", type=int, help="local worker processes (default: the machine's cores)")
    parser.add_argument("--svg", action="store_true", help="also write every figure as SVG")
    parser.add_argument("--skip-benchmarks", action="store_true",
                        help="leave out section 7's benchmark runs (the test suite uses this)")
    parser.add_argument("--only", nargs="+", choices=ORDER, metavar="KEY",
                        help="rebuild these sections and keep the others of the existing REPORT.md "
                             f"(keys: {', '.join(ORDER)})")
    args = parser.parse_args(argv)
    out = args.out or (ROOT / "analysis" / ("quick" if args.quick else ""))
    out.mkdir(parents=True, exist_ok=True)
    wanted = [k for k in ORDER if args.only is None or k in args.only]
    if args.only:
        wanted = list(dict.fromkeys(wanted + ["appendix"]))  # the appendix lists what ran, so it follows
    specs = all_specs(args.quick)
    ctx = Context(args=args, out=out, specs=specs)
    needed = [k for k in dict.fromkeys(k for key in wanted for k in BY_KEY[key].studies)]
    started = {key: time.perf_counter() for key in wanted}
    for key in needed:
        ctx.data.update(run_all({key: specs[key]}, out / "data", args.workers)[0])
    fresh = {}
    for key in wanted:
        if key == "appendix":
            continue
        section = BY_KEY[key]
        t0 = time.perf_counter()
        report = Report(out=out, quick=args.quick, svg=args.svg)
        section.write(ctx, report)
        stamp = (f"*Section `{key}` generated by `python -m analysis --only {key}{' --quick' if args.quick else ''}` "
                 f"(or a full run) on {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC.*") if key not in ("scope", "appendix") else ""
        text = report.text()
        if stamp and text.strip():
            text += "\n" + stamp + "\n"
        fresh[key] = text
        _record_time(out, key, time.perf_counter() - t0)
    # The appendix lists the section times, so it is written last, after every other time is recorded.
    report = Report(out=out, quick=args.quick, svg=args.svg)
    _write_appendix(ctx, report)
    fresh["appendix"] = report.text()
    path = out / "REPORT.md"
    existing = path.read_text(encoding="utf-8") if path.exists() else ""
    path.write_text(assemble(existing, fresh), encoding="utf-8")
    print(f"analysis: wrote {', '.join(wanted)} into {path} in {time.perf_counter() - min(started.values()):.0f} s",
          file=sys.stderr)
    return 0


SCALING_NOTE = (
    "Why no tenfold gap: performance here is G/G*, and drivers that pick roads uniformly at random already score "
    "the random level (0.67–0.72 here), so no learner can be ten times better than another in G/G* unless one falls "
    "far below random. The seed normalises \"the system reward\" without saying how; the ratio of normalised gains "
    "(each learner's improvement over the random level, as a fraction of the possible improvement) is the closest "
    "reading of its claim we can measure. Each learner's own episode 0 equals the random level within noise (all "
    "Q-tables are zero there, so all learners play the same random episode)."
)


if __name__ == "__main__":
    raise SystemExit(main())
