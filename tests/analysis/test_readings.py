"""The sections' readings: each interpretive clause printed only where its numbers bear it out."""

from __future__ import annotations


def test_the_alignment_reading_follows_the_numbers() -> None:
    import pandas as pd

    from analysis.sections.alignment import through_time_reading

    def pooled(dl: list[float], local: list[float]) -> pd.DataFrame:
        return pd.DataFrame([{"scheme": scheme, "step": t, "alignment": a}
                             for scheme, values in (("dl", dl), ("local", local)) for t, a in enumerate(values)])

    seen = through_time_reading(pooled([0.47, 0.46, 1.0], [0.46, 0.47, 0.48]))
    assert "DL is aligned at the last step (1.000) and not before it (0.460–0.470)" in seen
    assert "Local is not aligned at any step" in seen
    # Had DL been aligned throughout, the reading would say so, not repeat the seed's argument.
    other = through_time_reading(pooled([0.95, 0.97, 1.0], [0.46, 0.95, 0.48]))
    assert "DL is aligned at every step" in other and "Sec. 3.4" not in other
    assert "Local's alignment is 0.460–0.950 before the last step and 0.480 at it" in other


def test_the_tragedy_cites_the_unweighted_cells_of_the_robustness_grid(tmp_path) -> None:
    import pandas as pd

    from analysis.sections.tragedy import unweighted_tragedy

    assert unweighted_tragedy(tmp_path / "absent.csv") == ""
    cells = pd.DataFrame({"roads": ["unweighted"] * 3 + ["default"] * 2, "drivers": [50, 50, 500, 50, 50],
                          "local_falls": [True, False, True, True, True]})
    cells.to_csv(tmp_path / "summary.csv", index=False)
    text = unweighted_tragedy(tmp_path / "summary.csv")
    assert ("in 1 of 2 cells at 50 drivers; 1 of 1 cells at 500 drivers (on the default, weighted roads: 2 of 2 cells "
            "at 50 drivers)") in text
    # The looser test suggests it, nothing here tests it: the reading carries the house label of a conjecture.
    assert "Conjecture (this report's, not tested here): a rise and fall of that kind does not need drivers overusing" in text
    cells.assign(local_falls=[False, False, False, True, True]).to_csv(tmp_path / "summary.csv", index=False)
    assert "Without weights the Tragedy does not appear" in unweighted_tragedy(tmp_path / "summary.csv")


def test_the_overuse_reading_names_the_road_property_it_follows() -> None:
    import numpy as np

    from analysis.sections.tragedy import overuse_reading

    # Ranks: overuse (2, 1, 3); weight (1, 3, 2): rho = -1/2 by hand; w*c = (10, 1, 50): (2, 1, 3), rho = 1.
    text = overuse_reading(np.array([3.0, 0.0, 5.0]), np.array([1.0, 10.0, 5.0]), np.array([10.0, 0.1, 10.0]))
    assert "ρ = -0.50 (permutation p = " in text and "ρ = +1.00 (p = " in text
    # Over 3 roads a permutation p is at least 2/6: nothing is significant, and the text says so.
    assert "Neither correlation is significant at 0.05" in text
    # Eight roads, overuse rising with the weight and two twins (the same w and c) 6 apart.
    weight = np.array([1.0, 2, 3, 4, 5, 6, 7, 8])
    capacity = np.array([4.0, 4, 4, 4, 4, 4, 4, 4]) + np.array([0, 0, 0, 0, 0, 0, 0, 1.0])
    overuse = np.array([1.0, 2, 3, 4, 5, 6, 7, 8])
    strong = overuse_reading(overuse, weight, capacity)
    assert "ρ = +1.00 (permutation p = " in strong and "Both correlations are significant" in strong
    twins = overuse_reading(np.array([6.0, 0.0, 1.0]), np.array([1.0, 1.0, 2.0]), np.array([3.0, 3.0, 1.0]))
    assert "Roads 0 and 1 have the same (w, c) = (1, 3.0) and overuse +6.00 against +0.00" in twins
    assert "depends on more than (w, c)" in twins


def test_the_distance_reading_says_a_multi_step_equilibrium_does_not_describe_the_learners() -> None:
    import pandas as pd

    from analysis.sections.tragedy import distance_reading

    rows = pd.DataFrame({"single-step: moves to an equilibrium (median)": [10, 2, 4, 6, 3],
                         "multi-step: moves to an equilibrium (median)": [15, 21, 7, 20, float("nan")]})
    text = distance_reading(rows)
    assert "2–10 single-driver moves" in text and "7–21 in the multi-step one" in text
    assert "No multi-step learner sits at an equilibrium of its game." in text  # 7 is not above the single-step 10
    far = distance_reading(rows.assign(**{"multi-step: moves to an equilibrium (median)": [15, 21, 12, 20, None]}))
    assert "every learner is further from its game's equilibrium than any is in the single-step one" in far


def test_the_tragedy_reads_the_unweighted_cells_by_rule_4_where_the_grid_decides_it(tmp_path) -> None:
    import math

    import pandas as pd

    from analysis.sections.tragedy import unweighted_tragedy

    nan = math.nan
    cells = pd.DataFrame({"roads": ["unweighted"] * 3 + ["default"] * 3, "drivers": [50, 50, 500, 50, 50, 500],
                          "local_falls": [True, True, True, True, False, False],
                          "local_rule4": [1.0, 0.0, nan, 0.0, 0.0, nan]})
    cells.to_csv(tmp_path / "summary.csv", index=False)
    text = unweighted_tragedy(tmp_path / "summary.csv")
    assert ("local Q rises and then falls by rule 4 in 1 of 2 cells at 50 drivers (on the default, weighted roads: 0 "
            "of 2 cells at 50 drivers)") in text
    assert "At 500 drivers rule 4 decides no cell" in text and "finds it in 1 of 1 cells at 500 drivers" in text
    # Only what was measured: the unweighted set keeps unequal capacities, so some roads remain more beneficial.
    assert "some roads remain more beneficial than others" in text and "Conjecture" not in text
    assert "does not need unequal weights" in text and "over the cells rule 4 decides (one test per cell)" in text
    # Not "with every weight 1" outright: in 1 of the 2 unweighted cells rule 4 decides.
    assert "can rise and fall with every weight 1: in 1 of the 2 unweighted cells rule 4 decides" in text
    assert "no road is more beneficial" not in text
    cells.assign(local_rule4=[0.0, 0.0, nan, 1.0, 0.0, nan]).to_csv(tmp_path / "summary.csv", index=False)
    assert "without weights local Q does not rise and fall in any cell" in unweighted_tragedy(tmp_path / "summary.csv")
