"""Seed Figs. 8, 9 and 10 written up for one study: curves, statistics tables and claim tables.

The abstract sections (1-3) and the SUMO highway's 4.1-4.3 write the same figures for
different studies, so they share these functions. Verdicts follow :mod:`analysis.curves`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from analysis import curves
from analysis.outline import number
from analysis.verdicts import REPEATED, SENSITIVITY, VARIANT
from analysis.text import Report, bracket, budget_text, verdict_words, window_text
from quicr_traffic import plots
from quicr_traffic.optimum import optimal_allocation
from quicr_traffic.scenario import Scenario

ALGORITHMS = ("q", "local", "quicr", "dl")



def road_arrays(s: Scenario, drivers: int) -> tuple[np.ndarray, np.ndarray]:
    return s.roads.road_set(drivers).arrays()


def random_level_of(s: Scenario, drivers: int) -> float:
    """Exact E[G_random]/G* for a study's road set at ``drivers`` (see :data:`analysis.curves.DEFINITIONS`)."""
    roads = s.roads.road_set(drivers)
    cap, wts = roads.arrays()
    utility, _ = roads.tables(drivers)
    return curves.random_level(drivers, utility, optimal_allocation(drivers, cap, wts).value)


def claims_table(report: Report, claims: list[tuple[str, str, str, str]]) -> None:
    report.table(pd.DataFrame(claims, columns=["seed's claim", "measured here", "rule", "verdict"]))


def rule4_text(s: curves.CurveStats, drop) -> str:
    """Rule 4's two tests, said: where the even seeds put the peak, and the odd seeds' drop and rise."""
    return (f"peak window at episode {s.held_out_peak_episode} (even seeds) − final, on the odd seeds: {drop.text()}; "
            f"rise, that window − the first {curves.window_size(s.episodes)} episodes: {curves.rise(s)[1].text()}; "
            f"{curves.rule4_reading(s)}")


def all_stats(episodes: pd.DataFrame, drivers: int | None = None, algorithms=ALGORITHMS) -> dict[str, curves.CurveStats]:
    present = set(episodes["algorithm"])
    return {a: curves.curve_stats(episodes, a, drivers) for a in algorithms if a in present}


def section_fig8(report: Report, key: str, episodes: pd.DataFrame, s: Scenario, label: str, budget: int,
                 *, execution_check: bool = False, tragedy_cells: str = "") -> dict:
    """Seed Fig. 8 (multi-step, one driver count): curves, table, claims (``execution_check``: none judged;
    ``tragedy_cells``: rule 4 on local Q across the robustness grid, printed with its row)."""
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
    claims = fig8_claims(stats, s, budget, execution_check=execution_check, tragedy_cells=tragedy_cells)
    claims_table(report, claims)
    report.add(curves.budget_line(stats), "")
    return stats


def fig8_claims(stats: dict[str, curves.CurveStats], s: Scenario, budget: int,
                *, execution_check: bool = False, tragedy_cells: str = "") -> list[tuple[str, str, str, str]]:
    ok = curves.enough(s.learning.seeds, s.learning.episodes, budget)
    level = random_level_of(s, int(s.drivers.count[0]))
    final = {a: st.final for a, st in stats.items()}
    best_other = max((a for a in final if a != "quicr"), key=lambda a: final[a].mean())
    quicr = curves.learned_of(stats["quicr"], level, "QUICR")
    top, top_cmp, top_note = curves.settled_above(stats["quicr"], stats[best_other])
    falls, falls_partly, falls_cmp = curves.rises_then_falls(stats["local"])
    dl_falls, dl_partly, dl_falls_cmp = curves.rises_then_falls(stats["dl"])
    slow = curves.learns_slowly(stats["q"], stats["quicr"])
    dl_below, dl_cmp, dl_note = curves.settled_above(stats["quicr"], stats["dl"])
    n = s.learning.episodes
    v = verdict_words(ok, execution_check=execution_check)
    similar = "DL has \"similar problems\" to local Q (not aligned through time)"
    return [
        ("QUICR ends highest", f"{_degenerate(ok and not execution_check, top, quicr, contradicted=curves.against(top_cmp))}QUICR − {best_other} (the best other): "
         f"{top_cmp.text()}{top_note}; {quicr.text()}",
         "2", v(curves.favoured(top, quicr, contradicted=curves.against(top_cmp)))),
        ("Local Q rises early, then falls (Tragedy of the Commons)",
         f"clear peak {stats['local'].clear_peak:.3f} at episode {stats['local'].clear_peak_episode} of {n}; "
         f"{rule4_text(stats['local'], falls_cmp)}" + (f"; this row is the default cell's: {tragedy_cells}"
                                                        if tragedy_cells else ""), "4", v(falls, falls_partly)),
        ("Q learns slowly", f"episodes to 90 % (median): Q {curves.speed_text(stats['q'].to_level, n)}, QUICR "
         f"{curves.speed_text(stats['quicr'].to_level, n)}", "5", v(slow)),
        # The seed's "similar problems" are local Q's: read as its rise and fall (rule 4), and as ending below QUICR.
        (f"{similar} {VARIANT} read as: it rises, then falls, as local Q does",
         f"DL's clear peak {stats['dl'].clear_peak:.3f} at episode {stats['dl'].clear_peak_episode} of {n}; "
         f"{rule4_text(stats['dl'], dl_falls_cmp)}", "4", v(dl_falls, dl_partly)),
        (f"{similar} {VARIANT} read as: it ends below QUICR",
         f"{_degenerate(ok and not execution_check, dl_below, quicr, contradicted=curves.against(dl_cmp))}QUICR − DL: {dl_cmp.text()}; gain over its own start (final − episode 0)/(1 − episode 0): DL "
         f"{(stats['dl'].final_mean - stats['dl'].episode0) / (1 - stats['dl'].episode0):.2f}, QUICR "
         f"{(stats['quicr'].final_mean - stats['quicr'].episode0) / (1 - stats['quicr'].episode0):.2f}{dl_note}; "
         f"{quicr.text()}",
         "2", v(curves.favoured(dl_below, quicr, contradicted=curves.against(dl_cmp)))),
    ]


