"""Report section ``single`` (numbered in analysis/outline.py): seed Fig. 10, the single-step problem, and DL's counterfactual road."""

from __future__ import annotations

from analysis import curves
from analysis.outline import title
from analysis.seed_figures import dl_variants, section_single
from analysis.text import Context


def section(ctx: Context) -> str:
    """The Fig. 10 section: seed Fig. 10, the single-step problem, with DL's counterfactual variants."""
    report = ctx.report()
    report.add(title("single", "Seed Fig. 10: the single-step problem"), "")
    episodes, _ = ctx.data["abstract_single"]
    s = ctx.specs["abstract_single"]
    quicr = curves.final_per_seed(curves.seed_matrix(episodes, "quicr")[0])
    start = curves.final_per_seed(curves.seed_matrix(episodes, "dl")[0])
    budget = 2000  # rule 1's episode budget for seed Fig. 10
    variants = dl_variants(s, ctx.out / "data", quicr, start, budget)
    section_single(report, "abstract_single", episodes, s, "Abstract single step", budget=budget, variants=variants)
    return report.text()
