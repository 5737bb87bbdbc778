"""Report section ``sumo`` (the SUMO highway, before the ring and the freeway): Figs. 8-10 on the SUMO highway, side by side with the abstract model."""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis import curves
from analysis import figures
from analysis.outline import number, subtitle, title
from analysis.seed_figures import ALGORITHMS, section_fig8, section_scaling, section_single
from analysis.studies import SUMO
from analysis.text import Context, Report, budget_text
from quicr_traffic.scenario import Scenario


SUMO_BUDGET = {"sumo_50": 1000, "sumo_scaling": 2000, "sumo_single": 1000}


def _side_by_side(data: dict) -> pd.DataFrame:
    """Per SUMO study, driver count and learner: the abstract and SUMO finals, paired, and SUMO's lane-change counts."""
    rows = []
    for key in SUMO:
        sumo_ep, _ = data[key]
        abs_ep, _ = data[key + "_abstract"]
        for drivers in sorted(set(sumo_ep["drivers"])):
            for algorithm in ALGORITHMS:
                sumo_final = curves.final_per_seed(curves.seed_matrix(sumo_ep, algorithm, drivers)[0])
                abs_final = curves.final_per_seed(curves.seed_matrix(abs_ep, algorithm, drivers)[0])
                same, cmp = curves.identical(sumo_final, abs_final)
                mine = sumo_ep[(sumo_ep["algorithm"] == algorithm) & (sumo_ep["drivers"] == drivers)]
                requested = mine["requested_shifts"].sum()
                rows.append({
                    "study": f"{key} (n={drivers})", "algorithm": algorithm,
                    "abstract_mean": abs_final.mean(), "abstract_std": abs_final.std(ddof=1) if abs_final.size > 1 else 0.0,
                    "sumo_mean": sumo_final.mean(), "sumo_std": sumo_final.std(ddof=1) if sumo_final.size > 1 else 0.0,
                    "SUMO − abstract (paired)": curves.rule3_text(cmp),
                    "execution check (rule 3)": execution_check(same, cmp, sumo_final.size),
                    "gap": (sumo_final - abs_final).mean(), "ci_low": cmp.ci[0], "ci_high": cmp.ci[1],
                    "seeds": int(sumo_final.size),
                    "requested": float(requested), "completed": float(mine["completed_shifts"].sum()),
                    "shifts completed": mine["completed_shifts"].sum() / requested if requested else float("nan"),
                    "requested / episode": requested / len(mine),
                    "collisions": float(mine["collisions"].sum()), "teleports": float(mine["teleports"].sum()),
                    "mean speed (m/s)": mine["mean_speed"].mean(),
                })
    return pd.DataFrame(rows)


def execution_check(same: bool, cmp, seeds: int) -> str:
    """The highway's pass criterion, rule 3 on SUMO − abstract: *passes* when the paired 95 % CI lies inside
    ±MARGIN; as rule 3 reads the other cases (:func:`analysis.curves.nearly_identical`), *not shown* when the CI
    leaves the margin with no significant difference, and *fails* when the difference is significant (partly, when
    within ±2·MARGIN); no test below rule 1's seeds."""
    if seeds < curves.MIN_SEEDS:
        return f"n = {seeds}: no test"
    if same:
        return "passes"
    if not curves.significant(cmp):
        return f"not shown: CI leaves ±{curves.MARGIN:g}, no significant difference"
    return (f"fails: CI leaves ±{curves.MARGIN:g}, a significant difference "
            + (f"within ±{2 * curves.MARGIN:g} (partly)" if abs(cmp.difference) <= 2 * curves.MARGIN
               else f"beyond ±{2 * curves.MARGIN:g}"))


def check_summary(side: pd.DataFrame) -> str:
    """One sentence: for how many learner-studies with enough seeds the execution check passes, and which not."""
    tested = side[~side["execution check (rule 3)"].str.startswith("n = ")]
    passed = tested[tested["execution check (rule 3)"] == "passes"]
    failed = tested[tested["execution check (rule 3)"] != "passes"]
    text = (f"**The check's criterion** is rule 3 on each learner's SUMO − abstract final (paired 95 % CI inside "
            f"±{curves.MARGIN:g}), for the studies with at least {curves.MIN_SEEDS} seeds: it passes for "
            f"{len(passed)} of {len(tested)} learner-studies")
    if not failed.empty:
        some = failed["execution check (rule 3)"].str.startswith("fails").any()
        text += (("; it fails or is not shown for " if some else "; it is not shown for ") + ", ".join(f"{r['algorithm']} in {r['study']}" for _, r in failed.iterrows())
                 + " (" + ("none of these differences is significant, so it is their CIs that are too wide at "
                           f"{curves.MIN_SEEDS} seeds" if not failed["execution check (rule 3)"].str.contains(
                               ", a significant").any() else "some of these differences are significant")
                 + ")")
    return text + "."


#: The studies whose completed lane changes are quoted by driver count: the multi-step ones. The single-step study
#: changes lanes under other settings (one decision per episode, 30 s to carry it out: analysis/studies.py), so
#: its share is quoted apart, never pooled with theirs.
MULTI_STEP = ("sumo_50", "sumo_scaling")