def _degenerate(judged: bool, outcome, *learners, contradicted: bool | None = None) -> str:
    """:func:`analysis.curves.degenerate_note`, where the study is judged at all (rule 1 met, no execution check)."""
    return curves.degenerate_note(outcome, *learners, contradicted=contradicted) if judged else ""


#: The single-step DL's counterfactual as built in, the reading that gives the sentence its verdict: eq. 10's action 0
#: read as *stay* (its meaning in the multi-step problem; the seed's Sec. 6 speaks of the drivers' "previous lane" in
#: this problem too). Read as a road number it is road 0, the next table's first row, a sensitivity reading.
BUILT_IN = ("DL's counterfactual at the driver's unobserved random start road (built-in `dl`: eq. 10's action 0 read "
            "as *stay*; read as road 0, see the next table)")


def dl_early_row(episodes: pd.DataFrame, s: Scenario) -> tuple[str, str, str, str]:
    """The grid world's "DL faster than QUICR at first", which the seed does not claim for traffic: is it seen?"""
    window = plots.default_window(s.learning.episodes)
    mean = {a: curves.trailing(curves.seed_matrix(episodes, a)[0].mean(axis=0), window) for a in ("dl", "quicr")}
    above = int((mean["dl"] > mean["quicr"]).sum())
    return ("(the seed's grid-world claim, looked for on traffic, where the seed does not make it) DL learns faster "
            "than QUICR at first",
            f"the smoothed DL curve is above QUICR's in {above} of {s.learning.episodes} episodes", "—",
            "**not seen**" if above == 0 else f"**seen in {above} episodes**")


#: Rule 6's rivals: the seed's "over existing methods", each its own variant row.
RIVALS = ("q", "local", "dl")
RIVAL_NAMES = {"q": "Q", "local": "local Q", "dl": "DL"}


def gain_ratio_of(st: dict[str, curves.CurveStats], rival: str, level: float) -> tuple[float, tuple[float, float]]:
    """QUICR's normalised gain over ``rival``'s at one size, with its paired bootstrap CI (none for one seed)."""
    return gain_ratio_finals(st["quicr"].final, st[rival].final, level)


def gain_ratio_finals(quicr: np.ndarray, rival: np.ndarray, level: float) -> tuple[float, tuple[float, float]]:
    """:func:`gain_ratio_of` on per-seed finals (rule 1 re-reads it on the extended ones)."""
    if quicr.size > 1:
        return curves.gain_ratio(quicr, rival, level)
    return (float(curves.normalised_gain(quicr.mean(), level) / curves.normalised_gain(rival.mean(), level)),
            (math.nan, math.nan))


def ten_fold_margin(quicr: np.ndarray, rival: np.ndarray, level: float) -> tuple[float, tuple[float, float]]:
    """Rule 6's statistic at one size: QUICR's normalised gain minus ten times the rival's, per seed (paired over
    seeds), its mean and 95 % bootstrap CI (NaNs for one seed). Above 0 is "ten times the improvement on random",
    and it only grows as the rival does worse, a rival below random included: no ratio, no near-zero denominator."""
    d = (np.asarray(curves.normalised_gain(quicr, level), dtype=float)
         - 10 * np.asarray(curves.normalised_gain(rival, level), dtype=float))
    return float(d.mean()), curves.interval(d)


