"""Report section ``fig8`` (numbered in analysis/outline.py): seed Fig. 8, the abstract model at 50 drivers."""

from __future__ import annotations

import pandas as pd

from analysis.outline import title
from analysis.robustness import rule4_cells
from analysis.seed_figures import dl_early_row, section_fig8
from analysis.text import Context


def section(ctx: Context) -> str:
    """The Fig. 8 section: seed Fig. 8 on the abstract model at 50 drivers."""
    report = ctx.report()
    report.add(title("fig8", "Seed Fig. 8: abstract model, 50 drivers"), "")
    episodes, _ = ctx.data["abstract_50"]
    s = ctx.specs["abstract_50"]
    # Rule 4's row is read at the project's default cell; the robustness grid (built before this section when both
    # are rebuilt: python -m analysis --only robustness, then --only fig8) gives it over the other cells too.
    cells = rule4_cells(ctx.out / "data" / ("robustness-quick" if ctx.args.quick else "robustness") / "summary.csv")
    section_fig8(report, "abstract_50", episodes, s, "Abstract model", budget=2000, tragedy_cells=cells)
    report.table(pd.DataFrame([dl_early_row(episodes, s)], columns=["seed's claim", "measured here", "rule", "verdict"]))
    return report.text()
