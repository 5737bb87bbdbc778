"""The report's curve statistics and verdict rules (analysis/curves.py), on hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from analysis import curves
from quicr_traffic.optimum import optimal_allocation
from quicr_traffic.road import RoadSet


def test_trailing_mean_never_looks_ahead() -> None:
    curve = np.array([0.0, 0.0, 1.0, 1.0, 1.0])
    smooth = curves.trailing(curve, 2)
    assert smooth.tolist() == [0.0, 0.0, 0.5, 1.0, 1.0]
    # Changing a later value leaves every earlier smoothed value as it was.
    later = curve.copy()
    later[4] = 9.0
    assert curves.trailing(later, 2)[:4].tolist() == smooth[:4].tolist()


def test_window_is_two_percent_and_at_least_five() -> None:
    assert curves.window_size(2000) == 40
    assert curves.window_size(100) == 5


def test_episodes_to_level_per_seed_with_censoring() -> None:
    # Window 5 (100 episodes): seed 0 is at 1.0 from episode 10 on, so its trailing mean of 5 first
    # reaches 0.9 at episode 14; seed 1 never does.
    matrix = np.zeros((2, 100))
    matrix[0, 10:] = 1.0
    times = curves.episodes_to_level(matrix)
    assert times[0] == 14.0 and math.isinf(times[1])


def test_censored_median() -> None:
    assert curves.censored_median(np.array([3.0, 5.0, math.inf])) == 5.0
    assert math.isinf(curves.censored_median(np.array([3.0, math.inf])))  # half censored
    assert curves.speed_text(np.array([3.0, 5.0, math.inf]), 400) == "5 (2/3 seeds reach it)"
    assert curves.speed_text(np.array([3.0, math.inf, math.inf]), 400) == "> 400 (1/3 seeds reach it)"


def test_random_level_equals_the_binomial_expectation_by_monte_carlo() -> None:
    roads = RoadSet((2.0, 1.0, 4.0), (1.0, 5.0, 2.0))
    n = 6
    utility, _ = roads.tables(n)
    cap, wts = roads.arrays()
    star = optimal_allocation(n, cap, wts).value
    level = curves.random_level(n, utility, star)
    rng = np.random.default_rng(0)
    k = np.stack([np.bincount(rng.integers(0, 3, n), minlength=3) for _ in range(200_000)])
    simulated = float(roads.utility(k).mean() / star)
    assert level == pytest.approx(simulated, abs=2e-3)
    # One road: every driver is on it, so the level is G(n) / G(n) = 1.
    single = RoadSet((2.0,), (1.0,))
    assert curves.random_level(4, single.tables(4)[0], optimal_allocation(4, (2.0,), (1.0,)).value) == pytest.approx(1.0)


def test_normalised_gain_and_gain_ratio() -> None:
    assert curves.normalised_gain(0.75, 0.5) == pytest.approx(0.5)
    assert curves.normalised_gain(1.0, 0.7) == pytest.approx(1.0)
    a, b = np.array([0.9, 0.9, 0.9]), np.array([0.6, 0.6, 0.6])
    ratio, (lo, hi) = curves.gain_ratio(a, b, 0.5)
    assert ratio == pytest.approx(4.0) and lo == pytest.approx(4.0) and hi == pytest.approx(4.0)


def _episodes(curves_by_algorithm: dict[str, np.ndarray]) -> pd.DataFrame:
    rows = []
    for algorithm, matrix in curves_by_algorithm.items():
        for seed, row in enumerate(matrix):
            rows.append(pd.DataFrame({"model": "abstract", "algorithm": algorithm, "drivers": 50, "seed": seed,
                                      "episode": np.arange(row.size), "performance": row}))
    return pd.concat(rows, ignore_index=True)


def test_curve_stats_and_the_rise_and_fall_rule() -> None:
    # 10 seeds x 100 episodes: up to 0.9 by episode 20, down to 0.6 from episode 50 (with seed noise).
    base = np.concatenate([np.linspace(0.5, 0.9, 20), np.full(30, 0.9), np.full(50, 0.6)])
    matrix = np.stack([base + 0.001 * i for i in range(10)])
    s = curves.curve_stats(_episodes({"local": matrix}), "local")
    assert s.seeds == 10 and s.episodes == 100
    assert s.final == pytest.approx(0.6 + 0.001 * np.arange(10))
    # The first trailing window of 5 lying wholly on the plateau (episodes 19-23) ends at episode 23.
    assert s.peak == pytest.approx(0.9045, abs=1e-9) and s.peak_episode == 23
    ok, partly, cmp = curves.rises_then_falls(s)
    # Rule 4 locates the window on the even seeds (the same episode 23 here) and tests the odd seeds' drop.
    assert s.held_out_peak_episode == 23 and s.held_out_window.size == 5 == s.held_out_final.size
    assert s.held_out_final == pytest.approx(0.6 + 0.001 * np.arange(1, 10, 2))
    # Every condition of size and shape holds, but 5 test seeds cannot reach p < 0.05 (floor 2/2^5): no verdict.
    assert ok is None and not partly and cmp.n == 5 and cmp.difference == pytest.approx(0.3, abs=1e-9)
    assert cmp.p_value == pytest.approx(2 / 2 ** 5)
    # 12 seeds give 6 test seeds, whose floor 2/2^6 = 0.031 is below 0.05: the rule decides, and the curve holds.
    twelve = curves.curve_stats(_episodes({"local": np.stack([base + 0.001 * i for i in range(12)])}), "local")
    ok12, partly12, cmp12 = curves.rises_then_falls(twelve)
    assert (ok12, partly12) == (True, False) and cmp12.n == 6 and cmp12.p_value == pytest.approx(2 / 2 ** 6)
    assert curves.rise(twelve)[0] is True and curves.rise(s)[0] is None
    flat = curves.curve_stats(_episodes({"local": np.stack([np.full(100, 0.8) + 0.001 * i for i in range(10)])}), "local")
    assert not curves.rises_then_falls(flat)[0]


def test_rule_4_denies_below_its_line_withholds_across_it_and_grades_a_fall_not_on_every_seed() -> None:
    # 12 seeds x 100 episodes (W = 5): 0.7 for the first 10 episodes, a plateau at 0.7 + r from episode 10 to 39,
    # then 0.7 to the end. The held-out window (on the plateau) rises and drops by r on the odd seeds, each seed's
    # plateau shifted by +-0.01, +-0.005 or +-0.008 (mean 0): a CI of about r +- 0.006.
    def stats(r: float) -> curves.CurveStats:
        base = np.concatenate([np.full(10, 0.7), np.full(30, 0.7 + r), np.full(60, 0.7)])
        noise = 0.01 * np.array([0, 1, 0, -1, 0, 0.5, 0, -0.5, 0, 0.8, 0, -0.8])
        return curves.matrix_stats(base + noise[:, None] * ((np.arange(100) >= 10) & (np.arange(100) < 40)), "local")

    assert curves.rises_then_falls(stats(0.10))[:2] == (True, False)
    # A rise and drop of 0.05: each CI straddles the line (either side would give a different word): no verdict.
    outcome, partly, drop = curves.rises_then_falls(stats(0.05))
    assert drop.ci[0] < curves.RISE_AND_DROP < drop.ci[1] and (outcome, partly) == (None, False)
    # Of 0.02: wholly below the line, though significantly above 0: not consistent.
    outcome, _, drop = curves.rises_then_falls(stats(0.02))
    assert drop.ci[1] < curves.RISE_AND_DROP and drop.p_value < curves.ALPHA and outcome is False
    assert curves._rule4(True, ["above", "above"], False, 6) == (False, True)  # only the mean falls: partly
    assert curves._rule4(False, ["above", "above"], True, 6) == (False, False)  # the peak in the second half
    assert curves._rule4(True, ["above", "straddles"], True, 5) == (None, False)


def test_rule_4_is_not_testable_without_room_to_rise() -> None:
    # Every learner starts at 0.80 (episode 0); the best ends at 0.84, 0.04 above: no room for a rise of 0.05.
    flat = {a: curves.matrix_stats(np.tile(np.r_[0.80, np.full(99, end)], (12, 1)), a)
            for a, end in (("local", 0.70), ("quicr", 0.84))}
    assert not curves.room_to_rise(flat)
    assert curves.rule4_word(flat, "local", curves.word) == curves.NOT_TESTABLE
    assert curves.rule4_word(flat, "local", lambda *a: curves.NO_VERDICT) == curves.NO_VERDICT
    room = {**flat, "quicr": curves.matrix_stats(np.tile(np.r_[0.80, np.full(99, 0.86)], (12, 1)), "quicr")}
    assert curves.room_to_rise(room) and curves.rule4_word(room, "local", curves.word) == "**not consistent**"


def test_the_comparison_rules() -> None:
    rng = np.random.default_rng(1)
    a = 0.9 + 0.01 * rng.standard_normal(10)
    assert curves.above(a + 0.05, a)[0]
    assert not curves.above(a, a + 0.05)[0]
    assert curves.identical(a + 0.001, a)[0]
    assert not curves.identical(a + 0.05, a)[0]
    assert curves.enough(10, 2000, 2000) and not curves.enough(3, 2000, 2000) and not curves.enough(10, 500, 2000)


def test_rule_3_prints_a_fourth_decimal_only_where_a_number_is_near_its_line() -> None:
    from quicr_traffic.stats import PairedComparison

    def pair(difference: float, lo: float, hi: float) -> PairedComparison:
        return PairedComparison(n=30, mean_a=0.9, mean_b=0.9 - difference, difference=difference, ci=(lo, hi),
                                p_value=1e-05)

    # Both bounds read "-0.020" and "+0.021" at 3 decimals; -0.0196 is inside the margin, -0.0204 outside.
    assert curves.rule3_text(pair(-0.017, -0.0196, -0.0134)) == "-0.017 (95 % CI [-0.0196, -0.013], sign-flip p = 1e-05, n = 30)"
    assert curves.rule3_text(pair(-0.017, -0.0204, -0.0134)) == \
        "-0.017 (95 % CI [-0.0204, -0.013], sign-flip p = 1e-05, n = 30)"
    # The upper bound +0.0206 is 0.0006 from the line: 3 decimals, as every bound farther from it.
    assert curves.rule3_text(pair(0.011, 0.003, 0.0206)) == "+0.011 (95 % CI [+0.003, +0.021], sign-flip p = 1e-05, n = 30)"
    # "partly" reads the difference against ±0.04: +0.0398 is within 0.0005 of it.
    assert curves.rule3_text(pair(0.0398, 0.03, 0.05)) == "+0.0398 (95 % CI [+0.030, +0.050], sign-flip p = 1e-05, n = 30)"
    # Away from both lines it is the comparison's own text, word for word.
    far = pair(0.011, 0.003, 0.015)
    assert curves.rule3_text(far) == far.text()
    assert curves.rule3_text(curves.Untested(0.012, 1)) == "+0.012 (n = 1: no test)"


def test_learns_slowly_rule() -> None:
    def stats(times: list[float]) -> curves.CurveStats:
        return curves.CurveStats("x", len(times), 100, 0.7, 0.7, 0.9, 10, np.zeros(2), np.zeros(2), np.array(times), math.nan)

    assert curves.learns_slowly(stats([90.0, 99.0]), stats([10.0, 20.0]))
    assert curves.learns_slowly(stats([math.inf, math.inf]), stats([10.0, 20.0]))
    assert not curves.learns_slowly(stats([20.0, 30.0]), stats([10.0, 20.0]))
    assert not curves.learns_slowly(stats([math.inf, math.inf]), stats([math.inf, math.inf]))


def test_rule_4_tests_its_peak_on_seeds_that_did_not_choose_it() -> None:
    # Flat curves with noise: the window chosen on all seeds sits on their noise peak, so the in-sample drop is
    # biased upwards (0.014 here, as computed with numpy's default_rng(3)); on seeds that did not choose it the
    # drop is about its own noise (0.008 ± 0.0065 s.e.).
    noise = 0.8 + 0.05 * np.random.default_rng(3).standard_normal((20, 200))
    s = curves.curve_stats(_episodes({"local": noise}), "local")
    in_sample = (s.peak_window - s.final).mean()
    held_out = s.held_out_window - s.held_out_final
    assert in_sample == pytest.approx(0.01406, abs=1e-4)
    assert held_out.mean() == pytest.approx(0.00791, abs=1e-4) and held_out.mean() < in_sample
    assert curves.rises_then_falls(s)[0] is False
    # With fewer than 4 seeds there is no half to hold out: both halves are all seeds.
    few = curves.curve_stats(_episodes({"local": noise[:3]}), "local")
    assert few.held_out_peak_episode == few.clear_peak_episode
    w = curves.window_size(200)
    clear = noise[:3, few.clear_peak_episode - w + 1: few.clear_peak_episode + 1].mean(axis=1)
    assert few.held_out_window == pytest.approx(clear)


def test_the_clear_peak_skips_the_windows_that_overlap_the_first_w_episodes() -> None:
    # 10 seeds x 100 episodes (W = 5) falling from 0.9 at episode 0 by 0.001 an episode: the plain peak is episode 0's
    # partial window, the clear peak the first full window after the first W episodes, episodes 5-9, ending at 9,
    # whose mean is 0.9 - 0.001 * 7 = 0.893.
    matrix = np.tile(0.9 - 0.001 * np.arange(100), (10, 1))
    assert curves.peak(matrix) == (pytest.approx(0.9), 0)
    value, episode = curves.clear_peak(matrix)
    assert episode == 9 and value == pytest.approx(0.893)
    s = curves.curve_stats(_episodes({"local": matrix}), "local")
    assert (s.clear_peak_episode, s.held_out_peak_episode) == (9, 9)
    # No rise from the start: the clear window is below the first W episodes' 0.898, so the rule fails on its
    # shape (not consistent), whatever the number of test seeds.
    assert curves.rise(s)[1].difference == pytest.approx(0.893 - 0.898)
    assert curves.rises_then_falls(s)[0] is False


def test_rule_6_is_judged_against_q_and_describes_a_rival_that_barely_learns_as_unstable() -> None:
    from analysis import seed_figures

    def stats(final: float, spread: float = 0.0) -> curves.CurveStats:
        values = final + spread * np.array([-1.0, 0.0, 1.0])
        return curves.CurveStats("x", 3, 100, 0.7, 0.7, final, 10, values, values, np.full(3, math.inf), math.nan)

    # Random level 0.7 at both sizes: QUICR's final 0.97 is a gain of 0.9; Q's 0.85 a gain of 0.5 (ratio 1.8),
    # local Q's 0.715 a gain of 0.05 (ratio 18, its gain's CI below the 0.1 under which the ratio is unstable).
    levels = {40: 0.7, 500: 0.7}
    st = {"quicr": stats(0.97), "q": stats(0.85, 0.01), "local": stats(0.715), "dl": stats(0.85)}
    gains = {n: {"stats": st, "ratios": {r: seed_figures.gain_ratio_of(st, r, levels[n]) for r in seed_figures.RIVALS}}
             for n in levels}
    assert gains[40]["ratios"]["local"][0] == pytest.approx(18.0)
    learned = {40: True, 500: True}
    # Rule 6 reads QUICR's gain minus ten times the rival's: against Q, 0.9 − 10 × 0.5 = −4.1 < 0 at both sizes.
    q_margins = {n: seed_figures.ten_fold_margin(st["quicr"].final, st["q"].final, levels[n]) for n in levels}
    assert q_margins[40][0] == pytest.approx(0.9 - 10 * 0.5)
    assert seed_figures.ten_times(q_margins, learned) is False
    q = seed_figures.ratio_text("Q", [40, 500], gains, levels)
    assert q.startswith("ratio of normalised gains QUICR/Q from 1.8 to 1.8×")
    assert q.endswith("Q's own normalised gain (0.500–0.500) has a 95 % CI above 0.1 at every size")
    # Local Q's ratio reaches 10 only through its own near-zero gain: described, flagged unstable ...
    local = seed_figures.ratio_text("local Q", [40, 500], gains, levels)
    assert local.endswith("raw ratio of final G/G* 1.36–1.36; unstable: local Q's own normalised gain (0.050–0.050) "
                          "has a 95 % CI reaching 0.1 or below at 2 of 2 sizes, so the ratio is set by how little local "
                          "Q learns")
    # ... while the difference is 0.9 − 10 × 0.05 = +0.4 > 0: consistent, and not where QUICR has not learned.
    local_margins = {n: seed_figures.ten_fold_margin(st["quicr"].final, st["local"].final, levels[n]) for n in levels}
    assert local_margins[40][0] == pytest.approx(0.4)
    assert seed_figures.ten_times(local_margins, learned) is True
    assert seed_figures.ten_times(local_margins, {40: False, 500: False}) is None
    # Monotone in the rival: one ending below random (gain −0.1) only makes the margin larger, +1.9.
    below = {40: seed_figures.ten_fold_margin(st["quicr"].final, np.full(3, 0.67), 0.7)}
    assert below[40][0] == pytest.approx(1.9) and seed_figures.ten_times(below, {40: True}) is True
    # A CI across 0 at every key decides nothing.
    assert seed_figures.ten_times({n: (0.1, (-0.2, 0.4)) for n in levels}, learned) is None
    # A ratio CI whose lower bound reaches 0 is still said to have no bound, by size (a description).
    gains[500] = {"stats": st, "ratios": {**gains[500]["ratios"], "local": (18.0, (-5.0, 30.0))}}
    local = seed_figures.ratio_text("local Q", [40, 500], gains, levels)
    assert local.endswith("and its CI reaches 0 or below at 500 drivers (no bound there)")

    # The abstract's sentence reads every rival at every size, keyed by (rival, size): local Q makes it consistent,
    # though Q and DL do not; the evidence says where, with local Q's own gain.
    every = {(r, n): seed_figures.ten_fold_margin(st["quicr"].final, st[r].final, levels[n])
             for r in seed_figures.RIVALS for n in levels}
    assert seed_figures.ten_times(every, {(r, n): True for r, n in every}) is True
    assert seed_figures.ten_times({k: v for k, v in every.items() if k[0] != "local"},
                                  {(r, n): True for r, n in every}) is False
    # A rival counts only where it has learned by rule 2 (final above the random level, 10 seeds): a small positive
    # gain (0.02) counts, a real test; one not shown above random (a CI across it) does not, nor one below it.
    ten_seeds = np.linspace(-0.001, 0.001, 10)
    assert seed_figures.rival_learned(0.706 + ten_seeds, 0.7)  # gain 0.02
    assert not seed_figures.rival_learned(0.7 + 10 * ten_seeds, 0.7)
    assert not seed_figures.rival_learned(0.69 + ten_seeds, 0.7)
    # With local Q not counted, the abstract's sentence rests on Q and DL: not consistent; none counted: no verdict.
    counted = {(r, n): r != "local" for r, n in every}
    assert seed_figures.ten_times(every, {(r, n): True for r, n in every}, counted) is False
    assert seed_figures.ten_times(local_margins, learned, {40: False, 500: False}) is None
    # Three seeds cannot pass rule 2's exact test (its floor 2/2³), so no rival has learned in these stats.
    where = seed_figures.decisive_pairs([40, 500], gains, levels)
    assert "against local Q: above 0 at 40, 500 (local Q's own normalised gain there 0.050–0.050); not counted at " \
           "40, 500 (local Q has not learned there: its final is not above the random level by rule 2" in where
    # Read on raw final G/G* instead (the sensitivity reading): 0.97 / 0.715 = 1.36, far below 10.
    assert seed_figures.raw_ten_times({40: st["quicr"].final + 1e-3 * np.arange(3)},
                                      {40: st["local"].final + 1e-3 * np.arange(3)}) is False

def _settling(algorithm: str, final: list[float], half: list[float]) -> curves.CurveStats:
    values = np.asarray(final)
    return curves.CurveStats(algorithm, values.size, 100, 0.5, 0.5, values.max(), 50, values, values,
                             np.full(values.size, math.inf), math.nan, half_final=np.asarray(half))


def test_rule_1_reads_a_rule_2_verdict_again_with_a_still_rising_learners_gain_once_more() -> None:
    # 12 seeds; "a" settled at 0.80 +- 0.01, "b" at 0.75 but it gained 0.10 in the second half (CI far above +0.02):
    # once more, b's finals would be about 0.85, above a's, so "a ends above b" is withheld.
    rng = np.random.default_rng(4)
    noise = rng.normal(0, 0.005, 12)
    a = _settling("a", list(0.80 + noise), list(0.80 + noise[::-1]))
    b = _settling("b", list(0.75 + noise), list(0.65 + noise))
    assert not curves.still_rising(a) and curves.still_rising(b)
    assert curves.second_half_gain(b).difference == pytest.approx(0.10)
    np.testing.assert_allclose(curves.extended_final(b), 0.85 + noise)
    holds, comparison, note = curves.settled_above(a, b)
    assert holds is None and comparison.difference == pytest.approx(0.05)
    assert "not settled, b still rising: at the budget the rule gives consistent, with its gain once more not consistent" in note
    # A smaller rise (b from 0.72 to 0.75) leaves b below a once more (0.78 < 0.80): the verdict stands, said so.
    b = _settling("b", list(0.75 + noise), list(0.72 + noise))
    holds, _, note = curves.settled_above(a, b)
    assert holds is True and note == "; rule 1 (budget): b still rising, the verdict stands with its gain once more"
    # Neither rising: rule 2 alone, no note.
    assert curves.settled_above(a, _settling("b", list(0.75 + noise), list(0.75 + noise)))[2] == ""


def test_the_budget_line_marks_the_still_rising_learners() -> None:
    flat = [0.5, 0.52, 0.49, 0.51]
    line = curves.budget_line({"q": _settling("q", [0.7, 0.72, 0.71, 0.73], [0.5, 0.5, 0.52, 0.5]),
                               "quicr": _settling("quicr", flat, flat)})
    assert line.startswith("**Rule 1's budget test**")
    assert "q +0.210" in line and line.count("**still rising**") == 1 and "quicr +0.000" in line


def test_the_final_at_half_the_budget_is_the_10_percent_of_episodes_that_ends_there() -> None:
    # Episode e scores e: with 100 episodes the window is episodes 40..49 (mean 44.5), the final 90..99 (94.5),
    # the windows the grid world's budget test reads too.
    matrix = np.arange(100, dtype=float)[None, :].repeat(2, axis=0)
    assert curves.half_final_per_seed(matrix) == pytest.approx([44.5, 44.5])
    assert curves.rising(np.array([0.9, 0.91, 0.92]), np.array([0.8, 0.8, 0.81]))
    assert not curves.rising(np.array([0.9, 0.91, 0.92]), np.array([0.89, 0.9, 0.91]))
    np.testing.assert_allclose(curves.extended(np.array([0.9, 0.91, 0.92]), np.array([0.8, 0.8, 0.81])),
                               [1.0, 1.02, 1.03])


def test_rule_3_is_consistent_inside_the_margin_no_verdict_without_a_significant_difference_partly_within_twice() -> None:
    rng = np.random.default_rng(5)
    base = rng.uniform(0.7, 0.9, size=12)
    assert curves.nearly_identical(base + 0.001, base)[:2] == (True, False)
    wide = base + np.array([0.06, -0.05, 0.04, -0.06, 0.05, -0.04, 0.06, -0.05, 0.05, -0.06, 0.04, -0.04])
    outcome, partly, c = curves.nearly_identical(wide, base)
    assert outcome is None and not partly and curves.word(outcome) == "**no verdict**"
    assert curves.rule3_outcome(c) == "CI leaves ±0.02 with no significant difference: not shown either way"
    assert curves.nearly_identical(base + 0.03 + 0.002 * rng.normal(size=12), base)[:2] == (False, True)
    outcome, partly, c = curves.nearly_identical(base + 0.06, base)
    assert (outcome, partly) == (False, False) and curves.rule3_outcome(c).endswith("beyond ±0.04")


def test_a_learner_has_learned_when_its_final_clears_the_random_level() -> None:
    noise = np.array([0.0, 0.01, -0.01, 0.005, -0.005, 0.002, -0.002, 0.004, -0.004, 0.001])
    final = 0.9 + noise
    quick = curves.learned("QUICR", final, 0.7)
    # Every seed above: the exact test's floor, 2/2^10 = 0.002.
    assert quick.ok and quick.text().startswith("QUICR learned? final − the exact random level 0.700: +0.200 [")
    assert quick.text().endswith("], p = 0.002, n = 10 (learned)")
    # Without an exact level, each seed's episode 0 stands for it; a final straddling it cannot decide.
    flat = curves.learned("QUICR", final, final - noise)  # differences of both signs, mean +0.0001
    assert not flat.ok and flat.decided is None and flat.text().endswith("(cannot decide)")
    assert "its episode 0 (random)" in flat.text()
    assert curves.favoured(True, flat) is None and curves.favoured(None, quick) is None
    assert curves.favoured(False, flat) is False and curves.favoured(False, flat, contradicted=False) is None
    assert curves.degenerate_note(True, flat).startswith("**degenerate**: the learned test of QUICR cannot decide")
    # Not consistent only because the comparison is significantly against the sentence: the row says so.
    assert curves.degenerate_note(False, flat, contradicted=True).startswith(
        "**against the sentence**: the learned test of QUICR cannot decide, but the comparison is significantly")
    assert curves.degenerate_note(False, quick, contradicted=True) == ""
    # Significantly below its random level: the data contradict that it learned.
    fell = curves.learned("QUICR", final, 0.95)
    assert fell.below and fell.decided is False and curves.favoured(True, fell) is False
    assert fell.text().endswith("(not learned: below)") and curves.degenerate_note(True, fell) == ""


def test_rule_1_settles_any_verdict_and_withholds_it_only_where_the_extension_changes_it() -> None:
    noise = np.array([0.0, 0.01, -0.01, 0.005, -0.005, 0.002, -0.002, 0.004, -0.004, 0.001])
    finals = {("q", 40): 0.80 + noise, ("quicr", 40): 0.85 + noise}
    halves = {("q", 40): 0.70 + noise, ("quicr", 40): 0.85 + noise}

    def judge(f):
        return curves.above(f[("quicr", 40)], f[("q", 40)])[0]

    outcome, note = curves.settle(judge, finals, halves)
    # Q, still rising by +0.10, would end at 0.90 with its gain once more: QUICR no longer above it.
    assert outcome is None and note == ("rule 1 (budget): not settled, q at 40 still rising: at the budget the rule "
                                        "gives consistent, with its gain once more not consistent")
    assert curves.settle(judge, finals, {})[0] is True
    assert curves.settle(lambda f: (False, True), finals, halves)[1].endswith("the verdict stands with its gain once more")


def test_rule_1_both_ways_reads_a_falling_learner_again_too() -> None:
    # Local Q falling by 0.03 over the second half (0.75 → 0.72); QUICR settled at 0.97. A claim on local Q's level
    # (at least 0.71) holds at the budget, but with the fall once more local ends at 0.69: both ways, it is withheld.
    noise = np.array([0.0, 0.001, -0.001, 0.0005, -0.0005, 0.0002, -0.0002, 0.0004, -0.0004, 0.0001])
    finals = {("quicr", 40): 0.97 + noise, ("local", 40): 0.72 + noise}
    halves = {("quicr", 40): 0.97 + noise, ("local", 40): 0.75 + noise}
    assert curves.falling(finals[("local", 40)], halves[("local", 40)])
    assert not curves.rising(finals[("local", 40)], halves[("local", 40)])

    def judge(f):  # a level claim, as rule 13's: local Q's final at least 0.71
        return bool(f[("local", 40)].mean() >= 0.71)

    assert judge(finals) is True
    # One way (rule 1 as the comparisons read it), a fall does not move a verdict; both ways, it withholds this one.
    assert curves.settle(judge, finals, halves) == (True, "")
    outcome, note = curves.settle(judge, finals, halves, both_ways=True)
    assert outcome is None and note == ("rule 1 (budget): not settled, local at 40 still falling: at the budget the "
                                        "rule gives consistent, with its second-half change once more not consistent")