def rival_learned(rival: np.ndarray, level: float) -> bool:
    """Whether a rival counts for rule 6: it has learned, by rule 2 (:func:`analysis.curves.learned`: its per-seed
    final above the exact random level ``level``). A rival not shown above it may have a gain of 0 or less, and
    ten times that is at most 0: the sentence would hold against it for any learner that learned, and so would say
    nothing about QUICR. A small positive gain is a real test, not a vacuous one, and counts."""
    return curves.learned("rival", rival, level).ok


def ten_times(margins: dict, learned: dict, counted: dict | None = None) -> bool | None:
    """Rule 6 on :func:`ten_fold_margin` by key (a size, or a (rival, size)), read at the keys ``counted`` lets count
    (:func:`rival_learned` by the same key; None: every key): True when the CI lies above 0 at such a key where QUICR
    has learned (``learned`` by the same key), False when it lies below 0 at every such key, None (no verdict)
    otherwise, and where no key counts."""
    keys = [k for k in margins if counted is None or counted[k]]
    if any(margins[k][1][0] > 0 and learned[k] for k in keys):
        return True
    if keys and all(margins[k][1][1] < 0 for k in keys):
        return False
    return None


def raw_ten_times(quicr: dict, rivals: dict) -> bool | None:
    """Rule 6 read on raw final G/G* (a sensitivity reading): per key, the paired per-seed ratio QUICR/rival of
    finals; True when some CI lies above 10, False when every CI lies below 10, None otherwise."""
    cis = {k: curves.interval(np.asarray(quicr[k], dtype=float) / np.asarray(v, dtype=float)) for k, v in rivals.items()}
    if any(lo > 10 for lo, _ in cis.values()):
        return True
    if cis and all(hi < 10 for _, hi in cis.values()):
        return False
    return None


def ratio_text(name: str, counts: list[int], gains: dict, levels: dict[int, float]) -> str:
    """The gain ratios QUICR/``name``'s rival over the sizes, the raw G/G* ratios beside, and how stable the rival's
    own gain makes them: unstable where its 95 % CI reaches :data:`analysis.curves.SMALL_GAIN` or below."""
    rival = next(r for r, label in RIVAL_NAMES.items() if label == name)
    ratios = {n: gains[n]["ratios"][rival] for n in counts}
    highs = [ci[1] for _, ci in ratios.values() if math.isfinite(ci[1])]
    unbounded = [n for n, (_, ci) in ratios.items() if not ci[0] > 0]
    lows = [ci[0] for n, (_, ci) in ratios.items() if n not in unbounded and math.isfinite(ci[0])]
    raw = [gains[n]["stats"]["quicr"].final_mean / gains[n]["stats"][rival].final_mean for n in counts]
    own = {n: curves.normalised_gain(gains[n]["stats"][rival].final, levels[n]) for n in counts}
    cis = {n: curves.interval(g) for n, g in own.items()}
    small = [n for n in counts if not cis[n][0] > curves.SMALL_GAIN]
    upper = f"largest upper 95 % bound {max(highs):.1f}" if highs else "no interval: one seed"
    lower = f"; largest lower 95 % bound where bounded {max(lows):.1f}" if lows else ""
    mean = [float(g.mean()) for g in own.values()]
    stable = (f"; unstable: {name}'s own normalised gain ({min(mean):.3f}–{max(mean):.3f}) has a 95 % CI reaching "
              f"{curves.SMALL_GAIN:g} or below at {len(small)} of {len(counts)} sizes, so the ratio is set by how "
              f"little {name} learns" + (f", and its CI reaches 0 or below at {', '.join(map(str, unbounded))} "
                                         "drivers (no bound there)" if unbounded else "")
              if small else
              f"; {name}'s own normalised gain ({min(mean):.3f}–{max(mean):.3f}) has a 95 % CI above "
              f"{curves.SMALL_GAIN:g} at every size")
    return (f"ratio of normalised gains QUICR/{name} from {min(r for r, _ in ratios.values()):.1f} to "
            f"{max(r for r, _ in ratios.values()):.1f}× ({upper}{lower}); raw ratio of final G/G* "
            f"{min(raw):.2f}–{max(raw):.2f}{stable}")


