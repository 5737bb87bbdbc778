"""The report's grid-world section: its statistics and how it is put into an existing report."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from analysis.curves import MIN_SEEDS
from analysis.gridworld import (
    FIGURE_BUDGET, GRID_NOTE, HEADING, LONG, LONG_ALGORITHMS, LONG_FACTOR, ablation_fails, ablation_reading, above,
    fig_claims, grid_studies, insert_section, long_finals, poor, random_level, simulated_random_level, small_at,
    still_rising,
    t975, under_training, value_underfoot, walker_visits, welch_ci,
)
from quicr_traffic import scenario as sio
from quicr_traffic.gridworld import GridProblem

REPORT = "# Title\n\n## 7. Performance\n\ntext\n\n## Appendix: the studies\n\nend\n"


def test_section_is_inserted_before_the_appendix_then_replaced_in_place() -> None:
    first = insert_section(REPORT, f"{HEADING}\n\nold numbers\n")
    assert first.index("## 7. Performance") < first.index(HEADING) < first.index("## Appendix")
    second = insert_section(first, f"{HEADING}\n\nnew numbers\n")
    assert "old numbers" not in second and "new numbers" in second
    assert second.count(HEADING) == 1 and second.endswith("end\n")
    assert second.replace(f"{HEADING}\n\nnew numbers\n\n", "") == REPORT


def test_t_quantiles_match_the_tables() -> None:
    # Student's t, 97.5 %: 2.571 (5 dof), 2.228 (10), 2.045 (29), 1.984 (100).
    for dof, table in ((5, 2.571), (10, 2.228), (29, 2.045), (100, 1.984)):
        assert t975(dof) == pytest.approx(table, abs=0.004)


def test_welch_interval_by_hand() -> None:
    a, b = np.array([1.0, 2.0, 3.0]), np.array([0.0, 0.0, 0.0, 0.0])
    diff, lo, hi = welch_ci(a, b)
    # var(a)/3 = 1/3, dof = 2; t(2) from the expansion, then the half-width t * sqrt(1/3).
    assert diff == 2.0 and hi - diff == pytest.approx(diff - lo)
    assert hi - diff == pytest.approx(t975(2.0) * np.sqrt(1 / 3))


def test_value_underfoot_weights_values_by_visits() -> None:
    p = GridProblem(2, 1, 1, (0.0, 0.5, 1.0, 0.25))
    assert value_underfoot(p, np.array([0, 2, 1, 1])) == pytest.approx((2 * 0.5 + 1.0 + 0.25) / 4)


# --------------------------------------------------------------------------- the random-policy level


def test_walker_visits_by_hand_on_two_by_two() -> None:
    # Start (1, 1) = square 3. Right and up run off the grid and stay (on 3), left goes to 2, down to 1.
    assert walker_visits(2, 1) == pytest.approx([0.0, 0.25, 0.25, 0.5])
    # Two steps: square 0 is reached from 1 or 2 (each 1/4, then 1/4 more): 1/8. Square 1: 1/4 at step 1, or at
    # step 2 from 3 (1/2 · 1/4) or from 0 (never at step 1): 1/4 + 1/8. Square 3: 1/2 (stays) + from 1 or 2 back
    # (1/4 · 1/4 each): 1/2 + 1/8.
    assert walker_visits(2, 2) == pytest.approx([0.125, 0.375, 0.375, 0.625])


def test_random_level_by_hand() -> None:
    p = GridProblem(2, 2, 1, (0.0, 0.5, 1.0, 0.25))
    # Two walkers, one step: P(some walker on j) = 1 − (1 − h_j)^2 = 0.4375 (squares 1, 2), 0.75 (square 3).
    # Bound: two slots at step 1, squares 1..3 reachable: 1.0 + 0.5.
    assert p.upper_bound() == pytest.approx(1.5)
    assert random_level(p) == pytest.approx((0.5 * 0.4375 + 1.0 * 0.4375 + 0.25 * 0.75) / 1.5)


def test_random_level_agrees_with_simulated_random_agents() -> None:
    p = GridProblem.build("edge", 5, 3, 4)
    rng = np.random.default_rng(7)
    values = np.array([simulated_random_level(p, 1, rng) for _ in range(3000)])
    assert random_level(p) == pytest.approx(values.mean(), abs=4 * values.std() / np.sqrt(values.size))


# --------------------------------------------------------------------------- the rules


def episodes_frame(curves_by_algorithm: dict[str, np.ndarray]) -> pd.DataFrame:
    """A tidy episodes table from per-algorithm arrays of shape (seeds, episodes), at 40 agents."""
    rows = []
    for algorithm, matrix in curves_by_algorithm.items():
        for seed, curve in enumerate(matrix):
            rows += [{"algorithm": algorithm, "drivers": 40, "seed": seed, "episode": e, "performance": v}
                     for e, v in enumerate(curve)]
    return pd.DataFrame(rows)


def test_still_rising_is_the_last_tenth_minus_the_tenth_before() -> None:
    seeds = np.arange(10)[:, None] * 0.01
    rising = seeds + np.arange(20) / 100  # +0.02 from episodes 16-17 to 18-19 on every seed
    flat = seeds + np.where(np.arange(20) % 2 == 0, 0.5, 0.6)
    c = still_rising(episodes_frame({"quicr": rising, "dl": flat}), "quicr")
    assert c[0] == pytest.approx(0.02) and c[1] == pytest.approx(0.02) and above(c)
    assert still_rising(episodes_frame({"quicr": rising, "dl": flat}), "dl")[0] == pytest.approx(0.0)


def finals(**means: float) -> dict[str, np.ndarray]:
    noise = np.linspace(-0.001, 0.001, 10)
    return {a: m + noise for a, m in means.items()}


def test_poor_means_below_every_learner_but_the_other_baseline() -> None:
    # Fig. 3 as measured: local 0.779 is runner-up above DL 0.751, below QUICR 0.853: partly.
    text, word = poor(finals(q=0.281, local=0.779, quicr=0.853, dl=0.751), "local", "q")
    assert word == "**partly consistent**" and "quicr − local = +0.074" in text and "dl − local = -0.028" in text
    assert poor(finals(q=0.429, local=0.731, quicr=0.915, dl=0.854), "local", "q")[1] == "**consistent**"
    assert poor(finals(q=0.3, local=0.9, quicr=0.85, dl=0.8), "local", "q")[1] == "**not consistent**"
    # Q is judged against QUICR and DL, not against local.
    assert poor(finals(q=0.281, local=0.779, quicr=0.853, dl=0.751), "q", "local")[1] == "**consistent**"


def test_dl_rows_are_split_and_computed() -> None:
    final = finals(q=0.28, local=0.78, quicr=0.85, dl=0.75)
    early = finals(q=0.26, local=0.544, quicr=0.553, dl=0.535)  # DL − QUICR = −0.018, as measured on Fig. 3
    first = finals(q=0.26, local=0.30, quicr=0.29, dl=0.28)
    underfoot = finals(local=0.36, quicr=0.32)
    flat = (0.001, -0.001, 0.003, 0.5, 10)
    claims = {c[0]: c for c in fig_claims("Edge", early, final, first, underfoot, flat)}
    assert claims["DL learns faster than QUICR at first"][2] == "**not consistent**"
    assert "QUICR is ahead early" in claims["DL learns faster than QUICR at first"][1]
    stagnates = next(k for k in claims if k.startswith("DL stagnates below QUICR"))
    assert claims[stagnates][2] == "**consistent**"
    # A significant rise inside ±0.02 is still flat (Fig. 3: +0.002 [+0.000, +0.004], p = 0.047); one leaving it is not.
    small = (0.002, 0.0002, 0.0044, 0.047, 30)
    assert {c[0]: c for c in fig_claims("Edge", early, final, first, underfoot, small)}[stagnates][2] == "**consistent**"
    rising = (0.03, 0.025, 0.035, 0.002, 10)
    claims = {c[0]: c for c in fig_claims("Edge", early, final, first, underfoot, rising)}
    assert claims[stagnates][2] == "**partly consistent**"
    faster = finals(q=0.26, local=0.544, quicr=0.553, dl=0.6)
    claims = {c[0]: c for c in fig_claims("Edge", faster, final, first, underfoot, flat)}
    assert claims["DL learns faster than QUICR at first"][2] == "**consistent**"


def test_ablation_fails_only_at_or_below_random_and_below_the_step() -> None:
    ones = np.ones((10, 100))
    noise = np.linspace(-0.001, 0.001, 10)[:, None]
    runs = {}
    for a, with_step, alone in (("q", 0.27, 0.17), ("local", 0.70, 0.26), ("quicr", 0.76, 0.256), ("dl", 0.70, 0.31)):
        runs[(a, True)], runs[(a, False)] = with_step * ones + noise, alone * ones + noise
    fails = ablation_fails(runs, level=0.26)
    # local's 0.26 is not above the level 0.26; DL's 0.31 is above it, so DL does not fail.
    assert fails == {"q": True, "local": True, "quicr": True, "dl": False}
    text = ablation_reading(runs, 0.26, 10, 100, enough=True)
    assert "3 of 4 learners failing" in text and "dl ends at 0.310" in text
    runs[("dl", False)] = 0.2 * ones + noise
    assert "every learner failing" in ablation_reading(runs, 0.26, 10, 100, enough=True)


def test_under_training_reads_each_case() -> None:
    gain, none = (0.1, 0.08, 0.12, 0.002, 10), (0.001, -0.01, 0.012, 0.6, 10)
    rising, flat = (0.01, 0.005, 0.015, 0.002, 10), (0.0, -0.002, 0.002, 0.9, 10)
    assert "no fall by the rule" in under_training(0.85, 0.9, gain, flat)
    assert under_training(0.64, 0.82, gain, flat).startswith("the fall at the figure's budget is under-training")
    assert "how much is open" in under_training(0.64, 0.72, gain, rising)
    assert "the rest is not" in under_training(0.64, 0.72, gain, flat)
    assert under_training(0.64, 0.65, none, flat).startswith("the fall is not under-training")
    assert under_training(0.64, 0.82, none, flat).startswith("open:")


def test_long_finals_take_the_budget_window_of_the_same_runs() -> None:
    curve = np.tile(np.arange(50, dtype=float), (3, 1))
    at_budget, end = long_finals(episodes_frame({"quicr": curve}), 20, "quicr")
    assert at_budget == pytest.approx([18.5] * 3) and end == pytest.approx([47.0] * 3)


def test_value_underfoot_per_seed() -> None:
    p = GridProblem(2, 1, 1, (0.0, 0.5, 1.0, 0.25))
    assert value_underfoot(p, np.array([[0, 2, 1, 1], [0, 0, 1, 0]])) == pytest.approx([2.25 / 4, 1.0])


def test_rule_one_budgets_are_fixed_per_figure_and_the_scaling_studies_meet_them() -> None:
    for key, budget in FIGURE_BUDGET.items():
        s = sio.builtin(key)
        assert s.learning.episodes == budget and s.learning.seeds >= MIN_SEEDS
    specs = grid_studies(quick=False)
    for key, long_key in LONG.items():
        long = specs[long_key]
        assert long.drivers.count == (400,) and long.learning.algorithms == LONG_ALGORITHMS
        assert long.learning.seeds >= MIN_SEEDS and long.learning.episodes == LONG_FACTOR * FIGURE_BUDGET[key] > 2000


def test_the_domain_note_states_no_result() -> None:
    # Interpretive text in the note is marked as a conjecture; it gives no number or direction of a result.
    assert "Conjecture (the authors'):" in GRID_NOTE
    text = re.sub(r"\b8\.\d\b", "§", GRID_NOTE)  # references to the section's parts
    assert not re.search(r"\d\.\d|\d+ ?%|fails|better|worse", text)


def test_small_at_reads_the_longer_study_only_where_it_continues_the_scaling_runs() -> None:
    longer = np.tile(np.arange(40, dtype=float), (3, 1)) + np.arange(3)[:, None]
    scaling = episodes_frame({"quicr": longer[:2, :10]})
    # Episodes 36-39 of the first two seeds: 37.5 and 38.5.
    assert small_at(episodes_frame({"quicr": longer}), scaling, 40, 40) == pytest.approx([37.5, 38.5])
    assert small_at(episodes_frame({"quicr": longer + 1e-9}), scaling, 40, 40) is None  # not the same runs
    assert small_at(episodes_frame({"quicr": longer}), scaling, 40, 50) is None  # too short
    assert small_at(None, scaling, 40, 40) is None
