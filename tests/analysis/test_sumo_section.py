"""The SUMO highway's execution check (report §4.4): rule 3 on SUMO − abstract, and its one-sentence summary."""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis import curves
from analysis.sections import sumo
from analysis.sections.sumo import check_summary, execution_check


def test_the_check_passes_inside_the_margin_is_not_shown_outside_it_and_fails_on_a_significant_difference() -> None:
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
    # Rule 3's other cases (curves.nearly_identical): a significant difference fails, partly when within ±0.04.
    assert execution_check(same, cmp, 10) == "fails: CI leaves ±0.02, a significant difference beyond ±0.04"
    same, cmp = curves.identical(base + 0.03, base)
    assert execution_check(same, cmp, 10) == "fails: CI leaves ±0.02, a significant difference within ±0.04 (partly)"
    assert execution_check(True, cmp, 1) == "n = 1: no test"


def test_the_summary_counts_the_tested_learner_studies_only() -> None:
    side = pd.DataFrame({"study": ["sumo_50 (n=50)"] * 2 + ["sumo_scaling (n=40)"],
                         "algorithm": ["q", "quicr", "q"],
                         "execution check (rule 3)": ["not shown: CI leaves ±0.02, no significant difference",
                                                      "passes", "n = 1: no test"]})
    text = check_summary(side)
    assert "it passes for 1 of 2 learner-studies" in text
    assert "not shown for q in sumo_50 (n=50) (none of these differences is significant" in text


def test_each_completion_share_names_its_study_and_pools_its_learners_requests() -> None:
    # Pooled, sumo_50 completes (990 + 480) / (1000 + 500) = 98.0 %, not the mean of the learners' 99.0 % and 96.0 %.
    side = pd.DataFrame({"study": ["sumo_50 (n=50)"] * 2 + ["sumo_single (n=50)"] + ["sumo_scaling (n=40)"] * 2
                         + ["sumo_scaling (n=500)"],
                         "requested": [1000.0, 500.0, 200.0, 100.0, 300.0, 0.0],
                         "completed": [990.0, 480.0, 200.0, 99.0, 297.0, 0.0],
                         "gap": [0.01, -0.02, 0.0, 0.0, 0.0, 0.0]})
    assert sumo.completed_share(side.iloc[:2]) == 1470 / 1500
    by_drivers = sumo.completion_by_drivers(side)
    # The single-step study is not in the multi-step shares; no requests give no share.
    assert by_drivers.index.tolist() == [40, 50, 500]
    assert by_drivers[40] == 396 / 400 and by_drivers[50] == 1470 / 1500 and np.isnan(by_drivers[500])
    side = side.assign(algorithm=["q", "dl", "q", "q", "dl", "q"],
                       **{"execution check (rule 3)": ["passes", "not shown: CI leaves ±0.02, no significant difference",
                                                       "passes", "n = 1: no test", "n = 1: no test", "n = 1: no test"],
                          "ci_low": [0.0, -0.05, -0.01, np.nan, np.nan, np.nan],
                          "ci_high": [0.02, 0.01, 0.01, np.nan, np.nan, np.nan],
                          "seeds": [10, 10, 10, 1, 1, 1],
                          "mean speed (m/s)": [18.0, 18.0, 18.0, 18.0, 18.0, 7.5]})
    side.loc[5, ["requested", "completed"]] = [1000.0, 810.0]
    caveat = sumo._caveat(side)
    # The caveat's sumo_50 share is the one quoted at 50 drivers: one number for one thing.
    assert "98.0% of the requested lane changes in sumo_50 (multi-step) and 100.0% in sumo_single (single-step)" \
        in caveat
    # The mean gap names its set (|0.01|, |-0.02|, 0: 0.010), and rule 3's CIs say where the match is shown.
    assert ("over the 50-driver studies (sumo_50 and sumo_single, 3 learner-studies of 10 seeds), |SUMO − abstract| "
            "in final performance is 0.010 on average (largest 0.020); but rule 3's paired CI lies inside ±0.02 for 2 "
            "of 3 of them only, and is not shown for dl in sumo_50 (the widest CI: dl in sumo_50, [-0.050, +0.010])"
            ) in caveat
    assert "At 500 drivers (sumo_scaling, one seed) the highway is no longer in free flow: mean speed 7.5 m/s, 81% of" \
        in caveat


def test_the_caveat_names_the_seeds_and_needs_no_ci_from_one_seed_studies() -> None:
    # The quick report's SUMO studies have one seed: no CI, so no widest CI is named, and the seed count is printed.
    side = pd.DataFrame({"study": ["sumo_50 (n=50)", "sumo_single (n=50)"], "algorithm": ["q", "quicr"],
                         "gap": [0.01, -0.02], "ci_low": [np.nan, np.nan], "ci_high": [np.nan, np.nan],
                         "seeds": [1, 1], "execution check (rule 3)": ["n = 1: no test"] * 2,
                         "requested": [10.0, 10.0], "completed": [10.0, 9.0], "mean speed (m/s)": [18.0, 18.0]})
    text = sumo._caveat(side)
    assert "2 learner-studies of 1 seeds" in text and "widest CI" not in text
    assert "largest gap is -0.020 (quicr, sumo_single (n=50))" in text