def decisive_pairs(counts: list[int], gains: dict, levels: dict[int, float], rivals: tuple[str, ...] = RIVALS) -> str:
    """Where rule 6 stands against each of ``rivals``: the sizes where QUICR's normalised gain minus ten times the
    rival's (:func:`ten_fold_margin`) has a CI above 0 (the sentence holds there), below 0, or across it, and the
    rival's own gain where it holds."""
    parts = []
    for rival in rivals:
        cis = {n: ten_fold_margin(gains[n]["stats"]["quicr"].final, gains[n]["stats"][rival].final, levels[n])[1]
               for n in counts}
        above_ = [n for n, (lo, _) in cis.items() if lo > 0]
        below_ = [n for n, (_, hi) in cis.items() if hi < 0]
        rest = [n for n in counts if n not in above_ + below_]
        said = [f"above 0 at {', '.join(map(str, above_))}" if above_ else "",
                f"below 0 at {', '.join(map(str, below_))}" if below_ else "",
                f"not told from 0 at {', '.join(map(str, rest))}" if rest else ""]
        own = ""
        if above_:
            gain = [float(curves.normalised_gain(gains[n]["stats"][rival].final, levels[n]).mean()) for n in above_]
            own = f" ({RIVAL_NAMES[rival]}'s own normalised gain there {min(gain):.3f}–{max(gain):.3f})"
        left = [n for n in counts if not rival_learned(gains[n]["stats"][rival].final, levels[n])]
        if left:
            own += (f"; not counted at {', '.join(map(str, left))} ({RIVAL_NAMES[rival]} has not learned there: its "
                    "final is not above the random level by rule 2, so ten times its gain may be 0 or less, and the "
                    "sentence would hold there for any learner that learned)")
        parts.append(f"against {RIVAL_NAMES[rival]}: " + ", ".join(x for x in said if x) + own)
    return "QUICR's normalised gain − 10 × the rival's (95 % CI over seeds), " + "; ".join(parts)


def learned_sizes(learned: dict[int, curves.Learned]) -> str:
    """QUICR's learned test over the sizes, in one phrase with the largest p of its tests."""
    ok = [n for n, x in learned.items() if x.ok]
    p = max(x.vs_random.p_value for x in learned.values())
    return (f"QUICR learned (final above the exact random level, rule 2) at "
            f"{len(ok)} of {len(learned)} sizes, largest p = {p:.2g}"
            + ("" if len(ok) == len(learned) else f"; not at {', '.join(str(n) for n in learned if n not in ok)}"))


def budget_table(report: Report, counts: list[int], gains: dict) -> None:
    """Rule 1's budget test at every size: each learner's final minus its final at half the budget."""
    rows = []
    for n in counts:
        row = {"drivers": float(n)}
        for a in ALGORITHMS:
            st = gains[n]["stats"][a]
            c = curves.second_half_gain(st)
            row[a] = (f"{c.difference:+.3f} [{c.ci[0]:+.3f}, {c.ci[1]:+.3f}]" if not isinstance(c, curves.Untested)
                      else c.text()) \
                + (" **still rising**" if curves.still_rising(st) else "")
        rows.append(row)
    report.add(f"**Rule 1's budget test** at every size (final minus the final at half the budget, paired over seeds, "
               f"mean [95 % CI]; still rising when the CI lies above +{curves.MARGIN}; each claim below is read again "
               "with every still-rising learner's gain once more, and withheld where that changes it):", "")
    report.table(pd.DataFrame(rows))