def completed_share(rows: pd.DataFrame) -> float:
    """The lane changes SUMO completed over those requested, every row's requests pooled (NaN where none were)."""
    requested = rows["requested"].sum()
    return float(rows["completed"].sum() / requested) if requested else float("nan")


def completion_by_drivers(side: pd.DataFrame) -> pd.Series:
    """:func:`completed_share` of the :data:`MULTI_STEP` studies at each driver count, every learner pooled."""
    multi = side[side["study"].str.startswith(MULTI_STEP)]
    drivers = multi["study"].str.extract(r"n=(\d+)")[0].astype(int)
    return pd.Series({n: completed_share(rows) for n, rows in multi.groupby(drivers)}, dtype=float)


def _caveat(side: pd.DataFrame) -> str:
    """What the highway can and cannot show, from its own numbers: the abstract reward, changes executed, the gap."""
    n50 = side[side["study"].str.startswith(("sumo_50", "sumo_single"))]
    completed = {key: completed_share(side[side["study"].str.startswith(key)]) for key in ("sumo_50", "sumo_single")}
    gaps = n50["gap"].abs()
    # The mean gap alone overstates the match: rule 3's CIs say where it is shown, and the largest study is congested.
    shown = n50[n50["execution check (rule 3)"] == "passes"]
    open_ = n50[n50["execution check (rule 3)"] != "passes"]
    widths = n50["ci_high"] - n50["ci_low"]
    # A study of one seed has no CI (the quick report's): then there is no widest to name.
    widest = n50.loc[widths.idxmax()] if widths.notna().any() else None
    seeds = sorted(set(n50["seeds"]))
    worst = side.loc[side["gap"].abs().idxmax()]
    largest = side[side["study"].str.startswith("sumo_scaling")]
    top = int(largest["study"].str.extract(r"n=(\d+)")[0].astype(int).max()) if not largest.empty else 0
    at_top = largest[largest["study"] == f"sumo_scaling (n={top})"]
    congested = (f" At {top} drivers (sumo_scaling, one seed) the highway is no longer in free flow: mean speed "
                 f"{at_top['mean speed (m/s)'].mean():.1f} m/s, {completed_share(at_top):.0%} of requested lane changes "
                 "completed." if not at_top.empty else "")
    return (
        "**What this section can show.** The SUMO highway is *not* independent evidence on the seed's claims, and its "
        "claim tables carry no verdict words. Its reward is the abstract formula Σ_j w_j k_j e^(−k_j/c_j) on SUMO's lane "
        f"counts; at 50 drivers its 9 lanes × 8 km are in free flow (§{number('ring')} measures how little a lane's count changes its "
        f"speed there); and SUMO carried out {completed['sumo_50']:.1%} of the requested lane changes in sumo_50 "
        f"(multi-step) and {completed['sumo_single']:.1%} in sumo_single (single-step), each study's learners pooled. How "
        "close the learners come to the abstract model: over the 50-driver studies (sumo_50 and sumo_single, "
        f"{len(n50)} learner-studies of {', '.join(map(str, seeds))} seeds), |SUMO − abstract| in final performance "
        f"is {gaps.mean():.3f} on "
        f"average (largest {gaps.max():.3f}); but rule 3's paired CI lies inside ±{curves.MARGIN:g} for {len(shown)} "
        f"of {len(n50)} of them only, and "
        + ("fails or is not shown" if open_["execution check (rule 3)"].str.startswith("fails").any() else "is not shown")
        + " for "
        + ", ".join(f"{r['algorithm']} in {r['study'].split(' ')[0]}" for _, r in open_.iterrows())
        + (f" (the widest CI: {widest['algorithm']} in {widest['study'].split(' ')[0]}, [{widest['ci_low']:+.3f}, "
           f"{widest['ci_high']:+.3f}])" if widest is not None else "")
        + f"; over every SUMO study, the one-seed scaling runs included, the largest gap is "
        f"{worst['gap']:+.3f} ({worst['algorithm']}, {worst['study']}).{congested} "
        f"§{number('sumo', 1)}–{number('sumo', 3)} are therefore a **lane-change execution check**: they test that "
        "driver decisions reach SUMO as lane changes and that learning survives SUMO's execution of them. Verdicts on "
        f"the seed's claims come from the abstract model (sections {number('fig8')}–{number('single')}) and from the "
        f"congestible SUMO ring (§{number('ring')}) and freeway (§{number('freeway')}), whose speeds depend on the counts."
    )


def one_seed_scaling(episodes: pd.DataFrame) -> str:
    """One seed's scaling run in a sentence: each learner's final G/G* at the smallest and largest driver count."""
    counts = sorted(int(n) for n in set(episodes["drivers"]))
    first, last = counts[0], counts[-1]
    finals = {(a, n): float(curves.final_per_seed(curves.seed_matrix(episodes, a, n)[0]).mean())
              for a in ALGORITHMS for n in (first, last)}
    return ("With one seed there is no spread to show and no test to make, so no figure or table either: final G/G* "
            f"(last 10 % of episodes) at {first} → {last} drivers: "
            + ", ".join(f"{a} {finals[a, first]:.3f} → {finals[a, last]:.3f}" for a in ALGORITHMS) + ".")


