"""The report's grid-world section: its statistics and how it is put into an existing report."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.curves import MIN_SEEDS, NO_VERDICT
from analysis.gridworld import (
    DISCOUNTED, DISCOUNTED_SCALING, DISCOUNTS, SCALING_DISCOUNTS, above, keeps_side, above_text, better_outcome, decide, discount_reading, discount_runs, discount_table,
    paired, FIGURE_BUDGET, GRID_NOTE, HEADING, LITERAL, LONG, LONG_ALGORITHMS, LONG_FACTOR, SECTION_RULES, SQUARE,
    START_EPISODES, START_LINE, BudgetTest, Settling, _above_level, ablation_fails, at_most_barely, ablation_reading, ablation_table, barely_above, better, every_size, fig_claims, first_episodes, grid_studies, insert_section, keeps_text,
    keeps_verdict, learned, long_finals, long_run_finals, return_share, rule1_budget, long_run_settling, per_seed, poor, random_level, ratio_ci, rises, rising_names, scaling_claims,
    settling, gain_gap, shared_first_observations, simulated_random_level, small_at, start_level, t975, under_training,
    value_underfoot, walker_first_hits, walker_visits, welch_ci,
)
from quicr_traffic import scenario as sio
from quicr_traffic.gridworld import GridProblem

REPORT = "# Title\n\n## 1. Alignment\n\ntext\n\n## 3. Seed Fig. 8: abstract\n\nend\n"


def test_section_is_inserted_before_the_traffic_figures_then_replaced_in_place() -> None:
    first = insert_section(REPORT, f"{HEADING}\n\nold numbers\n")
    assert first.index("## 1. Alignment") < first.index(HEADING) < first.index("## 3. Seed Fig. 8")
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


def test_random_level_with_eq_11_read_literally_by_hand() -> None:
    p = GridProblem(2, 2, 1, (0.0, 0.5, 1.0, 0.25), token_pay="per_agent")
    # Two walkers, one step, every token new: each agent is paid the token under it, 2 × (0.25 · 0.5 + 0.25 · 1.0 +
    # 0.5 · 0.25) = 1.0. Bound: two agents times the one-agent bound, the best square at step 1 (1.0).
    assert p.upper_bound() == pytest.approx(2.0)
    assert random_level(p) == pytest.approx(1.0 / 2.0)
    # Two steps on 2 × 2: first hits at step 1 are h(2, 1); at step 2, square 0 (1/8) and the others' second chances.
    first = walker_first_hits(2, 2)
    assert first.sum(axis=0) == pytest.approx(walker_visits(2, 2))
    assert first[0] == pytest.approx([0.0, 0.25, 0.25, 0.5]) and first[1] == pytest.approx([0.125, 0.125, 0.125, 0.125])


@pytest.mark.parametrize("token_pay", ["once", "per_agent"])
def test_random_level_agrees_with_simulated_random_agents(token_pay: str) -> None:
    p = GridProblem.build("edge", 5, 3, 4, token_pay=token_pay)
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


def test_better_is_the_scopes_rule_two_three_ways_and_needs_a_learned_learner() -> None:
    noise = np.linspace(-0.001, 0.001, 10)
    # Fig. 3 early as measured: QUICR − local +0.009 [+0.004, +0.015], p = 0.0023: above 0 by rule 2, so better,
    # as "A ends above B" is in every section; the row says its CI does not clear rule 3's +0.02 (a description).
    assert above((0.009, 0.004, 0.015, 0.0023, 30)) and above((0.03, 0.021, 0.04, 0.002, 10))
    assert not above((0.03, 0.021, 0.04, 0.06, 10))  # p = 0.06 fails rule 2
    assert not above((0.01, -0.001, 0.02, 0.01, 10))  # a CI reaching 0 fails it
    assert above_text((0.009, 0.004, 0.015, 0.0023, 30)) == "above 0 by rule 2, its CI not clear of +0.02"
    assert above_text((0.03, 0.021, 0.04, 0.002, 10)) == "above 0 by rule 2, its CI above +0.02 too"
    # Three outcomes, as the Scope's rule 2: above 0 holds, below 0 by the same test contradicts, else undecided.
    assert better_outcome((0.03, 0.021, 0.04, 0.002, 10)) is True
    assert better_outcome((-0.03, -0.04, -0.021, 0.002, 10)) is False
    assert better_outcome((0.03, 0.021, 0.04, 0.06, 10)) is None  # CI above 0, p = 0.06: not shown either way
    assert better_outcome((-0.03, -0.04, -0.021, 0.06, 10)) is None
    assert better_outcome((0.003, -0.001, 0.007, 0.16, 30)) is None  # Fig. 6 at γ = 0.9, early DL − QUICR
    assert above_text((0.03, 0.021, 0.04, 0.06, 10)) == "not shown above or below 0 by rule 2: undecided"
    assert above_text((-0.03, -0.04, -0.021, 0.002, 10)) == "below 0 by rule 2: contradicted, not shown above 0"
    # Final 0.5 over start 0.3 and random 0.26 (by +0.2 and +0.24 on every seed): learned.
    ok, text = learned("QUICR", 0.5 + noise, 0.3 + noise, 0.26)
    assert ok and "QUICR − random agents = +0.240 [+0.240, +0.240]" in text and "QUICR final − its start = +0.200" in text
    # The referee's case: QUICR falls from its start 0.272 to 0.250, below random agents' 0.263: not learned.
    assert not learned("QUICR", 0.25 + noise, 0.272 + noise, 0.263)[0]
    assert not learned("QUICR", 0.30 + noise, 0.32 + noise, 0.263)[0]  # above random, below its own start
    diffs = {"local": (0.05, 0.045, 0.055, 0.002, 10), "Q": (0.009, 0.004, 0.015, 0.002, 10),
             "DL": (0.004, -0.001, 0.009, 0.2, 10)}
    beaten, text = better("QUICR", diffs, 0.5 + noise, 0.3 + noise, 0.26, window="early ")
    assert beaten == {"local": True, "Q": True, "DL": None}
    assert text.startswith("early QUICR − local = +0.050 [+0.045, +0.055] (p = 0.002, n = 10) "
                           "(above 0 by rule 2, its CI above +0.02 too); early QUICR − Q = +0.009")
    assert ("early QUICR − DL = +0.004 [-0.001, +0.009] (p = 0.2, n = 10) (not shown above or below 0 by rule 2: "
            "undecided)") in text
    assert text.endswith("(learned)")
    # A rival significantly above: contradicted, learned or not.
    assert better("QUICR", {"local": (-0.05, -0.055, -0.045, 0.002, 10)}, 0.5 + noise, 0.3 + noise, 0.26)[0] == {
        "local": False}
    # Not learned (the data say so): better than no one, however large the difference; gate=False leaves the
    # differences' outcomes alone, for favour() to read the learned test.
    assert better("QUICR", diffs, 0.25 + noise, 0.272 + noise, 0.263)[0] == {"local": False, "Q": False, "DL": False}
    assert better("QUICR", diffs, 0.25 + noise, 0.272 + noise, 0.263, gate=False)[0] == {
        "local": True, "Q": True, "DL": None}
    # A CI on +0.02 (Fig. 6 under eq. 11 read literally, early DL − QUICR) is above 0, so better; its bound still
    # prints with a fourth decimal, so that its side of +0.02 shows.
    outcome, text = better("DL", {"QUICR": (0.023, 0.0199, 0.027, 1e-5, 30)}, 0.5 + noise, 0.3 + noise, 0.26,
                           window="early ")
    assert outcome == {"QUICR": True}
    assert "early DL − QUICR = +0.023 [+0.0199, +0.027] (p = 1e-05, n = 30) (above 0 by rule 2, its CI not clear of " \
           "+0.02)" in text


def test_an_undecided_test_gives_its_bound_or_withholds_the_verdict() -> None:
    from analysis.gridworld import every, flat_outcome, verdict

    assert flat_outcome((0.0, -0.01, 0.01)) is True and flat_outcome((0.03, 0.02, 0.04)) is False
    assert flat_outcome((0.018, 0.013, 0.022)) is None  # Fig. 3's DL gain: straddles +0.02
    assert every(True, True) is True and every(True, None) is None and every(None, False) is False
    # One test: undecided leaves both words open.
    word, note = decide(lambda o: verdict(o["early DL − QUICR"]), {"early DL − QUICR": None})
    assert word == "**no verdict**"
    assert note == "not decided: early DL − QUICR (a CI on its line) leaves consistent or not consistent open, so no verdict"
    # Two neighbouring words open are no verdict too, as the Scope's no verdict reads a CI on its line: consistent
    # or partly consistent (Fig. 3's DL row), and partly or not consistent.
    both = lambda o: verdict(o["a"] and o["b"], partly=o["a"] or o["b"])  # noqa: E731
    assert decide(both, {"a": True, "b": None}) == (
        "**no verdict**", "not decided: b (a CI on its line) leaves consistent or partly consistent open, so no verdict")
    assert decide(both, {"a": False, "b": None}) == (
        "**no verdict**", "not decided: b (a CI on its line) leaves partly consistent or not consistent open, so no "
        "verdict")
    # All three words open: no bound a word can print, no verdict.
    three = lambda o: verdict(o["a"] and o["b"], partly=o["a"] != o["b"])  # noqa: E731
    assert decide(three, {"a": None, "b": None})[0] == "**no verdict**"
    assert decide(lambda o: verdict(o["a"] and o["b"], partly=o["a"]), {"a": True, "b": False}) == (
        "**partly consistent**", "")
    assert decide(lambda o: verdict(o["a"] and o["b"], partly=o["a"]), {"a": False, "b": None}) == (
        "**not consistent**", "")


def test_settling_is_the_final_minus_the_final_at_half_the_budget() -> None:
    seeds = np.arange(10)[:, None] * 0.01
    # 40 episodes rising by 0.001 each: the last 10 % (36-39) average 0.0375 above the start, the 10 % ending at half
    # the budget (16-19) 0.0175: a gain of +0.02 on every seed, not above the margin (its CI is [0.02, 0.02]).
    slow = seeds + np.arange(40) / 1000
    fast = seeds + np.arange(40) / 100  # ten times as steep: +0.2
    frame = episodes_frame({"q": slow, "quicr": fast})
    s = settling(frame, "quicr")
    assert s.final == pytest.approx(seeds[:, 0] + 0.375) and s.half == pytest.approx(seeds[:, 0] + 0.175)
    assert s.gain[0] == pytest.approx(0.2) and s.rising
    # Still rising: the finals a verdict is re-read on add the same gain once more.
    assert s.extended == pytest.approx(seeds[:, 0] + 0.575)
    slow_s = settling(frame, "q")
    assert slow_s.gain[0] == pytest.approx(0.02) and not slow_s.rising
    assert np.array_equal(slow_s.extended, slow_s.final)
    assert rises((0.03, 0.021, 0.04, 0.002, 10)) and not rises((0.03, 0.019, 0.04, 0.002, 10))
    with pytest.raises(ValueError, match="per-seed"):
        Settling(np.zeros(3), np.zeros(4))
    # Rule 11's second test: DL's gain minus QUICR's, seed by seed. Gains 0.03 + 0.001 k against 0.02 on every seed:
    # a difference of +0.0145 on average, every seed above 0.
    k = np.arange(10)
    gap = gain_gap(Settling(0.5 + 0.03 + 0.001 * k, np.full(10, 0.5)), Settling(np.full(10, 0.72), np.full(10, 0.70)))
    assert gap[0] == pytest.approx(0.0145) and gap[1] > 0 and gap[3] == pytest.approx(2 / 2**10) and gap[4] == 10


def test_rule1_budget_withholds_only_where_the_extended_re_read_changes_the_verdict() -> None:
    ten = np.linspace(-0.001, 0.001, 10)
    # QUICR at 400 still rising by +0.10 (final 0.60, at half the budget 0.50: extended 0.70); local settled.
    rising_s = Settling(0.60 + ten, 0.50 + ten)
    settled = {("quicr", 400): rising_s, ("local", 400): Settling(0.65 + ten, 0.64 + ten)}
    assert rising_s.rising and rising_s.extended == pytest.approx(0.70 + ten)
    both = frozenset({("quicr", 400), ("local", 400)})
    claims = [("A — s", "x", "**not consistent**", both), ("B — s", "y", "**consistent**", both),
              ("C — s", "z", NO_VERDICT, both), ("D — s", "w", "**consistent**", frozenset({("local", 400)})),
              ("E (rule: better, on the first 5 % of episodes) — s", "v", "**not consistent**", both)]
    # A: QUICR (0.60) below local (0.65) at the budget, above it (0.70) when re-read: the re-read changes it.
    # B: consistent either way. E: the same re-read would change it, but E is read on the first episodes.
    extended = [("A — s", "x'", "**consistent**", both), ("B — s", "y'", "**consistent**", both),
                ("C — s", "z'", "**consistent**", both), ("D — s", "w'", "**consistent**", claims[3][3]),
                (claims[4][0], "v'", "**consistent**", both)]
    out = rule1_budget(claims, extended, settled)
    re_read = ("re-read with each still-rising learner's finals raised by its second-half gain once more (another half "
               "budget at the last half's pace, the Scope's rule 1)")
    assert out[0] == ("A — s", ("**unconverged**: rule 1 (budget): still rising at the figure's budget: quicr at 400, "
                      "and no long run covers it (quicr at 400 has no long run); at the budget the rule gives "
                      f"not consistent, {re_read} it gives consistent: the extended re-read changes it, so no verdict; "
                      "x"), NO_VERDICT)
    # The re-read agrees: the row keeps its word, and says why.
    assert out[1] == ("B — s", ("y; rule 1 (budget): still rising at the figure's budget: quicr at 400, and no long run "
                      f"covers it (quicr at 400 has no long run); {re_read}, the verdict is the same, so it "
                      "stands"), "**consistent**")
    # C: a no verdict already, and no long run covers its rising learner: it stands, and says so; D reads none.
    assert out[2] == ("C — s", "z; rule 1 (budget): still rising at the figure's budget: quicr at 400, and no long "
                      "run covers it all; a no verdict at the budget stands", NO_VERDICT)
    assert out[3] == claims[3][:3]
    # A row on the first episodes keeps its word with a learner still rising: more budget does not move that window.
    assert out[4] == (claims[4][0], "v; rule 1 (budget): a row on the first episodes, which more budget does not move, "
                      "so not re-read (still rising at the figure's budget: quicr at 400)", "**not consistent**")
    assert rising_names(settled) == "quicr at 400"
    with pytest.raises(ValueError, match="not the same rows"):
        rule1_budget(claims, extended[::-1], settled)


def test_the_early_rows_are_the_ones_exempt_from_the_budget_test() -> None:
    from analysis.gridworld import early_window

    claims = [c[0] for c in fig_claims("Edge", finals(q=0.2, local=0.3, quicr=0.4, dl=0.4), finals(q=0.3, local=0.7,
                                       quicr=0.8, dl=0.7), finals(q=0.2, local=0.2, quicr=0.2, dl=0.2), None,
                                       (0.001, -0.001, 0.003, 0.5, 10), 0.263, gain_gap=EVEN)]
    assert [c.split(" (rule")[0] for c in claims if early_window(c)] == ["QUICR learns quickly",
                                                                         "DL learns faster than QUICR at first"]


def test_rule1_budget_lets_settled_long_runs_decide_and_no_other() -> None:
    ten = np.linspace(-0.001, 0.001, 10)
    rising_s, flat_s = Settling(0.60 + ten, 0.50 + ten), Settling(0.50 + ten, 0.50 + ten)
    settled = {("quicr", 40): flat_s, ("quicr", 400): rising_s, ("q", 100): rising_s}
    q4, qq = frozenset({("quicr", 400)}), frozenset({("q", 100)})
    rows = [("A — s", "a", "**consistent**", q4), ("D — s", "d", "**partly consistent**", qq)]
    extended = [(*rows[0][:2], "**not consistent**", q4), (*rows[1][:2], "**consistent**", qq)]
    longer = [("A — s", "a-long", "**not consistent**", q4), ("D — s", "d-long", "**consistent**", qq)]
    # Long runs that have settled decide, whatever the budget gave: their reading opens the evidence.
    out = rule1_budget(rows, extended, settled, longer, {("quicr", 400): flat_s})
    assert out[0] == ("A — s", ("a-long; rule 1 (budget): still rising at the figure's budget: quicr at 400; the long "
                      "runs show it settled (not still rising at their own end), so they decide, as read above on the "
                      "long finals (at the budget the rule would give consistent); at the figure's budget: a"),
                      "**not consistent**")
    # A pair with no long run: the Scope's re-read decides (partly → consistent: it changes, so no verdict),
    # whatever the long runs of other pairs give.
    assert out[1][2] == NO_VERDICT and "(q at 100 has no long run)" in out[1][1]
    assert out[1][1].startswith("**unconverged**") and "it gives consistent: the extended re-read changes it" in out[1][1]
    # Long runs that cover the pair but are still rising at their own end: the row is read on the long finals, and
    # again on the long finals extended by the long runs' own gain once more; the re-read at the budget (here
    # not consistent) no longer decides.
    with pytest.raises(ValueError, match="no long_extended rows"):
        rule1_budget(rows, extended, settled, longer, {("quicr", 400): rising_s})
    # The two long readings agree (not consistent both): the long finals' word stands, though the budget gave
    # consistent and its own re-read not consistent.
    long_agree = [("A — s", "a-long'", "**not consistent**", q4), ("D — s", "d-long'", "**consistent**", qq)]
    out = rule1_budget(rows, extended, settled, longer, {("quicr", 400): rising_s}, long_agree)
    assert out[0] == ("A — s", ("a-long; rule 1 (budget): still rising at the figure's budget: quicr at 400; the long "
                      "runs cover it and are still rising at their own end: quicr at 400; on the long finals the rule "
                      "gives not consistent, re-read on the long finals with each learner still rising there raised "
                      "by its own second-half gain in the long runs once more (the Scope's re-read on the furthest "
                      "data) the same, so the long finals' verdict stands (at the budget the rule would give "
                      "consistent); at the figure's budget: a"), "**not consistent**")
    # They differ (not consistent on the long finals, partly consistent extended): no verdict, both words, the mark.
    long_differ = [("A — s", "a-long'", "**partly consistent**", q4), long_agree[1]]
    # (The budget's own re-read here agrees with the budget, consistent: it does not rescue the row.)
    budget_agrees = [rows[0][:2] + ("**consistent**", q4), extended[1]]
    out = rule1_budget(rows, budget_agrees, settled, longer, {("quicr", 400): rising_s}, long_differ)
    assert out[0][2] == NO_VERDICT and out[0][1].startswith(
        "**unconverged**: rule 1 (budget): still rising at the figure's budget: quicr at 400; the long runs cover it "
        "and are still rising at their own end: quicr at 400; on the long finals the rule gives not consistent, ")
    assert "it gives partly consistent: the re-read changes it, so no verdict" in out[0][1]
    assert "on the long finals: a-long; at the figure's budget: a" in out[0][1]
    # A row whose still-rising pair has no long run keeps the budget's re-read whatever the long runs of others.
    assert out[1][2] == NO_VERDICT and "(q at 100 has no long run)" in out[1][1]
    # A no verdict at the budget (a test on its line there) is read on settled long runs too: more data decide it
    # (the fifteenth referee's M1: Fig. 3's DL row); without long runs it stays no verdict.
    undecided = [("N — s", "n", NO_VERDICT, q4)]
    out = rule1_budget(undecided, [("N — s", "n'", "**consistent**", q4)], settled,
                       [("N — s", "n-long", "**consistent**", q4)], {("quicr", 400): flat_s})
    assert out[0][2] == "**consistent**" and out[0][1].startswith("n-long; rule 1 (budget): still rising at the "
                                                                 "figure's budget: quicr at 400; the long runs show")
    assert "(at the budget the rule would give no verdict)" in out[0][1]
    assert rule1_budget(undecided, [("N — s", "n'", "**consistent**", q4)], settled)[0][2] == NO_VERDICT


#: Rule 11's second test as most rows here leave it: DL's second-half gain minus QUICR's, not above 0.
EVEN = (-0.0005, -0.002, 0.001, 0.6, 10)


def finals(**means: float) -> dict[str, np.ndarray]:
    noise = np.linspace(-0.001, 0.001, 10)
    return {a: m + noise for a, m in means.items()}


def test_poor_means_below_the_others_and_at_most_barely_above_random() -> None:
    # Fig. 3 as measured: local 0.779 is runner-up above DL 0.751, below QUICR 0.853, and 0.516 above random
    # agents (0.263): below the best only, which every learner but the best is, and not poor against random: neither
    # part holds in full, not consistent (the referee's minor 3; it was partly).
    text, word = poor(finals(q=0.281, local=0.779, quicr=0.853, dl=0.751), "local", "q", 0.263)
    assert word == "**not consistent**" and "quicr − local = +0.074" in text and "dl − local = -0.028" in text
    assert "local − random agents = +0.516 [+0.516, +0.516] (not below +0.1: not poor against random)" in text
    # Fig. 6: local below QUICR and DL, but 0.385 above random agents: partly, no longer consistent.
    assert poor(finals(q=0.429, local=0.731, quicr=0.915, dl=0.854), "local", "q", 0.346)[1] == "**partly consistent**"
    # Below the others and within 0.1 of random agents: consistent; below random counts as poor.
    assert poor(finals(q=0.429, local=0.40, quicr=0.915, dl=0.854), "local", "q", 0.346)[1] == "**consistent**"
    assert poor(finals(q=0.429, local=0.20, quicr=0.915, dl=0.854), "local", "q", 0.346)[1] == "**consistent**"
    # Above the others, but within 0.1 of random agents (everyone is poor): partly.
    assert poor(finals(q=0.3, local=0.36, quicr=0.33, dl=0.32), "local", "q", 0.3)[1] == "**partly consistent**"
    assert poor(finals(q=0.3, local=0.9, quicr=0.85, dl=0.8), "local", "q", 0.26)[1] == "**not consistent**"
    # Eq. 11 read literally, Edge: QUICR's reward is local Q's (a tie), DL +0.007 ahead (above 0 by rule 2), and
    # local +0.232 above random agents: the tie leaves "below quicr" undecided, so part (a) holds in part or not at
    # all, (b) fails: partly or not consistent open, no verdict.
    assert poor(finals(q=0.29, local=0.495, quicr=0.495, dl=0.502), "local", "q", 0.263)[1] == "**no verdict**"
    # Q is judged against QUICR and DL, not against local: +0.018 above random agents, poor.
    text, word = poor(finals(q=0.281, local=0.779, quicr=0.853, dl=0.751), "q", "local", 0.263)
    assert word == "**consistent**" and "(below +0.1: poor against random)" in text and "p =" not in text.split(";")[-1]


def test_dl_rows_are_split_and_computed() -> None:
    final = finals(q=0.28, local=0.78, quicr=0.85, dl=0.75)
    early = finals(q=0.26, local=0.544, quicr=0.553, dl=0.535)  # DL − QUICR = −0.018, as measured on Fig. 3
    first = finals(q=0.26, local=0.30, quicr=0.29, dl=0.28)
    underfoot = finals(local=0.36, quicr=0.32)
    flat = (0.001, -0.001, 0.003, 0.5, 10)
    claims = {c[0]: c for c in fig_claims("Edge", early, final, first, underfoot, flat, 0.263, gain_gap=EVEN)}
    faster_at_first = next(k for k in claims if k.startswith("DL learns faster than QUICR at first"))
    assert claims[faster_at_first][2] == "**not consistent**"
    assert "early DL − QUICR = -0.018" in claims[faster_at_first][1] \
        and "(below 0 by rule 2: contradicted, not shown above 0)" in claims[faster_at_first][1]
    # The referee's Fig. 6 at γ = 0.9: early DL − QUICR not told apart from 0 (a CI straddling it) is undecided,
    # taken both ways: consistent or not consistent, so no verdict, not "not consistent".
    tied = finals(q=0.26, local=0.544, quicr=0.553, dl=0.553)
    undecided = {c[0]: c for c in fig_claims("Edge", tied, final, first, underfoot, flat, 0.263, gain_gap=EVEN)}[faster_at_first]
    assert undecided[2] == NO_VERDICT and "(not shown above or below 0 by rule 2: undecided)" in undecided[1]
    assert undecided[1].endswith("early DL − QUICR (a CI on its line) leaves consistent or not consistent open, so no "
                                 "verdict")
    # The first episodes' difference is a description: printed without its p, so Holm's family does not read it.
    described = claims[faster_at_first][1].split("first 20 episodes (a description): ")[1].split(" (highest there")[0]
    assert described.startswith("DL − QUICR = ") and "p =" not in described
    # The early window's sensitivity: each other window's word is printed, the verdict stays the 5 % window's.
    ahead = finals(q=0.26, local=0.544, quicr=0.553, dl=0.60)
    moved = {c[0]: c for c in fig_claims("Edge", early, final, first, underfoot, flat, 0.263, gain_gap=EVEN,
                                         early_windows={0.025: ahead, 0.1: tied})}
    assert moved[faster_at_first][2] == "**not consistent**"
    assert moved[faster_at_first][1].endswith(
        "; the window moved (a sensitivity of the early window, the first 5 % of episodes, which decides): on the "
        "first 2.5 % consistent, on the first 10 % no verdict")
    quickly = next(k for k in moved if k.startswith("QUICR learns quickly"))
    assert moved[quickly][2] == claims[quickly][2] and "the window moved" in moved[quickly][1]
    assert "the window moved" not in claims[quickly][1]
    stagnates = next(k for k in claims if k.startswith("DL stagnates below QUICR"))
    # Every claim names the state its learners see, so the verdict table at the top carries it; a row that reads
    # QUICR also names its counterfactual, the current step only: this package's variant, not the seed's definition.
    assert all(k.split("; QUICR's counterfactual")[0].endswith("— state: step and square") for k in claims)
    assert all(k.endswith("(this package's variant, not the seed's definition)") == ("quicr" in claims[k][3])
               for k in claims)
    assert stagnates == ("DL stagnates below QUICR (rule: 11) — state: step and square; QUICR's counterfactual: the "
                         "agent removed at the current step only (this package's variant, not the seed's "
                         "definition)")
    assert claims[faster_at_first][3] == {"dl", "quicr"} and claims[next(k for k in claims if k.startswith(
        "Q eventually"))][3] == {"q", "local"}
    # The same claims for the seed's state, without visit runs: no "because" row, every row names that state.
    square = fig_claims("Edge", early, final, first, None, flat, 0.263, gain_gap=EVEN, state="state: the square alone")
    assert not any("because" in c[0] for c in square)
    assert all("— state: the square alone" in c[0] for c in square)
    assert claims[stagnates][2] == "**consistent**"
    # A significant rise inside ±0.02 is still flat (Fig. 3: +0.002 [+0.000, +0.004], p = 0.047); one leaving it is not.
    small = (0.002, 0.0002, 0.0044, 0.047, 30)
    assert {c[0]: c for c in fig_claims("Edge", early, final, first, underfoot, small, 0.263, gain_gap=EVEN)}[stagnates][2] \
        == "**consistent**"
    rising = (0.03, 0.025, 0.035, 0.002, 10)
    claims = {c[0]: c for c in fig_claims("Edge", early, final, first, underfoot, rising, 0.263, gain_gap=EVEN)}
    assert claims[stagnates][2] == "**partly consistent**"
    # Fig. 3 as measured: DL's gain +0.018 [+0.013, +0.022] straddles +0.02, so flatness is undecided, and it
    # leaves consistent and partly consistent open: no verdict, the row says why.
    on_line = {c[0]: c for c in fig_claims("Edge", early, final, first, underfoot, (0.018, 0.013, 0.022, 1e-5, 30),
                                           0.263, gain_gap=EVEN)}[stagnates]
    assert on_line[2] == "**no verdict**" and "final − half = +0.018 [+0.013, +0.022] (straddles +0.02)" in on_line[1]
    assert on_line[1].endswith("not decided: DL's second-half gain inside ±0.02 (a CI on its line) leaves consistent "
                               "or partly consistent open, so no verdict")
    # Flat and below QUICR, but at the level of random agents: no learned solution to stagnate at, partly.
    # The referee's Fig. 3: DL's long-run gain +0.015 [+0.012, +0.018] lies inside ±0.02 but exceeds QUICR's, by
    # +0.003 [+0.001, +0.005] with p = 1e-05: DL still gains on QUICR, so not flat beside it; partly consistent.
    gaining = {c[0]: c for c in fig_claims("Edge", early, final, first, underfoot, (0.015, 0.012, 0.018, 1e-5, 30),
                                           0.263, gain_gap=(0.003, 0.001, 0.005, 1e-5, 30))}[stagnates]
    assert gaining[2] == "**partly consistent**"
    assert ("DL's gain against QUICR's over the same half: DL gain − QUICR gain = +0.003 [+0.001, +0.005] (p = 1e-05, "
            "n = 30) (above 0 by rule 2: DL still gains on QUICR, so not shown flat)") in gaining[1]
    # Not shown above 0, whichever its sign, meets the test: the same gain beside an even one is flat.
    even = {c[0]: c for c in fig_claims("Edge", early, final, first, underfoot, (0.015, 0.012, 0.018, 1e-5, 30),
                                        0.263, gain_gap=(0.001, -0.001, 0.003, 0.3, 30))}[stagnates]
    assert even[2] == "**consistent**" and "(not shown above 0 by rule 2: DL's gain does not exceed QUICR's)" in even[1]
    random_dl = {c[0]: c for c in fig_claims("Edge", early, finals(q=0.28, local=0.78, quicr=0.85, dl=0.263), first,
                                             underfoot, flat, 0.263, gain_gap=EVEN)}[stagnates]
    assert random_dl[2] == "**partly consistent**" and "DL − random agents = +0.000" in random_dl[1]
    # Rule 11's flatness reads rule 1's second-half gain, the statistic of the budget table above the claims.
    assert "DL's final − its final at half the budget (rule 1's gain): final − half = +0.001 [-0.001, +0.003]" \
        in random_dl[1]
    faster = finals(q=0.26, local=0.544, quicr=0.553, dl=0.6)
    claims = {c[0]: c for c in fig_claims("Edge", faster, final, first, underfoot, flat, 0.263, gain_gap=EVEN)}
    assert claims[faster_at_first][2] == "**consistent**"
    # The state ablation's finals are quoted where it ran the figure's problem, and never change a verdict.
    alone = {"q": 0.17, "local": 0.176, "quicr": 0.25, "dl": 0.312}
    quoted = {c[0]: c for c in fig_claims("Edge", faster, final, first, underfoot, flat, 0.263, gain_gap=EVEN, alone=alone,
                                          alone_label="square alone (8.1)")}
    assert "square alone (8.1): quicr 0.250, dl 0.312" in quoted[stagnates][1]
    assert [c[2] for c in quoted.values()] == [c[2] for c in claims.values()]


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
    assert "3 of 4 learners end at or below the level of uniformly random agents, 0.260: q 0.170" in text
    assert "dl ends at 0.310 against random agents' 0.260, above it by rule 2 (with the step 0.700)" in text
    assert "descriptive" not in text and "state (step, square)" in text
    runs[("dl", False)] = 0.2 * ones + noise
    assert "every learner ends at or below" in ablation_reading(runs, 0.26, 10, 100, enough=True)
    # A mean above the level that rule 2 cannot tell from it (two seeds) is said so, not counted as at or below.
    pair = np.array([[-0.001], [0.001]])
    two = {k: v[:2] - noise[:2] + pair for k, v in runs.items()}
    two[("dl", False)] = 0.31 * ones[:2] + pair
    text = ablation_reading(two, 0.26, 2, 100, enough=False)
    assert "3 of 4 learners end" in text and "dl ends at 0.310 against random agents' 0.260, not above it by rule 2" in text
    assert "below rule 1's 10 seeds, so descriptive" in text


def test_the_start_level_is_the_first_twenty_episodes_whatever_the_budget() -> None:
    assert START_EPISODES == 20 and "first 20 episodes" in START_LINE[0]
    for budget in (40, 200, 4000):
        curve = np.where(np.arange(budget) < 20, 0.3, 0.9)[None, :] + np.arange(2)[:, None] * 0.1
        frame = episodes_frame({"q": curve, "quicr": curve + 0.02})
        # Seeds 0 and 1 start at 0.3 and 0.4 (q), 0.32 and 0.42 (quicr): mean over learners of the seed means.
        assert first_episodes(frame, "q") == pytest.approx([0.3, 0.4])
        assert start_level(frame) == pytest.approx((0.35 + 0.37) / 2)
    # The ablation table's first window is the same 20 episodes, at any length.
    runs = {(a, timed): np.where(np.arange(500) < 20, 0.25, 0.6)[None, :].repeat(3, axis=0)
            for a in ("q", "local", "quicr", "dl") for timed in (True, False)}
    table = ablation_table(runs, level=0.2)
    assert table["(step, square): first 20 episodes"].tolist() == pytest.approx([0.25] * 4)


def budget_case(large_long: float, small_long: float = 0.80, large_budget: float = 0.50, small_budget: float = 0.78,
                rising: tuple = (0.12, 0.11, 0.13, 0.002, 10)) -> BudgetTest:
    """A budget test at 40 and 400 agents, 2000 and 4000 episodes, ten seeds with a little spread; QUICR at 400 still
    rising at the end by default (a second-half gain of +0.12, as measured on Edge: +0.127)."""
    noise = np.linspace(-0.002, 0.002, 10)
    return BudgetTest(small=40, large=400, budget=2000, long_episodes=4000, small_budget=small_budget + noise,
                      large_budget=large_budget + noise, large_budget_long=large_budget + noise,
                      large_long=large_long + noise[::-1], small_long=small_long + noise, enough=True, rising=rising)


def test_under_training_is_said_only_as_far_as_the_gap_closes_and_rule_nine_passes() -> None:
    stopped = (0.015, 0.01, 0.02, 0.002, 10)  # a gain inside the margin: not still rising
    # Edge as measured: 0.765 / 0.492 at 2000 episodes, 0.816 / 0.610 at 4000. The gap +0.273 becomes +0.206,
    # so 1 − 0.206/0.273 = 25 % of it closed; the ratio at 4000, 0.75, is below the 80 % line; still rising.
    edge = budget_case(0.610, small_long=0.816, large_budget=0.492, small_budget=0.765)
    text = under_training(edge)
    assert text.startswith("part of the fall is under-training: the gap QUICR@40 − QUICR@400 is +0.273 at 2000 "
                           "episodes and +0.206 at 4000 (both sizes), so 25 % of it closed")
    assert "its narrowing, +0.067" in text and "is above 0" in text
    # 0.610 / 0.816 = 0.7475, printed to three decimals with its narrow CI (ten seeds spread over ±0.002).
    assert "rule 9's ratio at 4000 episodes is 0.748 [0.746, 0.749] (CI below the 80 % line), which does not pass " \
           "rule 9" in text
    assert "QUICR at 400 is still rising at the end (rule 1: its final minus its final at half the budget is " \
           "+0.120 [+0.110, +0.130])" in text and "how much of the rest" in text
    assert "the fall below rule 9's line at the figure's budget is under-training" not in text
    # The same gap with QUICR stopped at the end: the rest is not closed within these runs.
    stopped_text = under_training(budget_case(0.610, small_long=0.816, large_budget=0.492, small_budget=0.765,
                                              rising=stopped))
    assert "the rest is not closed within these runs" in stopped_text and "not shown to be rising" in stopped_text
    # Random as measured: 0.898 / 0.649, then 0.911 / 0.752: ratio 0.83 at 4000, above the line.
    rand = under_training(budget_case(0.752, small_long=0.911, large_budget=0.649, small_budget=0.898))
    assert rand.startswith("the fall below rule 9's line at the figure's budget is under-training")
    assert "36 % of it closed" in rand and "which passes rule 9" in rand
    # No narrowing: no reading of under-training at all.
    same = under_training(budget_case(0.55, small_long=0.83, large_budget=0.50, small_budget=0.78))
    assert same.startswith("the long runs give no sign that the fall is under-training") and "not above 0" in same
    # Already above the line at the figure's budget.
    assert under_training(budget_case(0.75, large_budget=0.70, small_budget=0.78)).startswith(
        "there is no fall by rule 9 at the figure's budget")


# --------------------------------------------------------------------------- rules 8-10


def test_ratio_ci_resamples_each_size_on_its_own_by_hand() -> None:
    # large = [0, 1]: its resampled means are 0, 0.5, 1 with chances 1/4, 1/2, 1/4; small = [1, 1] is fixed. The
    # 2.5 % and 97.5 % points fall inside the masses at 0 and 1.
    assert ratio_ci(np.array([0.0, 1.0]), np.array([1.0, 1.0])) == pytest.approx((0.5, 0.0, 1.0))
    # [1, 3] over [1, 3]: resampled in pairs the ratio would be 1 every time; resampled independently each mean is
    # 1, 2 or 3 (chances 1/4, 1/2, 1/4), so 1/3 and 3 each come with chance 1/16 > 2.5 %.
    assert ratio_ci(np.array([1.0, 3.0]), np.array([1.0, 3.0])) == pytest.approx((1.0, 1 / 3, 3.0))
    # A fixed generator: the same CI every call, and an explicit one gives its own draws.
    a, b = np.array([0.5, 0.6, 0.55, 0.52]), np.array([0.7, 0.8, 0.75])
    assert ratio_ci(a, b) == ratio_ci(a, b)
    assert ratio_ci(a, b, rng=np.random.default_rng(1))[0] == pytest.approx(0.5425 / 0.75)


def test_rule_nine_decides_on_the_ratio_ci_against_eighty_percent() -> None:
    assert keeps_verdict((0.83, 0.81, 0.85)) == "**consistent**"
    assert keeps_verdict((0.72, 0.70, 0.74)) == "**not consistent**"
    assert keeps_verdict((0.79, 0.77, 0.81)) == "**partly consistent**"
    # A level kept at scale but not above random agents' is not "high performance": not consistent.
    assert keeps_verdict((0.99, 0.91, 1.07), learned=False) == "**not consistent**"
    assert keeps_verdict((0.79, 0.77, 0.81), learned=False) == "**not consistent**"
    assert keeps_verdict((0.72, 0.70, 0.74), learned=False) == "**not consistent**"
    assert keeps_text((0.72, 0.70, 0.74)) == "0.720 [0.700, 0.740] (CI below the 80 % line)"
    assert keeps_text((0.79, 0.77, 0.81)) == "0.790 [0.770, 0.810] (CI contains the 80 % line)"
    # Three decimals, so that a narrow CI shows its width (at two, this one printed "0.75 [0.75, 0.75]").
    assert keeps_text((0.7463, 0.7451, 0.7478)) == "0.746 [0.745, 0.748] (CI below the 80 % line)"
    # The line moved, a sensitivity: the Edge ratio 0.75 [0.73, 0.77] passes 0.7, fails 0.8 and 0.9.
    assert [keeps_verdict((0.75, 0.73, 0.77), line=line) for line in (0.7, 0.8, 0.9)] == [
        "**consistent**", "**not consistent**", "**not consistent**"]
    assert keeps_side((0.75, 0.73, 0.77), 0.74) == "contains"


def test_rule_ten_every_size() -> None:
    counts = [40, 100, 200, 400]
    noise = np.linspace(-0.001, 0.001, 10)

    def case(quicr: list[float], local: list[float], q: float = 0.27) -> tuple:
        final = {("quicr", n): m + noise for n, m in zip(counts, quicr)}
        final.update({("local", n): m + noise for n, m in zip(counts, local)})
        final.update({("q", n): q + noise for n in counts})
        first = {(a, n): 0.25 + noise for a in ("quicr", "local", "q") for n in counts}
        return every_size(final, first, {n: 0.26 for n in counts}, counts)

    # Edge-like: QUICR +0.047 over local at 40, +0.01 at 100 (above 0 by rule 2: better), local +0.03 and +0.05
    # ahead at 200 and 400: local is better there (it has learned, 0.7 over its start 0.25).
    won, lost, word, text = case([0.8, 0.75, 0.72, 0.70], [0.753, 0.74, 0.75, 0.75])
    assert (won, lost, word) == ([40, 100], [("local", 200), ("local", 400)], "**not consistent**")
    # The referee's Fig. 7: local −0.006 ahead at 200 alone, by rule 2, is enough (it was partly on the margin).
    assert case([0.9, 0.86, 0.79, 0.65], [0.77, 0.83, 0.796, 0.64])[1:3] == ([("local", 200)], "**not consistent**")
    assert "a rival better than QUICR: local at 200, local at 400" in text
    # QUICR better than both everywhere: consistent; below random agents at 400 (0.25 < 0.26): the data say it has
    # not learned there, so by the Scope's rule 2 the row is not consistent, whatever the other sizes give.
    assert case([0.8] * 4, [0.7] * 4)[:3] == (counts, [], "**consistent**")
    won, lost, word, text = case([0.8, 0.8, 0.8, 0.25], [0.7, 0.7, 0.7, 0.2], q=0.2)
    assert (won, lost, word) == ([40, 100, 200], [], "**not consistent**")
    assert text.startswith("rule 2: QUICR at 400 has not learned (the data say so), so not consistent; ")
    # QUICR's learned test cannot decide at 400 (its final straddles random agents' 0.26): degenerate, no verdict.
    wide = np.linspace(-0.05, 0.05, 10)
    final = {("quicr", n): m + wide for n, m in zip(counts, [0.8, 0.8, 0.8, 0.26])}
    final.update({("local", n): m + noise for n, m in zip(counts, [0.7, 0.7, 0.7, 0.2])})
    final.update({("q", n): 0.2 + noise for n in counts})
    first = {(a, n): 0.25 + noise for a in ("quicr", "local", "q") for n in counts}
    first[("quicr", 400)] = 0.26 + wide[::-1]
    won, lost, word, text = every_size(final, first, {n: 0.26 for n in counts}, counts)
    assert word == "**no verdict**" and text.startswith("**degenerate**: the learned test of QUICR at 400 cannot decide")
    # Nothing learns (every learner at or below random agents, 0.26): better at no size, no rival better either.
    assert case([0.255] * 4, [0.25] * 4, q=0.24)[:3] == ([], [], "**not consistent**")
    # A tie at 400 (QUICR − local = 0, not told apart): taken both ways, QUICR better there (consistent) or local,
    # which has learned, better (not consistent): no verdict; the row names the undecided difference.
    won, lost, word, text = case([0.8, 0.8, 0.8, 0.7], [0.7, 0.7, 0.7, 0.7])
    assert (won, lost, word) == ([40, 100, 200], [], "**no verdict**")
    assert "QUICR − local at 400 (a CI on its line)" in text and "local at 400: learned" in text
    # The same tie beside a size where local is better: not consistent either way, so it stands.
    assert case([0.8, 0.8, 0.6, 0.7], [0.7, 0.7, 0.7, 0.7])[1:3] == ([("local", 200)], "**not consistent**")


def per_size(means: list[float], spread: float = 0.001) -> list[np.ndarray]:
    """Ten seeds per size around each mean, evenly spread over ±``spread``."""
    return [m + np.linspace(-spread, spread, 10) for m in means]


def test_rule_eight_decides_each_size_on_its_ci() -> None:
    counts = [40, 100, 200, 400]
    # Edge as measured: Q +0.004 at 40 with a CI straddling 0, then 0.02 below random; local far above at every
    # size. Rules 7 and 8 read "below random" one way (at most +0.1 above it, poorer still): Q meets the line at
    # every size, local fails it at every size, so partly consistent.
    gains = {"q": per_size([0.004, -0.021, -0.022, -0.022], spread=0.03),
             "local": per_size([0.456, 0.465, 0.406, 0.275])}
    text, word = barely_above(gains, counts)
    assert word == "**partly consistent**"
    assert text.startswith("q at most +0.1 above random at 40 agents: +0.004 [")
    assert "; below random (so at most +0.1 above it, rules 7 and 8's one reading) at 100, 200, 400 agents: -0.021 [" \
        in text
    assert "local more than 0.1 above random at 40, 100, 200, 400 agents: +0.456 [+0.456, +0.456]" in text
    assert "p =" not in text  # the CI decides; no p for the verdict table to read
    assert "above\"" not in text and "turns on" not in text  # one reading: no second verdict on the word "above"
    # One learner meets it at every size (CIs below +0.1): partly; both: consistent.
    q_ok = per_size([0.002, 0.05, 0.098, 0.02])
    assert barely_above({"q": q_ok, "local": per_size([0.3, 0.2, 0.1, 0.0])}, counts)[1] == "**partly consistent**"
    assert barely_above({"q": q_ok, "local": q_ok}, counts)[1] == "**consistent**"
    # A mean below 0.1 whose CI crosses the line is not shown on either side: 0.0995 with seeds spread over ±0.01
    # crosses +0.1, so the claim on that one learner is undecided: no verdict, not "not consistent".
    text, word = barely_above({"q": per_size([0.05, 0.0995, 0.05, 0.05], spread=0.01)}, counts)
    assert word == "**no verdict**" and "not told apart from +0.1 at 100 agents" in text
    assert text.endswith("leaves consistent or not consistent open, so no verdict")
    # Beside a learner that fails, an undecided one leaves partly and not consistent open: no verdict either.
    far = per_size([0.3, 0.2, 0.2, 0.2])
    text, word = barely_above({"q": per_size([0.05, 0.0995, 0.05, 0.05], spread=0.01), "local": far}, counts)
    assert word == "**no verdict**" and text.endswith("leaves partly consistent or not consistent open, so no verdict")
    # A size below random meets the line, as rule 7's part (b) counts it poor: the same function decides both.
    text, word = barely_above({"q": per_size([0.01, -0.003, 0.02, 0.03])}, counts)
    assert word == "**consistent**" and "below random (so at most +0.1 above it" in text
    level = 0.3
    for final in (0.2, 0.35, 0.45):
        seeds = final + np.linspace(-0.001, 0.001, 10)
        ci = _above_level(seeds, level)
        rule8 = barely_above({"q": [seeds - level]}, [40])[1]
        assert at_most_barely(ci) is (final < level + 0.1) and (rule8 == "**consistent**") is (final < level + 0.1)


def test_scaling_rows_one_per_claim_with_the_budget_test_in_rule_nine() -> None:
    rows, counts = [], [40, 400]
    finals = {("q", 40): 0.27, ("q", 400): 0.22, ("local", 40): 0.72, ("local", 400): 0.52, ("quicr", 40): 0.765,
              ("quicr", 400): 0.492, ("dl", 40): 0.70, ("dl", 400): 0.49}
    noise = np.linspace(-0.002, 0.002, 10)
    for (a, n), m in finals.items():
        for seed in range(10):
            rows += [{"algorithm": a, "drivers": n, "seed": seed, "episode": e, "performance": m + noise[seed]}
                     for e in range(10)]
    episodes = pd.DataFrame(rows)
    final = {(a, n): per_seed(episodes, a, 0.9, 1, n) for a, n in finals}
    first = {k: 0.25 + noise for k in finals}
    test = budget_case(0.610, small_long=0.816, large_budget=0.492, small_budget=0.765)
    claims = scaling_claims(final, first, {40: 0.263, 400: 0.24}, counts, "Edge", test)
    assert len(claims) == 5 and not any("budget test" in c[0] or "4000 episodes" in c[0] for c in claims)
    keeps = next(c for c in claims if c[0].startswith("QUICR achieves high performance even with many agents"))
    assert keeps[0].endswith("(rule: 9) — state: step and square; QUICR's counterfactual: the agent removed at the "
                             "current step only (this package's variant, not the seed's definition)")
    # 0.492 / 0.765 = 0.643 and 0.610 / 0.816 = 0.748, to three decimals.
    assert "QUICR at 400 / at 40 = 0.643 [0.642, 0.644] (CI below the 80 % line)" in keeps[1]
    assert "budget test (both sizes at 4000 episodes, 10 seeds): 0.748 [0.746, 0.749] (CI below the 80 % line)" \
        in keeps[1]
    assert "at 400: QUICR − random agents = +0.252 [" in keeps[1] and keeps[2] == "**not consistent**"
    assert keeps[3] == frozenset({("quicr", 40), ("quicr", 400)})
    every = next(c for c in claims if "at every size (rule: 10" in c[0])
    assert every[2] == "**not consistent**" and "a rival better than QUICR: local at 400" in every[1]
    # Local better at 400 decides "not consistent" by itself: the row reads that size's two pairs alone.
    assert every[3] == frozenset({("quicr", 400), ("local", 400)})
    # Q is above random agents at 40 (0.27 > 0.263) and below them at 400 (0.22 < 0.24): the raw levels are
    # printed, and the normalised gain (+0.009 → −0.026, a fall) does not decide alone; the raw final falls too.
    q_row = claims[0]
    assert "Q at 40: 0.270 (random agents 0.263), at 400: 0.220 (random agents 0.240)" in q_row[1]
    assert "below random agents (rule 2) at 400, so the normalised gain alone does not decide: it falls, the raw " \
           "final falls" in q_row[1] and q_row[2] == "**consistent**"


def test_long_run_finals_take_prefix_runs_only() -> None:
    curve = np.tile(np.arange(40, dtype=float), (3, 1))
    episodes = episodes_frame({"quicr": curve[:, :20], "local": curve[:, :20], "q": curve[:, :20],
                               "dl": curve[:, :20]})
    small = episodes_frame({"quicr": curve, "local": curve + 1.0, "q": curve, "dl": curve})
    out = long_run_finals(episodes, None, small, [40], 40)
    # Episodes 36-39 of each seed: 37.5; local's long runs do not begin as the scaling runs, so they are left out.
    assert set(out) == {("quicr", 40), ("q", 40), ("dl", 40)} and out[("q", 40)] == pytest.approx([37.5] * 3)
    # Their budget test: episodes 16-19 (the 10 % that ends at half the long budget) average 17.5, so +20: rising.
    settled = long_run_settling(episodes, None, small, [40], 40)
    assert settled[("q", 40)].half == pytest.approx([17.5] * 3) and settled[("q", 40)].rising


def test_return_share_by_hand() -> None:
    # One agent on a 3×3 grid from the centre square 4, greedy: RIGHT to 5, LEFT back to 4 (a return), UP to 7 (not
    # back to 5). The first move leaves the start, which no move entered: two counted moves, one return, each episode.
    p = GridProblem(3, 1, 3, tuple([0.0] * 9))
    q = np.zeros((1, 1, 3, 9, 4))
    q[0, 0, 0, 4, 0] = 1.0  # step 0 at the centre: RIGHT to square 5
    q[0, 0, 1, 5, 2] = 1.0  # step 1 at 5: LEFT, back to 4 (a return)
    q[0, 0, 2, 4, 1] = 1.0  # step 2 at 4: UP to 7
    assert return_share(p, q, 0.0, 2, np.random.default_rng(0)) == pytest.approx([0.5])


def test_shared_first_observations_by_hand() -> None:
    # 2×2 grid, start square 3 (1, 1); one step. LEFT reaches square 2 (value 1.0), DOWN square 1 (value 0.5).
    p = GridProblem(2, 2, 1, (0.0, 0.5, 1.0, 0.25))
    q = np.zeros((2, 2, 1, 4, 4))
    q[0, :, 0, 3, 2] = 1.0  # trial 0: both agents LEFT, onto one token together
    q[1, 0, 0, 3, 2] = q[1, 1, 0, 3, 3] = 1.0  # trial 1: LEFT and DOWN, two tokens, one agent each
    totals = shared_first_observations(p, q, 0.0, 1, np.random.default_rng(0))
    # First observations 1 + 2, shared 1 + 0, paid 1.0 + 1.5, eq. 11 read literally adds (2 − 1) × 1.0.
    assert totals == pytest.approx([3, 1, 2.5, 1.0])


def test_section_rules_continue_the_report_rules() -> None:
    assert [number for number, *_ in SECTION_RULES] == [7, 8, 9, 10, 11]
    words = {number: w for number, w, _, _ in SECTION_RULES}
    assert words[8] == "barely above random" and words[11] == "stagnates"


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
    # The note gives no number or direction of a result: the discounted runs' outcome is said in 2.1, computed.
    assert "Conjecture" not in GRID_NOTE and "`[grid] discount`" in GRID_NOTE
    # The whole-episode reading is run, and the note says where its outcome is told (the lead, computed), not what.
    assert "No row runs the alternative" not in GRID_NOTE and "`quicr_episode`" in GRID_NOTE
    assert "the section's lead (above) says what the seed's definition gives" in GRID_NOTE
    # The seed's definition of the counterfactual is named and quoted (Sec. 3.3), the package's `quicr` a variant.
    assert "That is the seed's definition: agent i in the absorbing state for the whole episode" in GRID_NOTE
    assert "\"should be independent of all the previous states\"" in GRID_NOTE
    assert "The package's `quicr` is this package's variant" in GRID_NOTE
    from analysis.outline import NUMBER

    text = re.sub(rf"\b{NUMBER['gridworld']}\.\d\b", "§", GRID_NOTE)  # references to the section's parts
    text = text.replace("Sec. 3.3", "§")  # the seed's section quoted
    assert not re.search(r"\d\.\d|\d+ ?%|fails|better|worse", text)


def test_small_at_reads_the_longer_study_only_where_it_continues_the_scaling_runs() -> None:
    longer = np.tile(np.arange(40, dtype=float), (3, 1)) + np.arange(3)[:, None]
    scaling = episodes_frame({"quicr": longer[:2, :10]})
    # Episodes 36-39 of the first two seeds: 37.5 and 38.5.
    assert small_at(episodes_frame({"quicr": longer}), scaling, 40, 40) == pytest.approx([37.5, 38.5])
    assert small_at(episodes_frame({"quicr": longer + 1e-9}), scaling, 40, 40) is None  # not the same runs
    assert small_at(episodes_frame({"quicr": longer}), scaling, 40, 50) is None  # too short
    assert small_at(None, scaling, 40, 40) is None


def test_a_favoured_learner_is_judged_by_the_scopes_rule_two_three_ways() -> None:
    from analysis.gridworld import favour, learned_status

    noise = np.linspace(-0.001, 0.001, 10)
    wide = np.linspace(-0.05, 0.05, 10)
    assert learned_status(0.5 + noise, 0.3 + noise, 0.26) is True
    assert learned_status(0.25 + noise, 0.3 + noise, 0.263) is False  # below random agents
    assert learned_status(0.30 + noise, 0.32 + noise, 0.263) is False  # above random, below its own start
    assert learned_status(0.263 + wide, 0.2 + noise, 0.263) is None  # straddles random agents: cannot decide
    # Not learned: not consistent, whatever the row's own rule gives.
    for word in ("**consistent**", "**partly consistent**", "**not consistent**"):
        verdict_, text = favour(word, {"QUICR": False}, contradicted=False)
        assert verdict_ == "**not consistent**" and text.startswith("rule 2: QUICR has not learned")
    # Cannot decide: degenerate, no verdict, unless the row's comparison is significantly against it.
    verdict_, text = favour("**consistent**", {"QUICR": None}, contradicted=False)
    assert verdict_ == "**no verdict**" and text.startswith("**degenerate**: the learned test of QUICR cannot decide")
    assert favour("**not consistent**", {"QUICR": None}, contradicted=False)[0] == "**no verdict**"
    assert favour("**not consistent**", {"QUICR": None}, contradicted=True) == ("**not consistent**", "")
    assert favour("**partly consistent**", {"QUICR": None}, contradicted=True)[0] == "**no verdict**"
    # Learned: the row's own rule decides.
    for word in ("**consistent**", "**partly consistent**", "**not consistent**", "**no verdict**"):
        assert favour(word, {"QUICR": True}, contradicted=False) == (word, "")


def test_rules_seven_eight_and_twelve_get_no_degenerate_override() -> None:
    # The square alone as measured: no learner has learned (each ends below random agents, 0.263, and its start);
    # rules 7, 8 and 12 are claims on poor performance and keep their own tests' verdicts.
    final = finals(q=0.171, local=0.176, quicr=0.257, dl=0.250)
    first = finals(q=0.26, local=0.28, quicr=0.27, dl=0.27)
    early = finals(q=0.2, local=0.2, quicr=0.26, dl=0.26)
    flat = (0.001, -0.001, 0.003, 0.5, 10)
    claims = {c[0].split(" (rule")[0]: c for c in fig_claims("Edge", early, final, first, None, flat, 0.263, gain_gap=EVEN)}
    assert claims["Local Q performs poorly"][2] == "**consistent**"
    assert not claims["Local Q performs poorly"][1].startswith("**degenerate**")
    # QUICR ends below random agents and its start: the rows that favour it are not consistent (rule 2), not degenerate.
    assert claims["QUICR ends highest"][2] == "**not consistent**"
    assert claims["QUICR ends highest"][1].startswith("rule 2: QUICR has not learned")
    counts = [40, 400]
    noise = np.linspace(-0.002, 0.002, 10)
    means = {("q", 40): 0.20, ("q", 400): 0.15, ("local", 40): 0.21, ("local", 400): 0.16, ("quicr", 40): 0.25,
             ("quicr", 400): 0.17, ("dl", 40): 0.25, ("dl", 400): 0.17}
    final = {k: m + noise for k, m in means.items()}
    first = {k: 0.26 + noise for k in means}
    rows = {c[0].split(" (rule")[0]: c for c in scaling_claims(final, first, {40: 0.263, 400: 0.24}, counts, "Edge")}
    # Rule 8: below random at every size is at most +0.1 above it (rules 7 and 8's one reading), so consistent by
    # its own test, with no override; rule 12: both fall, below random: consistent.
    assert rows["Q and local Q perform barely above random at every size"][2] == "**consistent**"
    assert rows["Q deteriorates as agents are added"][2] == "**consistent**"
    assert not any(c[1].startswith("**degenerate**") for c in rows.values())
    # Rule 9: QUICR below random agents at 400 has not learned: not consistent.
    keeps = rows["QUICR achieves high performance even with many agents"]
    assert keeps[2] == "**not consistent**" and keeps[1].startswith("rule 2: QUICR at 400 has not learned")


def test_the_claims_table_marks_degenerate_rows_in_the_evidence_and_keeps_its_columns() -> None:
    from analysis.gridworld import claims_table
    from analysis.text import Report
    from analysis.verdicts import claims as gathered

    report = Report(out=None, quick=False)
    spec = grid_studies(quick=False)["grid_edge_40_square"]
    rows = [("A — state: the square alone (the seed's)", "x = +0.1", "**not consistent**"),
            ("B — state: the square alone (the seed's)", "y", "**consistent**"),
            ("C — state: the square alone (the seed's)", "z", NO_VERDICT)]
    rows[0] = (rows[0][0], "**degenerate**: the learned test of QUICR cannot decide; x = +0.1", NO_VERDICT)
    printed = claims_table(report, rows, spec, "grid_edge_40", marks=[True, False, False])
    # favour() gave the degenerate row its mark and its no verdict; the table keeps them and flags the row.
    assert printed[0] == (*rows[0], True)
    assert printed[1] == (*rows[1], False) and printed[2] == (*rows[2], False)
    found = gathered("## 2. The grid world\n\n### 2.2 Fig. 3\n\n" + report.text())
    # The verdict table reads the same three columns: the mark is evidence, the verdict is no verdict.
    assert [c.word for c in found] == ["no verdict", "consistent", "no verdict"]
    assert found[0].evidence.startswith("**degenerate**")


def test_the_lead_sums_up_the_seeds_state_from_its_rows() -> None:
    from analysis.gridworld import SeedStateRun, seed_state_lead

    ten = np.linspace(-0.001, 0.001, 10)
    below = paired(0.257 + ten, np.full(10, 0.263))
    square = [("QUICR ends highest (rule: better) — state: the square alone (the seed's)", "e", "**not consistent**", False),
              ("QUICR learns quickly (rule: better) — state: the square alone (the seed's)", "**degenerate**: n; e",
               "**no verdict**", True),
              ("Q performs poorly (rule: 7) — state: the square alone (the seed's)", "e", "**consistent**", False)]
    main = [("QUICR ends highest (rule: better) — state: step and square", "e", "**consistent**", False)]
    runs = [SeedStateRun("Fig. 3 (Edge)", [(40, 0.257, 0.263, below)], {"dl": [40]}, square, main)]
    lines = seed_state_lead(runs, "2.2 and 2.3")
    text = "\n".join(lines)
    assert lines[0].startswith("**The seed's own setting first: learners that see the square alone.**")
    assert ("\n* Fig. 3 (Edge), 40 agents: QUICR (this package's variant) at 0.257 against uniformly random agents' "
            "0.263, below them by rule 2 (QUICR − random agents = -0.006 [-0.006, -0.006]); learners that have "
            "learned (Q, local Q, DL and this package's variant of QUICR): dl at 40.\n") in text
    assert ("Of the 3 claim rows with the square alone and γ = 1 (QUICR's with this package's variant), 1 is "
            "degenerate and so gets **no verdict**, where" in text
            and "All 3 rows: 1 consistent, 1 not consistent, 1 no verdict. " in text)
    assert "when the test cannot decide (a CI straddling 0) it is **degenerate** and gets **no verdict**" in text
    assert "Rules 7 (\"performs poorly\"), 8 (a level near random agents') and 12 (a fall with the size)" in text
    # Without the seed's definition's runs, the variant's words, named as such.
    assert ("| Fig. 3 (Edge) | QUICR ends highest (rule: better) | not consistent (this package's variant) | "
            "consistent (this package's variant) |" in text
            and "| Fig. 3 (Edge) | QUICR learns quickly (rule: better) | no verdict, **degenerate** (this package's "
                "variant) | — |" in text)
    assert "Q performs poorly" not in text  # the table: the sentences on QUICR only
    from analysis.verdicts import claims as gathered

    assert gathered(text) == []  # not a claim table: the verdict table does not gather these rows twice
    assert "γ = 0.9" not in text and "also with the square alone and a discount" not in text  # none: no column, no tally
    # With the figure's rows at γ = 0.9: their tally beside the undiscounted one, and a column of their own.
    discounted = [("QUICR ends highest (rule: better) — state: the square alone (the seed's), discount γ = 0.9", "e",
                   "**consistent**", False),
                  ("Q performs poorly (rule: 7) — state: the square alone (the seed's), discount γ = 0.9", "e",
                   "**not consistent**", False)]
    at_95 = [(discounted[0][0].replace("0.9", "0.95"), "e", "**partly consistent**", False)]
    runs = [SeedStateRun("Fig. 3 (Edge)", [(40, 0.257, 0.263, below)], {"dl": [40]}, square, main,
                         ((0.9, discounted), (0.95, at_95)))]
    text = "\n".join(seed_state_lead(runs, "2.2 and 2.3"))
    assert ("; the claims of Fig. 3 (Edge) also with the square alone and a discount, γ = 0.9 and 0.95, which the "
            "seed's footnote 2 allows. QUICR's verdicts in the table below are those of the seed's definition of its "
            "counterfactual (Sec. 3.3: the agent removed for the whole episode); this package's variant (the agent "
            "removed at the current step only), judged in every such setting too, is a sensitivity reading, its word "
            "in brackets where it gives another, and the next part of this lead compares the two. With the square "
            "alone, undiscounted") in text
    assert ("All 3 rows: 1 consistent, 1 not consistent, 1 no verdict. With the square alone and γ = 0.9 (Fig. 3 "
            "(Edge)): 2 rows, 0 degenerate; 1 consistent, 1 not consistent. With the square alone and γ = 0.95 (Fig. 3 "
            "(Edge)): 1 row, 0 degenerate; 1 partly consistent. " in text)
    # The γ sensitivity: a sentence's word at each discount, and across them, as one count.
    assert ("| figure | the seed's sentence | square alone (the seed's state) | square alone, γ = 0.9 | square alone, "
            "γ = 0.95 | across the discounts (γ < 1), the seed's definition | (step, square) (this package's) |") in text
    # The seed's definition's runs: their words lead, the variant's in brackets where they differ, and each figure's
    # item gives QUICR's finals under the seed's definition beside the variant's.
    from analysis.gridworld import WholeEpisodeRun

    def seed_rows(rows: list, word: str) -> list:
        return [(r[0] + "; QUICR's counterfactual: the agent removed for the whole episode", "e", word, False)
                for r in rows if "QUICR" in r[0].split(" — ")[0]]

    whole = [WholeEpisodeRun("Fig. 3 (Edge)", "square alone", ((40, 0.257 + ten, 0.291 + ten),), [],
                             seed_rows(square, "**not consistent**")),
             WholeEpisodeRun("Fig. 3 (Edge)", "square alone, γ = 0.9", (), [], seed_rows(discounted, "**consistent**")),
             WholeEpisodeRun("Fig. 3 (Edge)", "(step, square)", (), [], seed_rows(main, "**not consistent**"))]
    text = "\n".join(seed_state_lead(runs, "2.2 and 2.3", whole=whole))
    assert ("QUICR (this package's variant) at 0.257 against uniformly random agents' 0.263, below them by rule 2 "
            "(QUICR − random agents = -0.006 [-0.006, -0.006]), with the seed's definition of its counterfactual at "
            "0.291, above them by rule 2; learners that have learned (Q, local Q, DL and this package's variant of "
            "QUICR)") in text
    assert ("| Fig. 3 (Edge) | QUICR ends highest (rule: better) | not consistent | consistent | partly consistent "
            "(this package's variant) | depends on γ: consistent at 0.9, partly consistent at 0.95 | not consistent "
            "(variant: consistent) |" in text
            and "| Fig. 3 (Edge) | QUICR learns quickly (rule: better) | not consistent (variant: no verdict, "
                "**degenerate**) | — | — | — | — |" in text)
    assert gathered(text) == []
    # At several sizes, the sides are grouped: above random agents at 40, below them at 100 and 400.
    sizes = [(n, 0.25, 0.263, below) for n in (40, 100, 400)]
    scaled = [SeedStateRun("Fig. 4 (Edge)", sizes, {}, square, main)]
    seed = [WholeEpisodeRun("Fig. 4 (Edge)", "square alone",
                            tuple((n, 0.25 + ten, level + ten) for n, level in ((40, 0.29), (100, 0.2), (400, 0.1))),
                            [], [])]
    text = "\n".join(seed_state_lead(scaled, "2.2 and 2.3", whole=seed))
    assert ("with the seed's definition of its counterfactual at 0.290, 0.200, 0.100 (above them at 40, below them "
            "at 100 and 400, by rule 2); learners that have learned (Q, local Q, DL and this package's variant of "
            "QUICR): none.") in text


def test_rule_seven_says_which_part_holds() -> None:
    # Fig. 3 as measured: below QUICR (the best of the others), above DL, far above random agents: partly, and the
    # row says that the first part holds in part.
    text, word = poor(finals(q=0.281, local=0.779, quicr=0.853, dl=0.751), "local", "q", 0.263)
    assert word == "**not consistent**"
    assert text.endswith("rule 7: (a) below the others holds in part only (below quicr, the best of the others, not "
                         "shown below dl; in part alone it is no support), (b) poor against random fails")
    assert "quicr − local = +0.074 [+0.074, +0.074] (p = 0.002, n = 10) (above 0 by rule 2, its CI above +0.02 too)" in text
    assert ("dl − local = -0.028 [-0.028, -0.028] (p = 0.002, n = 10) (below 0 by rule 2: contradicted, not shown above "
            "0)") in text
    # Not told apart from the best of the others: part (a) undecided, taken both ways with part (b) (poor against
    # random: holds), consistent or partly consistent open: no verdict.
    text, word = poor(finals(q=0.281, local=0.30, quicr=0.281, dl=0.35), "q", "local", 0.263)
    assert word == "**no verdict**" and "quicr − q = +0.000" in text
    assert "(a) below the others holds in part only (below dl, the best of the others, not shown below quicr" in text
    # The same function decides every setting: the square alone, where local is below everyone and random agents.
    text, word = poor(finals(q=0.171, local=0.176, quicr=0.257, dl=0.314), "local", "q", 0.263)
    assert word == "**consistent**" and text.endswith("(a) below the others holds (below each of quicr, dl), (b) poor "
                                                      "against random holds")


def test_quicr_below_random_agents_does_not_end_highest() -> None:
    final = finals(q=0.28, local=0.78, quicr=0.85, dl=0.75)
    early = finals(q=0.26, local=0.544, quicr=0.553, dl=0.535)
    first = finals(q=0.26, local=0.30, quicr=0.29, dl=0.28)
    flat = (0.001, -0.001, 0.003, 0.5, 10)

    def quicr_row(level: float) -> tuple[str, str, str]:
        claims = fig_claims("Edge", early, final, first, None, flat, level, gain_gap=EVEN)
        return next(c for c in claims if c[0].startswith("QUICR ends highest"))

    assert quicr_row(0.263)[2] == "**consistent**"  # highest, and above random agents
    below = quicr_row(0.9)  # highest of the four, yet below random agents: it has not learned, not highest
    assert below[2] == "**not consistent**" and "QUICR − random agents = -0.050" in below[1]


def test_visit_maps_share_one_labelled_colour_scale() -> None:
    from analysis.gridworld import visit_maps

    p = GridProblem(2, 1, 1, (0.0, 0.5, 1.0, 0.25))
    # Shares: Edge local 1/2 at most, Edge QUICR 1/4 everywhere, Random local all on one square (1.0).
    visits = {("Edge", "local"): np.array([2, 1, 1, 0]), ("Edge", "quicr"): np.array([1, 1, 1, 1]),
              ("Random", "local"): np.array([0, 0, 3, 0]), ("Random", "quicr"): np.array([1, 0, 0, 1])}
    fig = visit_maps({"Edge": p, "Random": p}, visits, ("local", "quicr"))
    panels = [ax for ax in fig.axes if ax.images]
    bars = [ax for ax in fig.axes if not ax.images]
    assert len(panels) == 4 and len(bars) == 1
    assert {ax.images[0].get_clim() for ax in panels} == {(0.0, 1.0)}  # the largest share of any panel
    # Row by row: the left column names y, the bottom row names x.
    assert [bool(ax.get_ylabel()) for ax in panels] == [True, False, True, False]
    assert [bool(ax.get_xlabel()) for ax in panels] == [False, False, True, True]
    assert "share of agent-steps" in bars[0].get_ylabel()


def test_quicr_learns_quickly_is_its_own_row_against_q_and_local() -> None:
    final = finals(q=0.28, local=0.78, quicr=0.85, dl=0.75)
    first = finals(q=0.26, local=0.30, quicr=0.29, dl=0.28)
    flat = (0.001, -0.001, 0.003, 0.5, 10)

    def quick_row(early: dict) -> tuple[str, str, str]:
        claims = fig_claims("Edge", early, final, first, None, flat, 0.263, gain_gap=EVEN)
        return next(c for c in claims if c[0].startswith("QUICR learns quickly"))

    # Fig. 3 as measured: early QUICR 0.553 above local 0.544 and Q 0.261; DL's 0.6 does not count against it.
    row = quick_row(finals(q=0.261, local=0.544, quicr=0.553, dl=0.6))
    # +0.009 over local is above 0 by rule 2: QUICR is better than both, consistent (partly on the margin before).
    assert row[2] == "**consistent**" and row[1].startswith("early QUICR − local = +0.009")
    assert "(above 0 by rule 2, its CI not clear of +0.02)" in row[1]
    assert quick_row(finals(q=0.261, local=0.52, quicr=0.553, dl=0.5))[2] == "**consistent**"
    assert quick_row(finals(q=0.261, local=0.56, quicr=0.553, dl=0.5))[2] == "**partly consistent**"
    assert quick_row(finals(q=0.6, local=0.56, quicr=0.553, dl=0.5))[2] == "**not consistent**"
    # "QUICR ends highest" no longer reads the early window.
    ends = next(c for c in fig_claims("Edge", finals(q=0.6, local=0.6, quicr=0.1, dl=0.6), final, first, None, flat,
                                      0.263, gain_gap=EVEN) if c[0].startswith("QUICR ends highest"))
    assert ends[2] == "**consistent**" and "early" not in ends[1]


def test_the_variant_studies_are_the_figures_runs_with_one_option_changed() -> None:
    specs = grid_studies(quick=False)
    for key, square_key in SQUARE.items():
        main, square = specs[key], specs[square_key]
        assert square.options == dataclasses.replace(main.options, observe_time=False)
        assert (square.learning, square.drivers) == (main.learning, main.drivers)
    assert specs["grid_edge_scaling_square"].learning.seeds >= MIN_SEEDS
    for key, literal_key in LITERAL.items():
        main, literal = specs[key], specs[literal_key]
        assert literal.options == dataclasses.replace(main.options, token_pay="per_agent")
        assert (literal.learning.seeds, literal.learning.episodes) == (30, 10_000) == (main.learning.seeds,
                                                                                       main.learning.episodes)
        assert literal.problem(40).per_agent and not main.problem(40).per_agent


def test_the_discounted_studies_are_the_square_alone_runs_with_a_discount() -> None:
    specs = grid_studies(quick=False)
    # A γ sensitivity at 40 agents (four discounts); the scaling studies, ten times the cost, at two of them.
    assert DISCOUNTS == (0.8, 0.9, 0.95, 0.99) and SCALING_DISCOUNTS == (0.9, 0.95)
    assert len(DISCOUNTED) == 8 and len(DISCOUNTED_SCALING) == 4
    for (key, gamma), study in {**DISCOUNTED, **DISCOUNTED_SCALING}.items():
        square, discounted = specs[SQUARE[key]], specs[study]
        assert discounted.options == dataclasses.replace(square.options, discount=gamma)
        assert (discounted.learning, discounted.drivers) == (square.learning, square.drivers)
        assert "discount = " in sio.to_toml(discounted) and "discount" not in sio.to_toml(square)
    # The studies the claim rows read keep their digests: the discount is written only when set.
    assert all(specs[k].options.discount == 1.0 for k in (*SQUARE.values(), *LITERAL.values(), "grid_edge_40"))


def test_the_discounted_runs_are_read_by_the_learned_test_and_paired_with_gamma_one() -> None:
    seeds, noise = 10, np.linspace(-0.001, 0.001, 10)
    # Each study: every learner's first 20 episodes at 0.25, the rest at its final; γ = 1 ends at 0.2 (below random
    # agents' 0.26 and its start), γ = 0.9 at 0.5 (learned), γ = 0.95 at 0.26 (on random agents' level: undecided).
    def study(final: float) -> pd.DataFrame:
        curve = np.where(np.arange(100) < 20, 0.25, final)[None, :] + noise[:, None]
        return episodes_frame({a: curve for a in ("q", "local", "quicr", "dl")})

    specs = grid_studies(quick=False)
    data = {}
    for key in ("grid_edge_40", "grid_random_40"):
        data[SQUARE[key]] = (study(0.2), None)
        data[DISCOUNTED[(key, 0.9)]] = (study(0.5), None)
        data[DISCOUNTED[(key, 0.95)]] = (study(0.26), None)
        for gamma in (0.8, 0.99):
            data[DISCOUNTED[(key, gamma)]] = (study(0.2), None)
    runs = discount_runs(data, specs, {"Edge": 0.26, "Random": 0.26})
    assert len(runs) == 2 * 5 * 4 and {r.gamma for r in runs} == {1.0, 0.8, 0.9, 0.95, 0.99}
    quicr = {(r.tokens, r.gamma): r for r in runs if r.algorithm == "quicr"}
    assert quicr[("Edge", 1.0)].status is False and quicr[("Edge", 0.9)].status is True
    assert quicr[("Edge", 0.95)].status is None  # 0.26 against 0.26: the CI straddles 0
    table = discount_table(runs)
    row = table[(table["tokens"] == "Edge") & (table["γ"] == "0.9") & (table["algorithm"] == "quicr")].iloc[0]
    assert row["final − final at γ = 1"] == "+0.300 [+0.300, +0.300], p = 0.002"
    assert row["final − random agents"].startswith("+0.240 [+0.240, +0.240]") and row["learned (rule 2)"] == "learned"
    assert table[table["γ"] == "1"]["final − final at γ = 1"].eq("—").all()
    from analysis.gridworld import listed

    assert (listed(["a"]), listed(("a", "b")), listed(["a", "b", "c"])) == ("a", "a and b", "a, b and c")
    text = discount_reading(runs, ["2.2", "2.3"])
    assert text.endswith("judged on the discounted runs as rows of their own, whose claim names the discount, in 2.2 "
                         "and 2.3: one sensitivity over γ, each such claim marked \"γ sensitivity\", not one verdict "
                         "setting per discount (the lead's table gives each sentence's word across the discounts).")
    assert "at γ = 0.9 the learners that have learned (final above random agents and above their own start) are q " \
           "(Edge), local (Edge), quicr (Edge), dl (Edge), q (Random)" in text
    assert "So QUICR has learned with the square alone in: Edge at γ = 0.9, Random at γ = 0.9." in text
    assert "at γ = 1 the learners that have learned (final above random agents and above their own start) are none" in text
    # A study run with another discount than its key says is refused.
    wrong = dict(specs)
    wrong[DISCOUNTED[("grid_edge_40", 0.9)]] = specs[DISCOUNTED[("grid_edge_40", 0.95)]]
    with pytest.raises(ValueError, match="discount"):
        discount_runs(data, wrong, {"Edge": 0.26, "Random": 0.26})


def test_the_discounted_rows_are_the_square_alone_rows_with_their_discount_named() -> None:
    # The same function, rules and data give the same rows; only the claim's setting names the discount, and the
    # verdict table counts such a row in its own setting, not in the undiscounted seed's state.
    from analysis import verdicts
    from analysis.gridworld import SQUARE_STATE, discounted_state

    assert discounted_state(0.9) == "state: the square alone (the seed's), discount γ = 0.9 (γ sensitivity)"
    final = finals(q=0.171, local=0.176, quicr=0.569, dl=0.5)
    first = finals(q=0.26, local=0.28, quicr=0.27, dl=0.27)
    early = finals(q=0.2, local=0.2, quicr=0.3, dl=0.3)
    flat = (0.001, -0.001, 0.003, 0.5, 10)
    plain = fig_claims("Edge", early, final, first, None, flat, 0.263, gain_gap=EVEN, state=SQUARE_STATE)
    gamma = fig_claims("Edge", early, final, first, None, flat, 0.263, gain_gap=EVEN, state=discounted_state(0.9))
    assert [c[0] for c in gamma] == [c[0].replace(SQUARE_STATE, discounted_state(0.9)) for c in plain]
    assert [c[1:] for c in gamma] == [c[1:] for c in plain]

    def setting(claim: str) -> str:
        return verdicts.setting(verdicts.Claim(heading="2.2 x", anchor="x", claim=claim, verdict="**consistent**",
                                               evidence="", sentence=claim, number="2.2"))

    # A row that reads QUICR names its current-step counterfactual and counts as the variant's sensitivity reading;
    # the others count with the seed's definition, which they read the same runs as.
    from analysis.gridworld import COUNTERFACTUAL

    for rows, grid in ((gamma, verdicts.GRID_SETTINGS[1]), (plain, verdicts.GRID_SETTINGS[0])):
        assert {setting(c[0]) for c in rows if COUNTERFACTUAL in c[0]} == {grid + verdicts.VARIANT_SETTING}
        assert {setting(c[0]) for c in rows if COUNTERFACTUAL not in c[0]} == {grid + verdicts.WHOLE_EPISODE_SETTING}
        assert any(COUNTERFACTUAL in c[0] for c in rows) and any(COUNTERFACTUAL not in c[0] for c in rows)


def test_the_grid_figures_legends_sit_outside_every_panel() -> None:
    from analysis.canvas import pyplot
    from analysis.gridworld import RANDOM_LINE, with_levels

    random_label = RANDOM_LINE[0]
    plt = pyplot()
    for own_legend in (True, False):  # a scaling plot keeps its legend on the axes; a learning curve's is the figure's
        fig, ax = plt.subplots(figsize=(7.6, 4.2))
        ax.plot([40, 100, 400], [0.76, 0.71, 0.49], label="QUICR")
        ax.plot([40, 100, 400], [0.27, 0.23, 0.22], label="Q (global)")
        if own_legend:
            ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5))
            with_levels(fig, {40: 0.29, 400: 0.24}, {40: 0.26, 400: 0.24})
        else:
            with_levels(fig, 0.29, 0.26, budget=100)
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        legends = [ax.get_legend()] if own_legend else list(fig.legends)
        assert len(legends) == 1 and (ax.get_legend() is None) != own_legend
        box, panel = legends[0].get_window_extent(renderer), ax.get_window_extent(renderer)
        assert box.x0 >= panel.x1  # right of the data, covering none of it
        assert {t.get_text() for t in legends[0].get_texts()} >= {"QUICR", "Q (global)", random_label}
        plt.close(fig)


def test_rows_that_favour_a_learner_are_not_testable_where_no_learner_has_learned() -> None:
    from analysis.gridworld import NOT_TESTABLE_MARK, claims_table, favours, untestable
    from analysis.text import Report

    assert favours("QUICR ends highest (rule: better, at the top, than the best of the others) — s")
    assert favours("QUICR outperforms local and Q at every size (rule: 10) — s") and favours("x (rule: 9) — s")
    assert favours("DL stagnates below QUICR (rule: 11) — s")
    assert not favours("Local Q performs poorly (rule: 7) — s") and not favours("Q and local Q (rule: 8) — s")
    assert not favours("Q deteriorates as agents are added (rule: 12 on the normalised gain, as read here) — s")
    assert not favours("… because (a signature only; rule: 2) — s")
    # Every learner below (False): not testable; one that cannot decide (None) or has learned keeps the verdicts.
    assert untestable({"q": False, "dl": False}).startswith("no learner has learned in this setting")
    assert untestable({"q": False, "dl": None}) is None and untestable({"q": False, "dl": True}) is None
    report = Report(out=Path("unused"), quick=True)
    s = grid_studies(quick=False)["grid_edge_40_square"]
    rows = [("QUICR ends highest (rule: better) — s", "e", "**not consistent**"),
            ("Local Q performs poorly (rule: 7) — s", "p", "**consistent**")]
    out = claims_table(report, rows, s, "grid_edge_40", untestable=untestable({"q": False, "dl": False}))
    assert out[0][2] == NOT_TESTABLE_MARK == "**not testable here**"
    assert out[0][1].startswith("**not testable here**: no learner has learned") and out[0][1].endswith("; e")
    assert out[1] == ("Local Q performs poorly (rule: 7) — s", "p", "**consistent**", False)


def test_the_gamma_sensitivity_counts_a_sentence_once() -> None:
    from analysis.gridworld import across_gammas

    assert across_gammas({0.8: "not consistent", 0.9: "not consistent"}) == "not consistent at every γ (0.8 and 0.9)"
    assert across_gammas({0.8: "consistent", 0.99: "no verdict"}) == \
        "depends on γ: consistent at 0.8, no verdict at 0.99"
    assert across_gammas({}) == "—"


def test_long_runs_count_only_where_they_continue_the_runs_bit_for_bit() -> None:
    from analysis.gridworld import prefix_settling

    noise = np.linspace(-0.001, 0.001, 10)
    short = np.tile(np.linspace(0.3, 0.6, 100), (10, 1)) + noise[:, None]
    longer = np.concatenate([short, np.full((10, 300), 0.6) + noise[:, None]], axis=1)
    episodes = episodes_frame({"q": short, "dl": short})
    long = episodes_frame({"q": longer, "dl": longer + 0.001})  # DL's long runs are other runs
    out = prefix_settling(episodes, long, ("q", "dl"))
    assert list(out) == ["q"] and not out["q"].rising  # flat at 0.6 from episode 100 of 400: settled
    assert prefix_settling(episodes, None, ("q",)) == {}


def test_the_single_agent_control_is_one_learner_on_the_same_problem() -> None:
    from analysis.gridworld import Control, lone, single_agent_reading, single_agent_table

    p = GridProblem.build("random", 6, 12, 5, token_seed=3)
    one = lone(p)
    assert (one.agents, one.side, one.horizon, one.values) == (1, 6, 5, p.values)
    noise = np.linspace(-0.001, 0.001, 10)
    # With the step: 0.5 after a start of 0.2, above the walker's 0.1; alone: 0.05, below it (and its start).
    up = Control("Edge", True, 1.0, False, np.where(np.arange(100) < 20, 0.2, 0.5)[None, :] + noise[:, None], 0.1)
    down = Control("Edge", False, 1.0, False, np.where(np.arange(100) < 20, 0.2, 0.05)[None, :] + noise[:, None], 0.1)
    assert not up.fails and down.fails
    assert down.vs_random[0] == pytest.approx(-0.05) and down.final == pytest.approx(0.05 + noise)
    assert down.setting == "Edge, square alone, γ = 1, token paid once"
    assert down.reason().startswith("the single-agent control of this setting fails (2.1: a lone Q-learner with the "
                                    "same tokens, state, discount and token pay ends at 0.050 against one random "
                                    "walker's 0.100, lone Q − random walker = -0.050 [-0.050, -0.050] (p = 0.002, "
                                    "n = 10), below it by rule 2 and by more than rule 3's margin, its CI wholly below "
                                    "−0.02)")
    table = single_agent_table([up, down])
    assert list(table["learned (rule 2)"]) == ["learned", "not learned: below"]
    assert list(table["fails (below the walker, CI wholly below −0.02): its setting's rows not testable"]) == ["no", "yes"]
    assert table.iloc[1]["final − random walker"] == "-0.050 [-0.050, -0.050], p = 0.002"
    text = single_agent_reading([up, down])
    assert text.startswith("Read by rule 2 (paired over seeds), the lone Q-learner ends below the random walker by "
                           "more than rule 3's margin (its CI wholly below −0.02) in 1 setting (Edge, square alone, "
                           "γ = 1, token paid once), above the random walker in 1 setting (Edge, (step, square), "
                           "γ = 1, token paid once).")
    assert "every claim row of it (each figure's, at every size" in text
    assert "no setting's control fails" in single_agent_reading([up])
    # One layout per seed: each seed read against its own walker's level.
    per_seed_level = Control("Random", True, 1.0, False, up.performance, np.full(10, 0.1) + noise, layouts=True)
    assert per_seed_level.level_text() == "0.099–0.101" and not per_seed_level.fails
    assert per_seed_level.setting.startswith("Random, one layout per seed, (step, square)")


def test_a_failing_control_sets_every_row_of_its_setting_aside() -> None:
    from analysis.gridworld import NOT_TESTABLE_MARK, Control, claims_table, control_lead, untestable
    from analysis.text import Report

    noise = np.linspace(-0.001, 0.001, 10)
    down = Control("Edge", False, 1.0, False, np.full((10, 100), 0.05) + noise[:, None], 0.1)
    up = Control("Edge", True, 1.0, False, np.full((10, 100), 0.5) + noise[:, None], 0.1)
    s = grid_studies(quick=False)["grid_edge_40_square"]
    rows = [("QUICR ends highest (rule: better) — s", "e", "**not consistent**"),
            ("Local Q performs poorly (rule: 7) — s", "p", "**consistent**"),
            ("Q deteriorates as agents are added (rule: 12 on the normalised gain, as read here) — s", "d",
             NO_VERDICT)]
    out = claims_table(Report(out=Path("unused"), quick=True), rows, s, "grid_edge_40", control=down,
                       marks=[False, False, True])
    # Every row, whatever its rule (7 and 12 too, which guard (ii) leaves judged), reads not testable here, its
    # numbers kept after the control's figures.
    assert [r[2] for r in out] == [NOT_TESTABLE_MARK] * 3 and not any(r[3] for r in out)
    assert all(r[1].startswith(f"{NOT_TESTABLE_MARK}: the single-agent control of this setting fails") for r in out)
    assert [r[1].rsplit("; ", 1)[1] for r in out] == ["e", "p", "d"]
    # A control that does not fail leaves the setting judged as before, guard (ii) included.
    kept = claims_table(Report(out=Path("unused"), quick=True), rows, s, "grid_edge_40", control=up)
    assert [r[:3] for r in kept] == rows
    guarded = claims_table(Report(out=Path("unused"), quick=True), rows, s, "grid_edge_40", control=up,
                           untestable=untestable({"q": False}))
    assert [r[2] for r in guarded] == [NOT_TESTABLE_MARK, "**consistent**", NO_VERDICT]
    lead = control_lead([up, down])
    assert lead.startswith("* The single-agent control of every setting judged (2.1: a lone Q-learner")
    assert ("ends below one uniformly random walker by rule 2 and by more than rule 3's margin (its CI wholly below "
            "−0.02) in Edge, square alone, γ = 1, token paid once (0.050 against 0.100), so every claim row of that "
            "setting reads **not testable here**; of the other 1 it ends above the walker in 1 (rule 2).") in lead
    # A control above the walker and one not told apart from it (a CI straddling the level) are counted apart.
    tied = Control("Random", False, 0.99, False, np.full((10, 100), 0.1) + np.linspace(-0.01, 0.01, 10)[:, None], 0.1)
    assert not tied.fails and control_lead([up, tied]).endswith(
        "ends below one uniformly random walker by more than rule 3's margin in no setting; of the other 2 it ends "
        "above the walker in 1 and is not told apart from it in 1 (rule 2).")


def test_a_control_fails_only_below_the_walker_by_more_than_rule_threes_margin() -> None:
    from analysis.gridworld import Control, claims_table, control_lead, single_agent_reading, single_agent_table
    from analysis.text import Report

    noise = np.linspace(-0.001, 0.001, 10)[:, None]

    def control(final: float, gamma: float, spread=noise) -> Control:
        return Control("Edge", False, gamma, False, np.full((10, 100), final) + spread, 0.1)

    # 0.015 below the walker (CI about [-0.0155, -0.0145]): below by rule 2, not by the margin; 0.025 below (CI wholly below
    # -0.02): fails; 0.02 below with a spread of ±0.005 (the CI straddles -0.02): not wholly below, so no failure.
    short, failed = control(0.085, 0.95), control(0.075, 0.99)
    straddling = control(0.080, 0.9, np.linspace(-0.005, 0.005, 10)[:, None])
    assert short.below_walker and short.vs_random[2] > -0.02 and not short.fails and short.short
    assert failed.below_walker and failed.vs_random[2] < -0.02 and failed.fails and not failed.short
    assert straddling.vs_random[1] < -0.02 < straddling.vs_random[2] and straddling.short and not straddling.fails
    rows = [("QUICR ends highest (rule: better) — s", "e", "**consistent**"),
            ("Local Q performs poorly (rule: 7) — s", "p", "**not consistent**")]
    s = grid_studies(quick=False)["grid_edge_40_square"]
    # Below by less than the margin: judged as usual, each row's evidence closed by the shortfall, printed without p.
    out = claims_table(Report(out=Path("unused"), quick=True), rows, s, "grid_edge_40", control=short)
    assert [r[2] for r in out] == ["**consistent**", "**not consistent**"]
    note = ("; the single-agent control of this setting ends below one random walker by less than rule 3's margin "
            "(lone Q − random walker = -0.015 [-0.015, -0.015], its CI not wholly below −0.02; 2.1), so the setting is "
            "judged as usual")
    assert [r[1] for r in out] == ["e" + note, "p" + note] and "p = " not in note
    # By more than the margin: not testable here.
    assert all(r[2] == "**not testable here**" for r in claims_table(Report(out=Path("unused"), quick=True), rows, s,
                                                                    "grid_edge_40", control=failed))
    lead = control_lead([failed, short])
    assert ("by more than rule 3's margin (its CI wholly below −0.02) in Edge, square alone, γ = 0.99, token paid once "
            "(0.075 against 0.100), so every claim row of that setting reads **not testable here**; of the other 1 it "
            "ends below it by less than rule 3's margin in 1 (Edge, square alone, γ = 0.95, token paid once: lone Q − "
            "random walker = -0.015 [-0.015, -0.015]) (rule 2). That setting is judged as usual, each of its rows "
            "noting the shortfall.") in lead
    text = single_agent_reading([failed, short])
    assert ("below the random walker by less than rule 3's margin (its CI not wholly below −0.02) in 1 setting (Edge, "
            "square alone, γ = 0.95, token paid once)") in text
    assert "A control below the walker by less than the margin (Edge, square alone, γ = 0.95, token paid once) does " \
           "not fail" in text
    table = single_agent_table([failed, short])
    assert list(table["fails (below the walker, CI wholly below −0.02): its setting's rows not testable"]) == [
        "yes", "no, below by less than the margin"]


def test_the_controls_cover_every_setting_judged_and_one_agent_pays_alike() -> None:
    from analysis.gridworld import CONTROL_SETTINGS, single_agent_controls

    assert {g for timed, g, literal in CONTROL_SETTINGS if not timed} == {1.0, *DISCOUNTS} >= set(SCALING_DISCOUNTS)
    assert (True, 1.0, False) in CONTROL_SETTINGS and (True, 1.0, True) in CONTROL_SETTINGS
    s = grid_studies(quick=True)["grid_edge_40"]
    once = GridProblem.build("edge", 4, 3, 4)
    literal = GridProblem(once.side, once.agents, once.horizon, once.values, "per_agent")
    controls = single_agent_controls({("Edge", False): once, ("Edge", True): literal}, s, seeds=2, episodes=30)
    assert set(controls) == {("Edge", t, g, lit) for t, g, lit in CONTROL_SETTINGS}
    assert all(c.performance.shape == (2, 30) for c in controls.values())
    # One agent never shares a token, so eq. 11 read literally pays as the default: the same runs bit for bit.
    assert np.array_equal(controls[("Edge", True, 1.0, True)].performance,
                          controls[("Edge", True, 1.0, False)].performance)


def test_the_own_start_count_is_computed() -> None:
    from analysis.gridworld import START_READING, changed, start_reading

    assert changed([("a", "x", "**consistent**"), ("b", "y", "**no verdict**")],
                   [("a", "x", "**consistent**"), ("b", "y", "**not consistent**")]) == 1
    text = start_reading([(0, 9), (2, 8), (1, 5)])
    assert text.startswith(START_READING) and text.endswith(
        "3 of the 22 claim rows of this section would get another verdict at the figure's budget (before rule 1's "
        "budget test and the not-testable guards), in 2 of its 3 claim tables.")


# --------------------------------------------------------------------------- QUICR removed for the whole episode


def test_every_study_read_for_quicr_is_run_again_with_quicr_episode_alone_and_nothing_else_changed() -> None:
    from analysis.gridworld import KEYS, WHOLE, WHOLE_LEARNER

    for quick in (False, True):
        specs = grid_studies(quick=quick)
        assert set(WHOLE) == {*KEYS, *LONG.values(), *SQUARE.values(), *LITERAL.values(), *DISCOUNTED.values(),
                              *DISCOUNTED_SCALING.values()}
        for base, key in WHOLE.items():
            s, whole = specs[base], specs[key]
            # The learner alone differs: the run seed, seeds, budget, sizes and options are the base study's, so a
            # trial's draws (the run seed's and the trial's) are the same and its runs pair with the base's by seed.
            assert whole.learning == dataclasses.replace(s.learning, algorithms=(WHOLE_LEARNER,))
            assert (whole.options, whole.drivers, whole.model) == (s.options, s.drivers, s.model)
            assert key == f"{base}_quicr_episode" and "quicr" in s.learning.algorithms
    assert grid_studies(quick=False)["grid_edge_40_quicr_episode"].learning.seeds == 30


def test_whole_episode_reads_the_base_study_with_quicrs_runs_replaced() -> None:
    from analysis.gridworld import whole_episode

    base = episodes_frame({"q": np.zeros((2, 3)), "quicr": np.ones((2, 3)), "dl": np.full((2, 3), 2.0)})
    whole = episodes_frame({"quicr_episode": np.full((2, 3), 5.0)})
    combined = whole_episode(base, whole)
    assert sorted(set(combined["algorithm"])) == ["dl", "q", "quicr"] and len(combined) == len(base)
    assert (combined[combined["algorithm"] == "quicr"]["performance"] == 5.0).all()
    assert combined[combined["algorithm"] != "quicr"].equals(base[base["algorithm"] != "quicr"].reset_index(drop=True))
    with pytest.raises(ValueError, match="do not cover"):
        whole_episode(base, episodes_frame({"quicr_episode": np.full((2, 2), 5.0)}))


def test_the_whole_episode_rows_are_the_quicr_rows_with_their_counterfactual_named() -> None:
    from analysis.gridworld import COUNTERFACTUAL, EPISODE_COUNTERFACTUAL, reads_quicr

    final = finals(q=0.281, local=0.779, quicr=0.853, dl=0.751)
    first = finals(q=0.26, local=0.28, quicr=0.27, dl=0.27)
    early = finals(q=0.2, local=0.3, quicr=0.35, dl=0.36)
    flat = (0.001, -0.001, 0.003, 0.5, 10)
    now = fig_claims("Edge", early, final, first, None, flat, 0.263, gain_gap=EVEN)
    whole = fig_claims("Edge", early, final, first, None, flat, 0.263, gain_gap=EVEN, counterfactual=EPISODE_COUNTERFACTUAL)
    assert [c[0] for c in whole] == [c[0].replace(COUNTERFACTUAL, EPISODE_COUNTERFACTUAL) for c in now]
    assert [c[1:] for c in whole] == [c[1:] for c in now]
    # The rows that read QUICR are exactly those that name its counterfactual; "Q eventually outperforms local Q"
    # reads Q and local Q only, so the whole-episode studies leave it to the base study's rows.
    assert [reads_quicr(c) for c in now] == [COUNTERFACTUAL in c[0] for c in now]
    assert [c[0].split(" (rule")[0] for c in now if not reads_quicr(c)] == ["Q eventually outperforms local Q"]
    assert reads_quicr(("x", "", "", frozenset({("quicr", 40), ("q", 40)}))) and not reads_quicr(
        ("x", "", "", frozenset({("local", 400)})))


def test_the_lead_puts_the_two_readings_of_the_counterfactual_side_by_side() -> None:
    from analysis.gridworld import COUNTERFACTUAL, EPISODE_COUNTERFACTUAL, WholeEpisodeRun, whole_episode_lead
    from analysis.verdicts import claims as gathered

    noise = np.linspace(-0.001, 0.001, 10)

    def row(sentence: str, counterfactual: str, word: str, marked: bool = False) -> tuple:
        return (f"{sentence} — state: step and square; {counterfactual}", "e", f"**{word}**", marked)

    ends, quick = "QUICR ends highest (rule: better)", "QUICR learns quickly (rule: better)"
    runs = [
        # Fig. 3: the whole-episode QUICR ends 0.05 below (paired, above the noise): "ends highest" changes.
        # Local Q at 0.83 (the best of the others) lies between the two: above the seed's, below the variant's QUICR.
        WholeEpisodeRun("Fig. 3 (Edge)", "(step, square)", ((40, 0.85 + noise, 0.80 + noise),),
                        [row(ends, COUNTERFACTUAL, "consistent"), row(quick, COUNTERFACTUAL, "consistent")],
                        [row(ends, EPISODE_COUNTERFACTUAL, "not consistent"),
                         row(quick, EPISODE_COUNTERFACTUAL, "consistent")],
                        ((40, {"q": 0.3 + noise, "local": 0.83 + noise, "dl": 0.75 + noise}),)),
        # The same figure in the seed's state: the two readings not told apart (the same finals), one word.
        WholeEpisodeRun("Fig. 3 (Edge)", "square alone", ((40, 0.25 + noise, 0.25 + noise[::-1]),),
                        [row(ends, COUNTERFACTUAL, "not consistent")],
                        [row(ends, EPISODE_COUNTERFACTUAL, "not consistent")]),
    ]
    text = "\n".join(whole_episode_lead(runs))
    assert text.startswith("**QUICR as the seed defines it: the agent removed for the whole episode.** In the seed's "
                           "r_t(s_t − s_{t,i} + c) agent i is moved to the absorbing state c, and the seed's Sec. 3.3: "
                           "the counterfactual \"should be independent of all the previous states\"")
    assert "This package's `quicr` is a variant: it removes agent i at the current step only" in text
    assert "| Fig. 3 (Edge) | (step, square) | 40 | 0.850 | 0.800 | -0.050 [-0.050, -0.050], p = 0.002 |" in text
    assert ("of these 2 (figure, setting, agents) cells QUICR's final under the seed's definition lies above its final "
            "under this package's variant in 0, below it in 1 (Fig. 3 (Edge), (step, square) at 40), and is not told "
            "apart from it in 1.") in text
    # The headline, computed: in the main runs QUICR under the seed's definition ends below local Q (0.80 against
    # 0.83), the variant's above it; each sentence's word under the seed's definition, the variant's where it differs.
    assert ("**What the seed's definition gives for the headline sentences.** In the main runs, state (step, square), "
            "with QUICR's agent removed for the whole episode as the seed defines it: Fig. 3 (Edge) at 40 agents: "
            "QUICR 0.800 against local Q's 0.830 (the best of the others), below it by rule 2 (QUICR − local Q = "
            "-0.030 [-0.030, -0.030] (p = 0.002, n = 10)); with this package's variant 0.850, above it. So, under the seed's "
            "definition, the seed's sentences on QUICR there read: Fig. 3 (Edge): QUICR ends highest: not consistent "
            "(this package's variant: consistent); Fig. 3 (Edge): QUICR learns quickly: consistent.") in text
    # The square-alone run has no rivals given and another setting: not in the headline.
    assert text.count("What the seed's definition gives") == 1 and "square alone at 40 agents" not in text
    assert ("| figure | the seed's sentence | (step, square) | square alone |\n|---|---|---|---|\n"
            f"| Fig. 3 (Edge) | {ends} | consistent → not consistent | not consistent |\n"
            f"| Fig. 3 (Edge) | {quick} | consistent | — |") in text
    assert ("Of the 3 verdicts judged both ways, 2 are the same under both counterfactuals and 1 changes: Fig. 3 "
            "(Edge), (step, square): QUICR ends highest: consistent → not consistent. With this package's variant "
            "(current step) these rows are 2 consistent, 1 not consistent; with the seed's definition (whole "
            "episode), 1 consistent, 2 not consistent.") in text
    assert gathered(text) == []  # not claim tables: the verdict table gathers the figures' rows once
    assert whole_episode_lead([]) == []


def test_the_reports_own_start_count_covers_every_claim_table_of_the_section() -> None:
    # The count printed with START_READING names every claim table and row of section 2 as the report prints them,
    # the whole-episode tables included (the referee's minor 1: it once missed those).
    report = Path(__file__).resolve().parents[2] / "analysis" / "REPORT.md"
    text = report.read_text(encoding="utf-8")
    if HEADING not in text:
        pytest.skip("the report has no grid-world section")
    section = text.split(HEADING, 1)[1].split("\n## ", 1)[0]
    lines = section.splitlines()
    starts = [i for i, line in enumerate(lines) if line.startswith("| seed's claim | measured here | verdict |")]
    rows = sum(next((j for j in range(i + 2, len(lines)) if not lines[j].startswith("|")), len(lines)) - i - 2
               for i in starts)
    printed = re.search(r"of the (\d+) claim rows of this section would get another verdict .* of its (\d+) claim "
                        r"tables\.", section)
    assert printed is not None and (int(printed.group(1)), int(printed.group(2))) == (rows, len(starts))


def test_rule_6_in_the_grid_world_reads_ten_times_q_on_the_normalised_gain() -> None:
    from analysis.gridworld import normalised_gain, ten_times_q

    start = finals(q=0.26, quicr=0.26)
    # Random agents at 0.263: QUICR 0.853 has gain 0.800, Q 0.300 has 0.050; 0.800 − 10 × 0.050 = +0.300 > 0.
    assert normalised_gain(np.array([0.853]), 0.263)[0] == pytest.approx(0.8, abs=1e-3)
    word, mark, text = ten_times_q(finals(q=0.2999, quicr=0.853), start, 0.263)
    assert word == "**consistent**" and mark == "" and "QUICR's normalised gain − 10 × Q's = +0.300 [" in text
    assert "Q learned (rule 6 counts a rival that has learned)" in text
    # Q at 0.40 has gain 0.186: ten times that is above QUICR's 0.800, not consistent.
    assert ten_times_q(finals(q=0.40, quicr=0.853), start, 0.263)[0] == "**not consistent**"
    # Q at the random level has not learned: it does not count, and with no rival counted there is no verdict.
    word, _, text = ten_times_q(finals(q=0.263, quicr=0.853), start, 0.263)
    assert word == NO_VERDICT and text.endswith("Q not counted, so no (size, rival) counts: no verdict")
    # QUICR below random agents has not learned: not consistent whatever the difference, as rule 2 says.
    word, mark, _ = ten_times_q(finals(q=0.2999, quicr=0.20), finals(q=0.26, quicr=0.26), 0.263)
    assert word == "**not consistent**" and mark.startswith("rule 2: QUICR has not learned")