def section_scaling(report: Report, key: str, episodes: pd.DataFrame, summary: pd.DataFrame, s: Scenario,
                    label: str, budget: int, *, execution_check: bool = False,
                    variant: str = "") -> list[tuple[str, str, str, str]]:
    """Seed Fig. 9: final performance vs drivers, each algorithm against its own start, the normalised gain.

    ``variant`` (e.g. ``"roads: unweighted"``) is appended to every claim cell after :data:`VARIANT`, so the rows
    are read as variants of the same seed sentences (analysis/verdicts.py). Returns the claim rows printed."""
    counts = sorted(int(n) for n in s.drivers.count)
    levels = {n: random_level_of(s, n) for n in counts}
    report.figure(plots.scaling(summary, title=label, random_level=levels), f"{key}_scaling.png",
                  f"{label}: final performance (each seed's mean over the last 10 % of episodes) vs drivers; points: "
                  f"mean over {s.learning.seeds} seeds, bars: ± σ over seeds; dashed: the random level")
    rows, gains = [], {}
    for n in counts:
        st = all_stats(episodes, n)
        level = levels[n]
        ratios = {rival: gain_ratio_of(st, rival, level) for rival in RIVALS}
        q_vs_start = np.array(st["q"].final) - curves.seed_matrix(episodes, "q", n)[0][:, 0]
        row = {"drivers": float(n), "random level": level, "episode 0 (every algorithm)": st["q"].episode0}
        for a in ALGORITHMS:
            row[a] = st[a].final_mean
        for a in ALGORITHMS:
            row[f"gain {a}"] = float(curves.normalised_gain(st[a].final_mean, level))
        for rival in RIVALS:
            ratio, ci = ratios[rival]
            row[f"QUICR/{RIVAL_NAMES[rival]} gain ratio [95 % CI]"] = f"{ratio:.2f}{bracket(ci, 2)}"
        row["Q final − Q episode 0 (mean, seeds above)"] = f"{q_vs_start.mean():+.3f} ({int((q_vs_start > 0).sum())}/{q_vs_start.size})"
        rows.append(row)
        gains[n] = {"ratios": ratios, "stats": st, "q_vs_start": q_vs_start}
    report.add("\"gain a\" is the normalised gain (G − G_random)/(G* − G_random) of a's final performance; the gain "
               "ratio's interval resamples seeds in pairs (percentile bootstrap, 10,000 resamples).", "")
    report.table(pd.DataFrame(rows))
    budget_table(report, counts, gains)
    ok = curves.enough(s.learning.seeds, s.learning.episodes, budget)
    v = verdict_words(ok, execution_check=execution_check)
    first, last = counts[0], counts[-1]
    finals = {(a, n): gains[n]["stats"][a].final for n in counts for a in ALGORITHMS}
    halves = {(a, n): gains[n]["stats"][a].half_final for n in counts for a in ALGORITHMS}
    starts = {n: gains[n]["stats"]["q"].first for n in counts}
    quicr_learned = {n: curves.learned_of(gains[n]["stats"]["quicr"], levels[n], "QUICR") for n in counts}
    learned = {n: x.ok for n, x in quicr_learned.items()}

    def pick(*keys) -> tuple[dict, dict]:
        return {k: finals[k] for k in keys}, {k: halves[k] for k in keys}

    def judged(judge, *keys, both_ways: bool = False) -> tuple[object, str]:
        outcome, note = curves.settle(judge, *pick(*keys), both_ways=both_ways)
        return outcome, f"; {note}" if note else ""

    # Rule 6, against Q alone: the seed's "existing methods" are "standard Q-learning" (its introduction).
    # Rule 6's ratios move with their denominators either way: a rival still falling is re-read too.
    ten, ten_note = judged(lambda f: ten_times({n: ten_fold_margin(f[("quicr", n)], f[("q", n)], levels[n])
                                                for n in counts}, learned,
                                               {n: rival_learned(f[("q", n)], levels[n]) for n in counts}),
                           *[(a, n) for n in counts for a in ("quicr", "q")], both_ways=True)
    q_below = [n for n in counts if gains[n]["q_vs_start"].mean() < 0]
    # Rule 14 at the largest size: episode 0 minus the final above 0 by rule 2.
    start_below, start_drop = curves.above(-gains[last]["q_vs_start"], np.zeros_like(gains[last]["q_vs_start"]))
    below, below_note = judged(lambda f: curves.above(starts[last], f[("q", last)])[0], ("q", last))

    def gain_ci(values: np.ndarray, n: int) -> tuple[float, float]:
        return curves.interval(curves.normalised_gain(values, levels[n]))

    q_gain = {n: curves.normalised_gain(gains[n]["stats"]["q"].final, levels[n]) for n in (first, last)}
    q_ci = {n: curves.interval(q_gain[n]) for n in (first, last)}
    falls, falls_note = judged(lambda f: gain_ci(f[("q", last)], last)[1] < gain_ci(f[("q", first)], first)[0],
                               ("q", first), ("q", last))
    local = [gains[n]["stats"]["local"].final_mean for n in counts]
    constant, constant_note = judged(
        lambda f: (max(f[("local", n)].mean() for n in counts) - min(f[("local", n)].mean() for n in counts) <= 0.05
                   and max(f[("local", n)].mean() for n in counts) < min(f[("quicr", n)].mean() for n in counts)),
        *[(a, n) for n in counts for a in ("local", "quicr")], both_ways=True)  # a level moves with a fall too
    quicr = {n: gains[n]["stats"]["quicr"].final for n in (first, last)}
    quicr_ci = {n: curves.interval(quicr[n]) for n in (first, last)}
    improves, improves_note = judged(lambda f: curves.interval(f[("quicr", last)])[0]
                                     > curves.interval(f[("quicr", first)])[1], ("quicr", first), ("quicr", last))
    # Rule 6 again for the abstract's sentence, against every existing method the seed ran (Q, local Q, DL) at
    # every size: the same test, keyed by (rival, size).
    pairs = [(rival, n) for rival in RIVALS for n in counts]
    def fold_of(f: dict, counted: bool) -> bool | None:
        return ten_times({(r, n): ten_fold_margin(f[("quicr", n)], f[(r, n)], levels[n]) for r, n in pairs},
                         {(r, n): learned[n] for r, n in pairs},
                         {(r, n): rival_learned(f[(r, n)], levels[n]) for r, n in pairs} if counted else None)

    every_learner = [(a, n) for n in counts for a in ("quicr", *RIVALS)]
    fold, fold_note = judged(lambda f: fold_of(f, True), *every_learner, both_ways=True)
    # The same with every rival counted, one that has not learned included (the reading before rival_learned).
    fold_all, fold_all_note = judged(lambda f: fold_of(f, False), *every_learner, both_ways=True)
    raw, raw_note = judged(lambda f: raw_ten_times({(r, n): f[("quicr", n)] for r, n in pairs},
                                                   {(r, n): f[(r, n)] for r, n in pairs}),
                           *[(a, n) for n in counts for a in ("quicr", *RIVALS)], both_ways=True)
    raw_ratios = {(r, n): gains[n]["stats"]["quicr"].final_mean / gains[n]["stats"][r].final_mean for r, n in pairs}
    claims = [
        (f"QUICR up to ten times better than standard Q-learning (the seed's introduction) {VARIANT} against Q",
         f"{decisive_pairs(counts, gains, levels, ('q',))}; {ratio_text('Q', counts, gains, levels)}; "
         f"{learned_sizes(quicr_learned)}{ten_note}", "6", v(ten)),
        (f"QUICR up to a ten fold increase in performance over existing methods (the seed's abstract) {VARIANT} "
         "against Q, local Q and DL, each at every size",
         f"{decisive_pairs(counts, gains, levels)}; {learned_sizes(quicr_learned)}{fold_note}", "6", v(fold)),
        (f"QUICR up to a ten fold increase in performance over existing methods (the seed's abstract) {VARIANT} "
         "with every rival counted, one that has not learned included",
         f"{SENSITIVITY} rule 6 at every (rival, size), a rival not shown above the random level counted too; "
         f"{learned_sizes(quicr_learned)}{fold_all_note}", "6",
         v(fold_all)),
        (f"QUICR up to a ten fold increase in performance over existing methods (the seed's abstract) {VARIANT} "
         "read on raw final G/G*, against Q, local Q and DL",
         f"{SENSITIVITY} the paired ratio of raw finals QUICR/rival from {min(raw_ratios.values()):.2f} to "
         f"{max(raw_ratios.values()):.2f} over the rivals and sizes; the seed's \"performance\" read as G/G*, which "
         f"random drivers already bring to {min(levels.values()):.2f}–{max(levels.values()):.2f}{raw_note}", "6",
         v(raw)),
        # The seed's sentence has two readings (its "initial level" may be Q's own start or the random level);
        # each is a row of its own, under its own rule, as variants of the one sentence.
        (f"Q scales badly, ending below its initial level as drivers grow {VARIANT} read as: below its own start",
         f"Q ends below its own episode 0 at {len(q_below)} of {len(counts)} sizes; at {last} drivers episode 0 − "
         f"final: {start_drop.text()}{below_note}", "14", v(below)),
        (f"Q scales badly, ending below its initial level as drivers grow {VARIANT} read as: its gain falls",
         f"Q's normalised gain {q_gain[first].mean():.3f}{bracket(q_ci[first])} at {first} → "
         f"{q_gain[last].mean():.3f}{bracket(q_ci[last])} at {last} drivers{falls_note}", "12", v(falls)),
        ("Local Q is mostly unaffected by scaling, constant and low",
         f"{_degenerate(ok and not execution_check, constant, *quicr_learned.values())}Local final from {min(local):.3f} to {max(local):.3f}; QUICR's lowest {min(r['quicr'] for r in rows):.3f}; "
         f"{learned_sizes(quicr_learned)}{constant_note}",
         "13, and below QUICR at every size", v(curves.favoured(constant, *quicr_learned.values()))),
        ("QUICR scales well, improving with more drivers",
         f"QUICR final {quicr[first].mean():.3f}{bracket(quicr_ci[first])} at {first} → "
         f"{quicr[last].mean():.3f}{bracket(quicr_ci[last])} at {last}{improves_note}", "12", v(improves)),
    ]
    if variant:
        claims = as_variant(claims, variant)
    claims_table(report, claims)
    others = [{"rival (rule 6 on the abstract's sentence above reads every rival)": RIVAL_NAMES[rival],
               "measured here": ratio_text(RIVAL_NAMES[rival], counts, gains, levels)} for rival in RIVALS if rival != "q"]
    report.add("Rule 6's ratios against the other rivals, which the abstract's sentence (\"existing methods\") "
               "names and the introduction's (\"standard Q-learning\") does not; a rival whose own gain is small "
               "makes the ratio unstable, its size set by the denominator:", "")
    report.table(pd.DataFrame(others))
    if not ok and not execution_check:
        report.add(f"**No verdicts here:** {budget_text(s)} is below the rule of {curves.MIN_SEEDS} seeds and the full "
                   f"episode budget ({budget}). The table is descriptive.", "")
    return claims