def _write_sumo(report: Report, data: dict, specs: dict[str, Scenario]) -> None:
    """SUMO versions of the three experiments, side by side with the abstract model."""
    ep50, _ = data["sumo_50"]
    side = _side_by_side(data)
    report.add(_caveat(side), "")
    budgets = "; ".join(f"{k}: {budget_text(specs[k])}" for k in SUMO)
    report.add(f"**What ran.** The SUMO highway studies ran at {budgets}.", "")
    report.add(subtitle("sumo", "Fig. 8 on SUMO (lane-change execution check)", 1), "")
    section_fig8(report, "sumo_50", ep50, specs["sumo_50"], "SUMO highway", budget=SUMO_BUDGET["sumo_50"],
                 execution_check=True)
    report.add(subtitle("sumo", "Fig. 9 on SUMO (lane-change execution check)", 2), "")
    eps, sums = data["sumo_scaling"]
    s = specs["sumo_scaling"]
    report.add(
        f"This study ran {budget_text(s)} at {', '.join(str(n) for n in s.drivers.count)} drivers: enough for the lane-"
        f"change statistics of {number('sumo', 4)} (500 drivers included), not for learning curves; 10 seeds × 2,000 "
        f"episodes would cost {10 * 2000 / (s.learning.seeds * s.learning.episodes):.0f}× its CPU time "
        f"(§{number('timings')}).", "")
    if s.learning.seeds > 1:
        section_scaling(report, "sumo_scaling", eps, sums, s, "SUMO highway scaling", budget=SUMO_BUDGET["sumo_scaling"],
                        execution_check=True)
    else:
        report.add(one_seed_scaling(eps), "")
    report.add(subtitle("sumo", "Fig. 10 on SUMO (lane-change execution check)", 3), "")
    ep1, _ = data["sumo_single"]
    section_single(report, "sumo_single", ep1, specs["sumo_single"], "SUMO single step", budget=SUMO_BUDGET["sumo_single"],
                   execution_check=True)

    report.add(
        subtitle("sumo", "Abstract model and SUMO side by side", 4), "",
        "Each SUMO study is paired with an abstract run of the *same* scenario (roads, drivers, episodes, "
        "seeds). Both draw start roads and exploration from the same random streams, so where they differ, "
        "SUMO's dynamics (refused or delayed lane changes, car following) made the difference. The paired column "
        "compares seed with seed (sign-flip test and 95 % bootstrap CI of SUMO − abstract).", "",
    )
    focus = side[side["study"].str.startswith(("sumo_50", "sumo_single"))]
    report.figure(figures.abstract_vs_sumo(focus), "abstract_vs_sumo.png",
                  "Final performance (last 10 % of episodes), abstract model (light) vs SUMO (hatched), same seeds and "
                  "draws; bars: mean over seeds, whiskers: ± σ over seeds")
    report.table(side.drop(columns=["abstract_std", "sumo_std", "gap", "ci_low", "ci_high", "requested", "completed"]).rename(
        columns={"abstract_mean": "abstract final", "sumo_mean": "SUMO final"}))
    completion = completion_by_drivers(side)
    worst = side.loc[side["gap"].abs().idxmax()]
    rates = completion.to_numpy()
    trend = ("were measured at one driver count" if rates.size < 2 else
             "fall as drivers are added" if (np.diff(rates) < 0).all() else
             "rise as drivers are added" if (np.diff(rates) > 0).all() else "do not move one way with the driver count")
    report.add(
        f"Completed lane changes {trend}: SUMO completed "
        + ", ".join(f"{rate:.1%} at {n} drivers" for n, rate in completion.items())
        + f" of the requested shifts (the multi-step studies, {' and '.join(MULTI_STEP)}; at each driver count every "
        "learner's requests pooled). What this cost the learners: "
        f"the mean |SUMO − abstract| gap in final performance is {side['gap'].abs().mean():.3f}, "
        f"the largest {worst['gap']:+.3f} ({worst['algorithm']}, {worst['study']}); "
        f"QUICR's largest is {side[side['algorithm'] == 'quicr']['gap'].abs().max():.3f}. "
        f"Collisions and teleports: {int(side['collisions'].sum())} and {int(side['teleports'].sum())}.",
        "", check_summary(side), "",
    )
    multi = pd.concat([data["sumo_50"][0], data["sumo_scaling"][0]], ignore_index=True)
    window = 20
    report.figure(figures.shift_completion(multi, window=window), "sumo_shift_completion.png",
                  f"SUMO, multi-step studies at every driver count (50: sumo_50; 40–500: sumo_scaling): fraction of "
                  f"requested lane shifts completed within the decision interval, per algorithm, trailing {window}-episode "
                  "window, all seeds pooled")


def section(ctx: Context) -> str:
    """The SUMO highway's subsections: the three experiments on the SUMO highway, beside the abstract model."""
    report = ctx.report()
    report.add(title("sumo", "The same on SUMO"), "")
    _write_sumo(report, ctx.data, ctx.specs)
    return report.text()
