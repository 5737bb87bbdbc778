"""Report section ``scaling`` (numbered in analysis/outline.py): seed Fig. 9, 40 to 500 drivers on the abstract model."""

from __future__ import annotations

import pandas as pd

from analysis import verdicts
from analysis.outline import number, title
from analysis.seed_figures import random_level_of, road_set_dependence, section_scaling
from analysis.text import Context, budget_text
from quicr_traffic.scenario import Scenario


def scaling_note(s: Scenario, episodes: pd.DataFrame) -> str:
    """Why G/G* ratios cannot be tenfold here: the random level at each size, and episode 0 against it (computed)."""
    counts = sorted(int(n) for n in s.drivers.count)
    levels = [random_level_of(s, n) for n in counts]
    first = episodes[(episodes["episode"] == 0) & (episodes.get("phase", "train") == "train")]
    gaps = [abs(first[first["drivers"] == n]["performance"].mean() - level) for n, level in zip(counts, levels)]
    return (
        "Why the ratio of normalised gains: performance here is G/G*, and drivers that pick roads uniformly at random "
        f"already score the random level ({min(levels):.2f}–{max(levels):.2f} over these sizes), so one learner can be "
        "ten times another in G/G* only if that one falls far below random. The seed normalises \"the system reward\" "
        "without saying how; the ratio of normalised gains (each learner's improvement over the random level, as a "
        "fraction of the possible improvement) is the closest reading of its claim we can measure. Episode 0 (all "
        "Q-tables zero, so every learner plays the same random episode) differs from the exact random level by at most "
        f"{max(gaps):.4f} over the sizes (to four decimals: the tables round both to three)."
    )


#: The variant the unweighted study's claim rows name (analysis/verdicts.py reads them as variants of one sentence).
UNWEIGHTED = verdicts.UNWEIGHTED_ROADS


def unweighted_intro(s: Scenario) -> str:
    """What the unweighted study is: the weighted study's scenario with every weight 1."""
    counts = sorted(int(n) for n in s.drivers.count)
    capacity = ", ".join(f"{c:g}" for c in s.roads.capacity)
    return (
        "**The unweighted road set (eq. 13 as printed).** The seed's eq. 13, `r = Σ_j k_j exp(−k_j/c_j)`, has no "
        "weight; this project's road set above weighs each road by w_j. The same study, its sizes "
        f"({', '.join(map(str, counts))} drivers), {budget_text(s)}, learners and run seed {s.learning.seed}, on the "
        f"road set of section {number('robustness')}'s `unweighted` cells: the same capacities ({capacity} at "
        f"{s.roads.reference_drivers} drivers, scaled with n), every w_j = "
        f"{', '.join(sorted({f'{w:g}' for w in s.roads.weight}))}. Its rows are judged by the same functions and rules "
        f"as those above, as variants of the same sentences (\"{UNWEIGHTED}\"):"
    )


def section(ctx: Context) -> str:
    """The Fig. 9 section: seed Fig. 9, scaling from 40 to 500 drivers on the abstract model, on both road sets."""
    report = ctx.report()
    report.add(title("scaling", "Seed Fig. 9: scaling from 40 to 500 drivers"), "")
    weighted = section_scaling(report, "abstract_scaling", *ctx.data["abstract_scaling"], ctx.specs["abstract_scaling"],
                               "Abstract model scaling", budget=2000)
    report.add(scaling_note(ctx.specs["abstract_scaling"], ctx.data["abstract_scaling"][0]), "")
    s = ctx.specs["abstract_scaling_unweighted"]
    report.add(unweighted_intro(s), "")
    unweighted = section_scaling(report, "abstract_scaling_unweighted", *ctx.data["abstract_scaling_unweighted"], s,
                                 "Abstract model scaling, unweighted roads", budget=2000, variant=UNWEIGHTED)
    report.add(road_set_dependence(weighted, unweighted, ("this project's weighted road set",
                                                                 "the unweighted road set")), "")
    return report.text()