def as_variant(claims: list[tuple[str, str, str, str]], variant: str) -> list[tuple[str, str, str, str]]:
    """The claim rows with ``variant`` named after :data:`VARIANT` in each claim cell: the verdict table then reads
    each as a variant of its row's seed sentence (the cell up to the first :data:`VARIANT`)."""
    return [(f"{claim} {VARIANT} {variant}", *rest) for claim, *rest in claims]


def _bare(verdict: str) -> str:
    return verdict.replace("*", "").strip()


def _agreement(a: str, b: str) -> str:
    """Two verdicts of one claim: "same", "differ", or "undecided" when either is no verdict (withheld)."""
    if _bare(curves.NO_VERDICT) in (_bare(a), _bare(b)):
        return "undecided"
    return "same" if _bare(a) == _bare(b) else "differ"


def road_set_dependence(weighted: list[tuple[str, str, str, str]], unweighted: list[tuple[str, str, str, str]],
                        names: tuple[str, str] = ("the weighted road set", "the unweighted road set")) -> str:
    """Whether each Fig. 9 verdict depends on the road set, in one paragraph: the claim rows of
    :func:`section_scaling` on two road sets (``names``), in the same order, the first being rule 6's ten-times row.

    A pair of which one verdict is no verdict (rule 1 or the row's rule withholding it) decides nothing.
    """
    if len(weighted) != len(unweighted) or not weighted:
        raise ValueError(f"two claim lists of one length expected, got {len(weighted)} and {len(unweighted)}")
    said = [(row[3], other[3], _agreement(row[3], other[3])) for row, other in zip(weighted, unweighted)]
    # The rule-6 rows lead (the introduction's ten times, then the abstract's ten fold): a sentence each.
    lead = next((k for k, row in enumerate(weighted) if row[2] != "6"), len(weighted)) or 1
    sentences = []
    for row, (a, b, kind) in zip(weighted[:lead], said[:lead]):
        # Each reading named, as the sentence's rows are its readings (against which rivals, on which score).
        reading = row[0].split(f" {VARIANT} ", 1)[1] if f" {VARIANT} " in row[0] else ""
        sentences.append(f"Rule 6 on \"{row[0].split(' (')[0]}\"" + (f" ({reading})" if reading else "")
                         + f" gives {a} on {names[0]} and {b} on {names[1]}: "
                         + {"same": "it does not depend on the road set.",
                            "differ": "it **depends on the road set**.",
                            "undecided": "with no verdict on at least one of them, these runs do not decide whether "
                                         "it depends on the road set."}[kind])
    heading = ("**Does the ten-times verdict depend on the road set?** " if lead == 1 else
               "**Do the ten-fold verdicts depend on the road set?** ")
    text = heading + " ".join(sentences)
    rest = list(zip(weighted[lead:], said[lead:]))
    if not rest:
        return text
    same = sum(1 for _, (*_, k) in rest if k == "same")
    parts = [f"{same} {'gives' if same == 1 else 'give'} the same verdict on both"]
    for kind, one, many in (("differ", "differs", "differ"),
                            ("undecided", "has no verdict on one of them", "have no verdict on one of them")):
        rows = [f"\"{row[0]}\" ({_bare(x)} → {_bare(y)})" for row, (x, y, k) in rest if k == kind]
        if rows:
            parts.append(f"{len(rows)} {one if len(rows) == 1 else many}: " + "; ".join(rows))
    return text + f" Of the other {len(rest)} Fig. 9 rows, " + "; ".join(parts) + "."


