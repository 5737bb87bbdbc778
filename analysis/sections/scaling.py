"""Report section ``scaling`` (2): seed Fig. 9, 40 to 500 drivers on the abstract model."""

from __future__ import annotations

from analysis.seed_figures import section_scaling
from analysis.text import Context


SCALING_NOTE = (
    "Why no tenfold gap: performance here is G/G*, and drivers that pick roads uniformly at random already score "
    "the random level (0.67–0.72 here), so no learner can be ten times better than another in G/G* unless one falls "
    "far below random. The seed normalises \"the system reward\" without saying how; the ratio of normalised gains "
    "(each learner's improvement over the random level, as a fraction of the possible improvement) is the closest "
    "reading of its claim we can measure. Each learner's own episode 0 equals the random level within noise (all "
    "Q-tables are zero there, so all learners play the same random episode)."
)


def section(ctx: Context) -> str:
    """Section 2: seed Fig. 9, scaling from 40 to 500 drivers on the abstract model."""
    report = ctx.report()
    report.add("## 2. Seed Fig. 9: scaling from 40 to 500 drivers", "")
    section_scaling(report, "abstract_scaling", *ctx.data["abstract_scaling"], ctx.specs["abstract_scaling"],
                    "Abstract model scaling", budget=2000)
    report.add(SCALING_NOTE, "")
    return report.text()
