"""Report section ``scaling`` (numbered in analysis/outline.py): seed Fig. 9, 40 to 500 drivers on the abstract model."""

from __future__ import annotations

import pandas as pd

from analysis.outline import title
from analysis.seed_figures import random_level_of, section_scaling
from analysis.text import Context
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
        f"{max(gaps):.3f} over the sizes."
    )


def section(ctx: Context) -> str:
    """The Fig. 9 section: seed Fig. 9, scaling from 40 to 500 drivers on the abstract model."""
    report = ctx.report()
    report.add(title("scaling", "Seed Fig. 9: scaling from 40 to 500 drivers"), "")
    section_scaling(report, "abstract_scaling", *ctx.data["abstract_scaling"], ctx.specs["abstract_scaling"],
                    "Abstract model scaling", budget=2000)
    report.add(scaling_note(ctx.specs["abstract_scaling"], ctx.data["abstract_scaling"][0]), "")
    return report.text()