def section_single(report: Report, key: str, episodes: pd.DataFrame, s: Scenario, label: str, budget: int,
                   variants: pd.DataFrame | None = None, *, execution_check: bool = False) -> dict:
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
    v = verdict_words(ok, execution_check=execution_check)
    final = {a: st.final for a, st in stats.items()}
    same, partly, cmp = curves.nearly_identical(final["dl"], final["quicr"])
    # Rule 1 on rule 3's verdict too: read again with each still-rising learner's gain once more.
    settled, same_note = curves.settle(lambda f: curves.nearly_identical(f["dl"], f["quicr"])[:2],
                                       {a: final[a] for a in ("dl", "quicr")},
                                       {a: stats[a].half_final for a in ("dl", "quicr")})
    falls, falls_partly, falls_cmp = curves.rises_then_falls(stats["local"])
    high, high_cmp, high_note = curves.settled_above(stats["quicr"], stats["q"])
    quicr = curves.learned_of(stats["quicr"], level, "QUICR")
    n = s.learning.episodes
    claims = [
        (f"DL performs nearly identically to QUICR {VARIANT} with {BUILT_IN}",
         f"DL − QUICR: {curves.rule3_text(cmp)} ({curves.rule3_outcome(cmp)})"
         + ("; it depends on DL's counterfactual road, see the next table" if variants is not None else "")
         + (f"; {same_note}" if same_note else ""),
         "3", v(None, False) if settled is None else v(same, partly=partly)),
        ("Local Q reaches a reasonable level, then declines",
         f"clear peak {stats['local'].clear_peak:.3f} at episode {stats['local'].clear_peak_episode}; "
         f"{rule4_text(stats['local'], falls_cmp)}",
         "4", v(falls, falls_partly)),
        ("Q learns slowly", f"episodes to 90 % (median): Q {curves.speed_text(stats['q'].to_level, n)}, QUICR "
         f"{curves.speed_text(stats['quicr'].to_level, n)}", "5", v(curves.learns_slowly(stats["q"], stats["quicr"]))),
        ("QUICR learns quickly to a high value",
         f"{_degenerate(ok and not execution_check, high, quicr, contradicted=curves.against(high_cmp))}QUICR reaches 90 % at median episode {curves.censored_median(stats['quicr'].to_level):.0f}; QUICR − Q final: "
         f"{high_cmp.text()}{high_note}; {quicr.text()}", "2 (against Q)", v(curves.favoured(high, quicr, contradicted=curves.against(high_cmp)))),
    ]
    claims_table(report, claims)
    report.add(curves.budget_line(stats), "")
    if variants is not None:
        report.add(
            "**DL's counterfactual in the single-step problem.** Eq. 10 replaces the driver's state by \"the state entered "
            "by taking action zero\". In the multi-step problem action 0 is *stay*, so the counterfactual is the previous "
            "road. With T = 1 there is no previous decision, and eq. 10 has two literal readings. Read as *stay*, action 0 keeps "
            "the driver where it was: the built-in `dl` uses the driver's random *start road* (drawn each episode, never "
            "observed by the learner), the seed's Sec. 6 speaking of the drivers' \"previous lane\" in this problem too; "
            "this reading gives the sentence its verdict (the claim table above). Read as a road number, action 0 is "
            "*road 0*, and any other fixed road is as defensible: these are *sensitivity readings*, judged below by the "
            "same rule and counted apart in the verdict table. All are aligned within the step (the counterfactual term does not depend "
            f"on the driver's choice), so they share equilibria (section {number('tragedy')}), but they differ in variance and sensitivity. "
            "The seed gives its reason for the claim: \"the local difference reward becomes identical to the difference "
            "reward in the single-time-step case\" (its Sec. 6). Under none of these roads is it identical here: DL's "
            "reward minus QUICR's is G(k − e_i) − G(k − e_i + e_c), with c the counterfactual road, which the driver's "
            "own choice does not change but the other drivers' do; so the seed's sentence is tested on each choice of c. "
            "The option is `quicr_traffic.rewards.dl_counterfactual(kind, road)`; same seeds, draws and budget as above:", "")
        report.table(variants)
        said = set(variants["verdict (rule 3)"])
        if said == {curves.NO_VERDICT}:
            report.add(f"Rule 1: {budget_text(s)} is below {curves.MIN_SEEDS} seeds × {budget} episodes, so every "
                       "variant gets **no verdict**, and whether the verdict depends on this choice is not judged here.", "")
        else:
            report.add("The verdict on \"DL ≈ QUICR in the single-step problem\" is the start road's, the built-in "
                       "reading's; "
                       + ("it **depends on the reading of action 0**: the readings give " + ", ".join(sorted(said)) + "."
                          if len(said) > 1 else f"every reading gives {next(iter(said))}, so it does not depend on it."),
                       "")
    return stats


