"""The SUMO highway's execution check (report §4.4): rule 3 on SUMO − abstract, and its one-sentence summary."""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis import curves
from analysis.sections.sumo import check_summary, execution_check


def test_the_check_passes_inside_the_margin_and_is_not_shown_outside_it() -> None:
    rng = np.random.default_rng(3)
    base = rng.uniform(0.7, 0.9, size=10)
    tight = base + rng.normal(0.0, 0.002, size=10)  # differences of ~0.002: CI well inside ±0.02
    same, cmp = curves.identical(tight, base)
    assert same and execution_check(same, cmp, 10) == "passes"
    wide = base + np.array([0.06, -0.05, 0.04, -0.06, 0.05, -0.04, 0.06, -0.05, 0.05, -0.06])  # mean ~0, CI wide
    same, cmp = curves.identical(wide, base)
    assert not same and execution_check(same, cmp, 10) == "not shown: CI leaves ±0.02, no significant difference"
    shifted = base + 0.05  # every seed +0.05: significant, outside the margin
    same, cmp = curves.identical(shifted, base)
    assert execution_check(same, cmp, 10) == "not shown: CI leaves ±0.02, a significant difference"
    assert execution_check(True, cmp, 1) == "n = 1: no test"


def test_the_summary_counts_the_tested_learner_studies_only() -> None:
    side = pd.DataFrame({"study": ["sumo_50 (n=50)"] * 2 + ["sumo_scaling (n=40)"],
                         "algorithm": ["q", "quicr", "q"],
                         "execution check (rule 3)": ["not shown: CI leaves ±0.02, no significant difference",
                                                      "passes", "n = 1: no test"]})
    text = check_summary(side)
    assert "it passes for 1 of 2 learner-studies" in text
    assert "not shown for q in sumo_50 (n=50) (none of these differences is significant" in text