def dl_variants(s: Scenario, data_dir: Path, quicr_final: np.ndarray, start_final: np.ndarray,
                budget: int) -> pd.DataFrame:
    """Single-step DL with its counterfactual at the start road (the study's own runs), road 0, and other fixed roads.

    ``budget`` is the episode budget of rule 1 (:func:`analysis.curves.enough`); below it every variant gets no verdict.
    """
    from quicr_traffic.learners import train
    from quicr_traffic.rewards import dl_counterfactual

    drivers = int(s.drivers.count[0])
    problem = s.problem(drivers)
    cache = data_dir / "dl_counterfactual"
    cache.mkdir(parents=True, exist_ok=True)
    rows = []
    options = [("start road (built-in `dl`: action 0 read as stay)", None)] + [(f"fixed road {r}" + (" (action 0 read as road 0)" if r == 0 else ""), r)
                                                        for r in (0, 4, 8)]
    cap, wts = road_arrays(s, drivers)
    v = verdict_words(curves.enough(s.learning.seeds, s.learning.episodes, budget))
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
        same, partly, cmp = curves.nearly_identical(final, quicr_final)
        said = v(same, partly=partly)
        # The built-in DL is the claim table's own row: the verdict table gathers it once.
        rows.append({"seed's claim": f"DL performs nearly identically to QUICR {VARIANT} with DL's "
                                     f"counterfactual at the {name}",
                     "road (w, c)": "—" if road is None else f"{road} ({wts[road]:g}, {cap[road]:.2f})",
                     "final": f"{final.mean():.3f} ± {final.std(ddof=1):.3f}",
                     "DL − QUICR (paired)": ("" if road is None else f"{SENSITIVITY} ")
                                            + f"{curves.rule3_text(cmp)} ({curves.rule3_outcome(cmp)})",
                     "verdict (rule 3)": (f"{REPEATED} ({said})" if road is None else said)})
    return pd.DataFrame(rows)
