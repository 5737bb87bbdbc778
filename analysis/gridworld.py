"""The report's grid-world section (seed Sec. 4, Figs. 2-7), runnable on its own.

    python -m analysis --only gridworld           # full budgets; replaces the grid-world section of analysis/REPORT.md
    python -m analysis --only gridworld --quick   # minutes; into analysis/quick/REPORT.md

Studies are the shipped ``grid_*`` scenarios and the budget test of Figs. 4 and 7
(:data:`LONG`: local Q and QUICR at the largest size for :data:`LONG_FACTOR` times the
budget; quick mode shrinks them all). Every verdict follows the rule its claim names:
the report's rules 1-6 (``analysis/curves.py``; rule 1, ``curves.enough``: at least ten
seeds and the figure's budget, :data:`FIGURE_BUDGET`) or this section's rules 7-11
(:data:`SECTION_RULES`, printed at the top of the section). Two learners of one study share their
seeds' random streams, so they are compared seed by seed
(:func:`quicr_traffic.stats.paired_comparison`: bootstrap CI and sign-flip p, rule 2
asks for both); one learner at two sizes is compared by a 95 % Welch interval.
Every figure draws the learners' start level (their first :data:`START_EPISODES` episodes)
and the exact level of uniformly random agents (:func:`random_level`).
"""

from __future__ import annotations

import functools
import itertools
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from analysis import curves
from quicr_traffic import plots
from quicr_traffic import scenario as scenario_io
from quicr_traffic.gridworld import GridProblem, brute_force_optimum, step_outcome, transition_table
from quicr_traffic.learners import train_grid
from quicr_traffic.learners.rule import select_actions
from quicr_traffic.plots import LABELS
from analysis.canvas import pyplot as _pyplot
from analysis.outline import number as section_number, subtitle, title
from analysis.verdicts import SENSITIVITY, VARIANT, short_sentence
from quicr_traffic.scenario import DriversSection, Scenario, to_toml

HEADING = title("gridworld", "The grid world (seed Sec. 4, Figs. 2–7)")
KEYS = ("grid_edge_40", "grid_random_40", "grid_edge_scaling", "grid_random_scaling")
ALGORITHMS = ("q", "local", "quicr", "dl")
#: Fraction of episodes that make "early" (the seed's "at first") and "final".
EARLY, FINAL = 0.05, 0.10
#: The other early windows the rows on the first episodes are read at (a sensitivity of the window, printed in the
#: row; the verdict is :data:`EARLY`'s): half and twice it.
EARLY_SENSITIVITY = (0.025, 0.10)
#: Rule 1's episode budget of each figure's study, fixed here rather than read from the scenario files
#: (the seed gives no budget for Figs. 4 and 7; 2,000 is this project's choice, and tests pin the scenarios to it).
FIGURE_BUDGET = {"grid_edge_40": 10_000, "grid_random_40": 10_000, "grid_edge_scaling": 2_000,
                 "grid_random_scaling": 2_000}
#: Part 2.7's mechanism runs, (seeds, episodes, sampled episodes per seed), by ``quick``: 20 seeds, above the exact
#: test's 16, so that a p can reach the resampling floor; Fig. 3's budget.
MECHANISM_RUNS = {True: (3, 300, 10), False: (20, FIGURE_BUDGET["grid_edge_40"], 50)}
#: "Barely above random" (seed, Fig. 4): a final within this much of the uniformly random agents' level.
BARELY = 0.10
#: "Not strongly affected by scale" (seed, Figs. 4 and 7): at the largest size at least this share of the 40-agent final.
KEEPS = 0.80
#: Rule 9's line moved, as a sensitivity printed in its row (the rule's line stays :data:`KEEPS`).
KEEPS_LINES = (0.7, KEEPS, 0.9)
#: Rule 9's bootstrap: resamples, and the seed of the generator each call makes (so a ratio's CI is reproducible).
RATIO_RESAMPLES, RATIO_SEED = 10_000, 9
#: The start level: each learner's mean over its first START_EPISODES episodes, a fixed count (not a share of the
#: budget), so that the level of one problem is the same at 2,000 and at 4,000 episodes.
START_EPISODES = curves.GRID_START_EPISODES
#: Episodes per seed replayed with final Q-tables to count tokens first observed by several agents at once.
REPLAY_EPISODES = 50


#: The 40-agent study of each scaling figure: the same problem as its smallest size, run longer.
SMALL = {"grid_edge_scaling": "grid_edge_40", "grid_random_scaling": "grid_random_40"}
#: The budget test of Figs. 4 and 7 (is QUICR's fall with scale under-training?): local Q and QUICR at the
#: largest size, LONG_FACTOR times the figures' episode budget, as many seeds as the scaling study. A figure
#: left out of it gets the still-rising test only (``budget_test`` says what its long runs would cost).
LONG = {"grid_edge_scaling": "grid_edge_400_long", "grid_random_scaling": "grid_random_400_long"}
#: Figs. 3, 6, 4 and 7 again with the seed's state, the square alone (``[grid] observe_time = false``), each at
#: its figure's budget.
SQUARE = {"grid_edge_40": "grid_edge_40_square", "grid_random_40": "grid_random_40_square",
          "grid_edge_scaling": "grid_edge_scaling_square", "grid_random_scaling": "grid_random_scaling_square"}
#: Appended to every claim of the section: the state its learners see (the seed's is the square alone).
STATE = "state: step and square"
#: How the claims of those runs name their state.
SQUARE_STATE = "state: the square alone (the seed's)"
#: The seed's Sec. 3.3 on the counterfactual state, quoted where the section says whose definition is whose.
SEED_COUNTERFACTUAL = ("the seed's Sec. 3.3: the counterfactual \"should be independent of all the previous states\", "
                       "and \"(s_t − s_{t,i} + c) is independent of the actions of agent i, since it is formed by "
                       "moving agent i to the absorbing state c from which it cannot emerge\"")
#: Appended to the setting of every claim row that reads QUICR: its counterfactual (:data:`GRID_NOTE`). The package's
#: ``quicr`` removes the agent at the current step only, keeping the tokens it observed before: this package's
#: variant, whose counterfactual state depends on the agent's past actions, which the seed's definition rules out.
COUNTERFACTUAL = ("QUICR's counterfactual: the agent removed at the current step only (this package's variant, "
                  "not the seed's definition)")
#: The same for the rows that read the :data:`WHOLE` studies (``quicr_episode``): the seed's definition (Sec. 3.3).
#: Keeps analysis.verdicts.WHOLE_EPISODE ("the agent removed for the whole episode"), by which it places the rows.
EPISODE_COUNTERFACTUAL = ("QUICR's counterfactual: the agent removed for the whole episode (the seed's definition, "
                          "Sec. 3.3)")


def reads_quicr(row: tuple) -> bool:
    """Whether a claim row (claim, text, verdict, the learners or (learner, size) pairs it reads) reads QUICR: the
    rows that name QUICR's counterfactual, and the only ones the :data:`WHOLE` studies judge again."""
    return any((r[0] if isinstance(r, tuple) else r) == "quicr" for r in row[3])


#: Figs. 3 and 6 again with eq. 11 read literally (``[grid] token_pay = "per_agent"``: a token pays once per agent
#: on it), the learners' state and the budget of the main runs.
LITERAL = {"grid_edge_40": "grid_edge_40_eq11", "grid_random_40": "grid_random_40_eq11"}
#: How the claims of those runs name their token rule (and the state they share with the main runs).
LITERAL_STATE = "token pay: eq. 11 read literally, once per agent on the token; state: step and square"
#: The square-alone studies of Figs. 3 and 6 again with a discount ``gamma < 1`` (``[grid] discount``, which the seed's
#: footnote 2 allows), each at its figure's budget and seeds: does the square alone fail with undiscounted TD(0) only?
#: One sensitivity over gamma, not one verdict setting per gamma (:data:`GAMMA_MARK`). (figure key, gamma) -> study key.
DISCOUNTS = (0.8, 0.9, 0.95, 0.99)
DISCOUNTED = {(key, g): f"{SQUARE[key]}_discount{round(g * 100):03d}" for key in ("grid_edge_40", "grid_random_40")
              for g in DISCOUNTS}
#: The discounts Figs. 4 and 7 run at: fewer than at 40 agents, since a scaling study costs some ten times as much.
SCALING_DISCOUNTS = (0.9, 0.95)
#: Figs. 4 and 7 with the square alone and those discounts, each at its figure's budget, sizes and seeds (the
#: square-alone scaling studies of :data:`SQUARE` with ``[grid] discount``). (figure key, gamma) -> study key.
DISCOUNTED_SCALING = {(key, g): f"{SQUARE[key]}_discount{round(g * 100):03d}"
                      for key in ("grid_edge_scaling", "grid_random_scaling") for g in SCALING_DISCOUNTS}


#: In the claim of every row with a discount (:func:`discounted_state`): the rows of one figure and seed sentence at
#: the several discounts are one γ sensitivity, to be counted once, not one verdict setting per γ (the lead's table
#: gives the sentence's word across the discounts, :func:`across_gammas`).
GAMMA_MARK = "γ sensitivity"


#: QUICR with the agent in the absorbing state for the whole episode (the learner ``quicr_episode``, the seed's
#: definition of r_t(s_t − s_{t,i} + c), Sec. 3.3): every study whose rows read QUICR, and the budget test's long runs, again with
#: that learner alone, every other option, seed and budget unchanged. A trial's random stream derives from the run seed
#: and the trial alone, whatever the learner, so these runs share each seed's draws with the base study's learners, and
#: the base study read with QUICR's runs replaced by these is the study with the whole-episode counterfactual
#: (:func:`whole_episode`). Base study key -> study key.
WHOLE = {key: f"{key}_quicr_episode" for key in (*KEYS, *LONG.values(), *SQUARE.values(), *LITERAL.values(),
                                                   *DISCOUNTED.values(), *DISCOUNTED_SCALING.values())}
#: The learner of the :data:`WHOLE` studies.
WHOLE_LEARNER = "quicr_episode"


def discounted_state(gamma: float) -> str:
    """How the claims of a square-alone study with discount ``gamma`` (:data:`DISCOUNTED`) name their state: the
    seed's state, the discount and :data:`GAMMA_MARK`, so that the verdict table counts them apart from the
    undiscounted rows, and the discounts of one sentence once."""
    return f"{SQUARE_STATE}, discount γ = {gamma:g} ({GAMMA_MARK})"


LONG_ALGORITHMS = ("local", "quicr")
#: The scaling figures' long runs are this many times their budget. A long run decides only where it has settled
#: (:func:`rule1_budget`; elsewhere the Scope's extended re-read does); at 2x local Q and QUICR at 400 agents still
#: rise by some +0.1 over their second half, and 4x would cost this machine over half an hour per figure.
LONG_FACTOR = 2
#: Figs. 3 and 6 again, every learner, the same seeds, for LONG_FACTOR_40 times their budget (their first episodes
#: are the figures' runs bit for bit): rule 1's long runs at 40 agents. (figure key) -> study key.
LONG_40 = {"grid_edge_40": "grid_edge_40_long", "grid_random_40": "grid_random_40_long"}
LONG_FACTOR_40 = 2
#: The rules of this section's claims, numbered on from the report's rules 1-6 (analysis/curves.py):
#: (number, the seed's words they decide, where the seed says them, the rule). Each claim row names its rule.
SECTION_RULES = (
    (7, "performs poorly", "Figs. 3 and 6, local Q and Q",
     ("the seed's sentence has two parts, \"perform poorly and only achieve a highly suboptimal solution\", and the "
      "seed itself explains poor performance (Fig. 4) as \"barely above random\". So two parts, each printed in the "
      "row with whether it holds. (a) *below the others*: each other learner but the one the claim excepts, minus "
      "the learner, is above 0 by the Scope's rule 2 (the *better* test at the top, three ways: an undecided difference "
      "is taken both ways); (a) holds *in part* when that "
      "is so against the best of them (the highest mean final) but not against each, which every learner but the "
      "best does, so the row prints it but it is no support. (b) *poor against random*: the learner's final is at most "
      f"+{BARELY:g} above random agents', the 95 % bootstrap CI of its final minus their exact level lying below "
      f"+{BARELY:g}, as in rule 8 and by the one reading of \"below random\" the two rules share: the seed's \"barely "
      "above random\" is its description of poor performance, so a final below random (its CI below 0) is poorer "
      f"still and meets (b) here and rule 8's line there; a CI at or above +{BARELY:g} fails it, one straddling "
      f"+{BARELY:g} leaves it undecided. **consistent** when (a) holds in full and (b) holds; **partly consistent** "
      "when one of them holds in full; **not consistent** otherwise.")),
    (8, "barely above random", "Fig. 4, Q and local Q",
     (f"at every size, the learner's final is at most +{BARELY:g} above uniformly random agents': the 95 % bootstrap "
      f"CI (over seeds) of its final minus their exact level lies below +{BARELY:g}. This is rule 7's part (b) at "
      "each size, by the one reading of \"below random\" the two rules share (rule 7 states it): a size where the "
      "CI lies below 0 meets the line, and the row names it as below random. A size fails when the CI lies at or "
      f"above +{BARELY:g}, and is undecided there (not told apart) when it straddles +{BARELY:g}. A learner meets "
      "the rule when every size meets it, and fails it when some size fails. A claim on two learners is "
      "**consistent** when both meet the rule, **partly consistent** when one does and the other fails, **not "
      "consistent** when neither does; an undecided learner is taken both ways (above).")),
    (9, "holds up with many agents",
     ("Fig. 4: \"achieves high performance even with many agents\"; Fig. 7: \"is not strongly affected by the size of "
     "the problem\""),
     ("QUICR's final at the largest size over its final at 40 agents, with a 95 % bootstrap CI (the two sizes are "
      f"different runs, so each size's seeds are resampled independently; {RATIO_RESAMPLES:,} resamples, a fixed "
      f"generator seed), read with whether QUICR has *learned* at the largest size (the test at the top: above "
      "uniformly random agents and above its own start; a level kept below random agents' is not \"high "
      f"performance\"): **consistent** when the CI lies above {KEEPS:g} and QUICR has learned there, **not "
      f"consistent** when the CI lies below {KEEPS:g} or the data say QUICR has not learned there (its final "
      f"significantly below either), **partly consistent** when the CI contains {KEEPS:g} and QUICR has learned; "
      f"where QUICR's learned test cannot decide, **no verdict** (degenerate, the Scope's rule 2) unless the CI lies "
      f"below {KEEPS:g}. The verdict is at the figure's budget, under rule 1 (where QUICR is still rising at 40 or "
      f"at the largest size and the long runs, both sizes at {LONG_FACTOR:g}× that budget, cover it, the row is read "
      "on the long finals, and where QUICR is still rising at their own end it keeps that verdict only where the "
      "Scope's re-read of the long finals gives the same; without long runs it keeps its verdict where the Scope's "
      "re-read at the budget gives the same; elsewhere no verdict); the long runs' ratio is printed in the row's "
      "evidence, and so is the verdict at the lines " + ", ".join(f"{line:g}" for line in KEEPS_LINES)
      + f", a sensitivity of the line ({KEEPS:g} decides). The ratio is of "
      f"performances over the normaliser, an upper bound ({section_number('gridworld', 1)} says at which study sizes it "
      "is the total token value), not over the optimum: the bound's slack against the optimum at the largest size is not computed, and where it exceeds the "
      "slack at 40 agents the ratio lies below the same ratio of shares of the optimum, so the verdict against the "
      f"{KEEPS:g} line can be biased downward.")),
    (10, "at every size", "Figs. 4 and 7, QUICR outperforms local Q and Q",
     ("at each size, QUICR is *better* than local Q and than Q by the test at the top (difference above 0 by the "
      "Scope's rule 2, QUICR above random agents and above its own start there), and a rival is better than "
      "QUICR by the same test: **consistent** when QUICR is better than both at every size, **not consistent** when "
      "a rival is better than QUICR at some size or QUICR is better than both at no size, **partly consistent** "
      "when QUICR is better than both at some sizes and no rival is better at any.")),
    (11, "stagnates", "Figs. 3 and 6, DL below QUICR",
     ("QUICR is *better* than DL on the finals by the test at the top; DL has *learned* by the same test (above "
      "uniformly random agents and above its own start: the seed's \"reach a lower performing solution\"); and DL "
      "is flat, by two tests on its gain over the second half of the budget (the statistic of rule 1's budget test "
      "printed above the table; the long runs' where they decide): that gain has a 95 % CI inside "
      f"±{curves.MARGIN:g} (rule 3's margin; outside it when the CI lies at or beyond +{curves.MARGIN:g} or "
      f"−{curves.MARGIN:g}, undecided when it straddles one), and it does not exceed QUICR's: DL's gain minus QUICR's "
      "over the same half, paired over seeds, is not above 0 by rule 2 (above 0, DL still gains on QUICR and is not "
      "flat beside it, however small its gain; a difference not shown above 0 meets the test, since two flat "
      "learners differ by about 0). **consistent** when all three hold, **partly consistent** when QUICR is better "
      "but one of the other two fails, **not consistent** when QUICR is not better.")),
)


#: The report's rule 12 ("falls with drivers") as the scaling claims on Q and local Q read it, printed with the rules.
RULE12_HERE = (
    "**Rule 12 here** (Figs. 4 and 7: \"Q deteriorates\", \"local Q also scales poorly\"): the report's rule 12 on "
    "the normalised gain (final − random)/(1 − random) at 40 and at the largest size, with the raw finals and the "
    "random agents' levels printed beside it. Where the learner ends below uniformly random agents (rule 2) at either "
    "size, the normalised gain alone does not decide: **consistent** when it and the raw final (Welch, 40 minus the "
    "largest size) both fall, **not consistent** when neither does, **partly consistent** when one does."
)


#: Rule 1 as this section applies it: the Scope's rule 1 on the budget, with its long runs (:class:`Settling`,
#: :func:`rule1_budget`). Printed with the rules at the top.
RULE1_BUDGET = (
    "**Rule 1 here is the Scope's rule 1, with the early-window exemption and the long runs** (`Settling` and "
    "`rule1_budget` in `analysis/gridworld.py`, one function for Figs. 3, 6, 4 and 7). A learner is *still rising* "
    f"at a size when its final minus its final at half the budget (each seed's mean over the last {FINAL:.0%} of the "
    f"episodes minus its mean over the {FINAL:.0%} that ends at half the budget, paired over seeds) has a 95 % CI "
    f"above +{curves.MARGIN:g}, rule 3's margin. A verdict that reads no still-rising learner stands. A row read on "
    f"the first episodes (\"learns quickly\", \"faster at first\": the first {EARLY:.0%} of episodes) reads a "
    "curve's speed, which more budget does not move: as the Scope's rules on a curve's shape and speed, it is not "
    "re-read, and keeps its verdict (its evidence names the still-rising learners). A verdict on the finals that "
    "reads a still-rising learner at a size is read on the long runs where they cover every such learner (a no "
    "verdict at the budget too: more data may decide it; long runs: "
    f"in Figs. 4 and 7, local Q and QUICR at the largest size for {LONG_FACTOR:g}× the budget, and every learner at "
    f"40 agents read at that budget from the 40-agent study; in Figs. 3 and 6, every learner for {LONG_FACTOR_40:g}× "
    "the budget, in the main runs only; they continue the same runs, their first episodes these runs bit for bit): "
    "the verdict is read on the long finals, the furthest data there is (a learner the row reads that has no long "
    "run there, then not still rising, is read at the figure's budget beside them, paired by seed: its level has "
    "settled by the same test). Where no learner the row reads is still "
    "rising at the long runs' own end (by the same test), that verdict decides. Where one is, the Scope's re-read is "
    "applied to the long runs: the row is read again with each such learner's long finals raised by its own "
    "second-half gain in the long runs once more (another half of the long budget at their last half's pace; "
    "`Settling.extended`); where the two agree the row keeps the long finals' verdict, and says so, and where they "
    "differ it is **no verdict**, its evidence opened by \"unconverged\" and both words. A row that reads a "
    "still-rising learner with no long run is read by the Scope's re-read at the figure's budget: the verdict is read "
    "again with each still-rising learner's per-seed finals raised by its own second-half gain once more; where that "
    "gives the same verdict the row keeps it, and says so, and where it gives another the row is **no verdict**, "
    "its evidence opened by \"unconverged\" and both words. "
    "Rule 10's **not consistent** is decided by any one size where a rival is better than QUICR, so that row reads "
    "the pairs of those sizes alone: the other sizes cannot undo it. Each claim table has the gains of its study "
    "above it."
)
#: The one test of every claim that a learner is better than another or has learned (:func:`better`,
#: :func:`learned`). Printed with the rules at the top of the section.
BETTER_RULE = (
    "**Better, and learned: one test for every such claim** (`better` and `learned` in `analysis/gridworld.py`). A "
    "claim that a learner does better than another (ends above it, outperforms it, learns faster or more quickly, "
    "leaves it stagnating below) holds against that rival only when (i) the paired difference learner − rival "
    f"(finals; the first {EARLY:.0%} of episodes for \"quickly\" and \"faster at first\") is above 0 by the Scope's "
    f"rule 2: its 95 % CI lies above 0, with the sign-flip p below {curves.ALPHA:g}, the one test of \"A ends above "
    "B\" in every section of the report; and (ii) the learner has *learned*: its final lies above the "
    "exact level of uniformly random agents and above its own start (each seed's mean over its first "
    f"{START_EPISODES} episodes), both by rule 2, paired over seeds. The row prints all three, and beside a "
    f"difference above 0 whether its CI also lies above rule 3's margin, +{curves.MARGIN:g}: a description of its "
    "size, not a second test. Rule 2 has the Scope's three outcomes (`better_outcome`): the difference *holds* "
    "(above 0 as just said), is *contradicted* (below 0 by the same test the other way: its CI below 0, p below "
    f"{curves.ALPHA:g}), or is *undecided* (neither: \"not shown above or below 0\"), and an undecided difference is "
    "taken both ways, as every test that cannot decide (below). The "
    "learned test of the learner a row favours is the Scope's rule 2 "
    "(`favour`): the row is **not consistent** when the data say that learner has not learned (its final "
    "significantly below the random level or its own start), **no verdict** (degenerate) when the test cannot "
    "decide unless the row's own comparison is significantly against the sentence, and otherwise decided by the "
    "row's rule. A rival's *better* (rule 10's \"a rival is better than QUICR\") asks that the rival has learned. "
    "Rules 7 (\"performs poorly\"), 8 and 12 are claims on poor performance and keep their own tests."
)
#: How a row's verdict treats a test whose CI lies on its line (:func:`decide`). Printed with the rules at the top.
UNDECIDED_RULE = (
    "**A test that cannot decide decides nothing** (`decide` in `analysis/gridworld.py`). A test "
    f"read against a line (rule 2's 0 for *better*; rule 3's margin ±{curves.MARGIN:g} for rule 11's flatness; "
    f"rules 7's and 8's +{BARELY:g}) holds when its CI lies on the claimed side, fails when the CI lies on the "
    "other side (the data contradict it), and is *undecided* when the CI straddles the line. A row's verdict is "
    "computed with every undecided test taken both ways: it stands when they give the same word. When they give two "
    "words, neighbouring ones (consistent or partly consistent; partly consistent or not consistent) included, the "
    "row gets **no verdict**, as the Scope's no verdict reads a CI that straddles its rule's line, and names the "
    "undecided test and the words it leaves open (the report's Definitions: **not consistent** only where the data "
    "contradict the seed's sentence, **partly consistent** only where they show the part it holds). A number within "
    f"{curves.NEAR_LINE:g} of ±{curves.MARGIN:g} prints with 4 decimals, as in rule 3, so that its side shows. "
    "Rule 2's tests, *better* and the learned test, have the Scope's three outcomes (above)."
)
#: The two guards that set a setting's claim rows aside as not testable (:class:`Control`, :func:`untestable`), as
#: rule 4 is not testable where no learner rises. Printed with the rules at the top.
NOT_TESTABLE_RULE = (
    "**Not testable here: two guards, each applied per setting** (a figure's tokens, the learners' state, the token "
    "pay and the discount; `Control` and `untestable` in `analysis/gridworld.py`). (i) *The single-agent control "
    f"fails.* Every setting judged has its control ({section_number('gridworld', 1)}): a lone Q-learner with the "
    "setting's tokens, state, discount and token pay, where Q's, local Q's and QUICR's rewards are the same. It "
    "*fails* where its final lies below one uniformly random walker's level by rule 2 (paired over seeds) and by more "
    f"than rule 3's margin: the 95 % CI of its final minus the walker's level lies wholly below −{curves.MARGIN:g}. "
    "The margin: the guard sets a whole setting aside, so it asks for a failure of practical "
    "size, not a shortfall of a few hundredths whose CI reaches inside rule 3's equivalence margin "
    f"(±{curves.MARGIN:g}). A control below the walker "
    "by less than the margin does not fail: its setting is judged as usual, and each of its claim rows (and the "
    "section's lead) notes the shortfall. Where the control fails, Q-learning "
    "ends below random on the setting's problem with no other agent and no multiagent reward in it, and every "
    "claim row of the setting "
    "(at every size, with either counterfactual, whatever its rule) reads **not testable here** in place of a "
    "verdict: its comparisons and levels measure that failure, not the seed's sentences. (ii) *No learner has "
    "learned.* Where the control does not fail but every learner's final (at every size) lies significantly below "
    "the uniformly random agents' level or its own start by rule 2, a claim row that favours a learner (the *better* "
    "rows, rules 6, 9, 10 and 11) reads **not testable here**, as rule 4 does where no learner rises: such a setting "
    "measures a failure of every learner at once, not how one compares with its rivals; the rows that claim poor "
    "performance (rules 7, 8 and 12) and the signature row keep their tests there. Either way the row keeps its "
    "numbers, its evidence opened by the mark and the reason (the control's figures, or the learners'). Where the "
    "control does not fail and some learner has learned, the setting is judged by the rules as stated."
)


def long_study(s: Scenario, episodes: int) -> Scenario:
    """The scaling study ``s`` at its largest size only, local Q and QUICR, for ``episodes`` episodes."""
    return replace(s, name=f"{s.name}-{max(s.drivers.count)}-long", drivers=DriversSection((max(s.drivers.count),)),
                   learning=replace(s.learning, algorithms=LONG_ALGORITHMS, episodes=episodes))


def grid_studies(quick: bool) -> dict[str, Scenario]:
    """The grid-world studies by key: the shipped scenarios and the budget test, shrunk in quick mode."""
    specs = {key: scenario_io.builtin(key) for key in KEYS}
    if quick:
        small = {}
        for key, s in specs.items():
            scaling = "scaling" in key
            s = replace(s, learning=replace(s.learning, seeds=2 if scaling else 3, episodes=200 if scaling else 400))
            small[key] = replace(s, drivers=DriversSection((40, 100))) if scaling else s
        specs = small
    for key, long_key in LONG.items():
        s = specs[key]
        specs[long_key] = long_study(s, int(LONG_FACTOR * s.learning.episodes))
    for key, long_key in LONG_40.items():
        s = specs[key]
        specs[long_key] = replace(s, name=f"{s.name}-long",
                                  learning=replace(s.learning, episodes=LONG_FACTOR_40 * s.learning.episodes))
    for key, square_key in SQUARE.items():
        s = specs[key]
        specs[square_key] = replace(s, name=f"{s.name}-square", options=replace(s.options, observe_time=False))
    for key, literal_key in LITERAL.items():
        s = specs[key]
        specs[literal_key] = replace(s, name=f"{s.name}-eq11", options=replace(s.options, token_pay="per_agent"))
    for (key, gamma), discounted_key in {**DISCOUNTED, **DISCOUNTED_SCALING}.items():
        s = specs[key]
        specs[discounted_key] = replace(s, name=f"{s.name}-square-discount{round(gamma * 100):03d}",
                                        options=replace(s.options, observe_time=False, discount=gamma))
    for key, whole_key in WHOLE.items():
        s = specs[key]
        specs[whole_key] = replace(s, name=f"{s.name}-quicr-episode",
                                   learning=replace(s.learning, algorithms=(WHOLE_LEARNER,)))
    return specs


def whole_episode(base: pd.DataFrame, whole: pd.DataFrame) -> pd.DataFrame:
    """The study ``base`` read with QUICR's counterfactual for the whole episode: its episode rows with QUICR's runs
    replaced by the ``quicr_episode`` runs of its :data:`WHOLE` study ``whole``, labelled ``quicr``, so that every
    claim function of the section reads them as QUICR and pairs them with the same seeds' rivals.

    Raises:
        ValueError: the two studies do not cover the same (agents, seed, episode) rows.
    """
    mine = whole[whole["algorithm"] == WHOLE_LEARNER]
    theirs = base[base["algorithm"] == "quicr"]
    keys = ["drivers", "seed", "episode"]
    if len(mine) != len(theirs) or not mine[keys].sort_values(keys).reset_index(drop=True).equals(
            theirs[keys].sort_values(keys).reset_index(drop=True)):
        raise ValueError(f"the {WHOLE_LEARNER} runs ({len(mine)} rows) do not cover the base study's QUICR runs "
                         f"({len(theirs)} rows) episode for episode")
    return pd.concat([base[base["algorithm"] != "quicr"], mine.assign(algorithm="quicr")], ignore_index=True)


# --------------------------------------------------------------------------- statistics


def per_seed(episodes: pd.DataFrame, algorithm: str, start: float, stop: float, drivers: int | None = None) -> np.ndarray:
    """Each seed's mean performance over the fraction ``[start, stop)`` of the episodes."""
    rows = episodes[episodes["algorithm"] == algorithm]
    if drivers is not None:
        rows = rows[rows["drivers"] == drivers]
    n = int(rows["episode"].max()) + 1
    lo, hi = int(start * n), max(int(start * n) + 1, int(stop * n))
    window = rows[(rows["episode"] >= lo) & (rows["episode"] < hi)]
    return window.groupby("seed")["performance"].mean().to_numpy()


def welch_ci(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    """Mean of ``a`` minus mean of ``b`` and its 95 % Welch interval."""
    diff = float(a.mean() - b.mean())
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    se = math.sqrt(va + vb)
    if se == 0:
        return diff, diff, diff
    dof = (va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1))
    half = t975(dof) * se
    return diff, diff - half, diff + half


def t975(dof: float) -> float:
    """The 97.5 % quantile of Student's t, by its Cornish-Fisher expansion (within 0.2 % for dof >= 3)."""
    z = 1.959963984540054
    return (z + (z**3 + z) / (4 * dof) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * dof**2)
            + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * dof**3))


def paired(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float, float, int]:
    """``a − b`` over paired seeds: (difference, CI low, CI high, sign-flip p, n) (:func:`curves.compare`)."""
    c = curves.compare(a, b)
    return c.difference, c.ci[0], c.ci[1], c.p_value, c.n


#: The lines a difference's CI is read against by rule 3's margin (the *better* test, rule 11's flatness, rule 1's
#: still-rising test): a number within ``curves.NEAR_LINE`` of one prints with 4 decimals, as rule 3's do.
MARGIN_LINES = (curves.MARGIN, -curves.MARGIN)


def number(value: float, lines: tuple[float, ...] = MARGIN_LINES) -> str:
    """``value`` signed, to 3 decimals, or to 4 when it lies within ``curves.NEAR_LINE`` of one of ``lines`` (so that
    the side of the line it falls on shows: 0.0196 and 0.0204 both print "0.020" at 3)."""
    near = any(abs(value - line) < curves.NEAR_LINE for line in lines)
    return f"{value:+.{4 if near else 3}f}"


def ci_text(name_a: str, name_b: str, ci: tuple, lines: tuple[float, ...] = MARGIN_LINES) -> str:
    """A difference and its interval; paired ones (:func:`paired`) also give p and n. A number near one of ``lines``
    gets a fourth decimal (:func:`number`)."""
    diff, lo, hi = ci[:3]
    text = f"{name_a} − {name_b} = {number(diff, lines)} [{number(lo, lines)}, {number(hi, lines)}]"
    return text + (f" (p = {ci[3]:.2g}, n = {ci[4]})" if len(ci) == 5 else "")


def diff_text(ci: tuple) -> str:
    """A :func:`paired` difference in short: ``+0.094 [+0.088, +0.100], p = 0.002``."""
    return f"{number(ci[0])} [{number(ci[1])}, {number(ci[2])}], p = {ci[3]:.2g}"


def above(ci: tuple) -> bool:
    """Rule 2 on a :func:`paired` tuple (interval above 0 and sign-flip p < 0.05); a Welch tuple: interval above 0."""
    return ci[1] > 0 and (len(ci) < 5 or ci[3] < curves.ALPHA)


def below(ci: tuple) -> bool:
    """:func:`above` for ``b − a``: the interval lies below 0 (and p < 0.05 when paired)."""
    return ci[2] < 0 and (len(ci) < 5 or ci[3] < curves.ALPHA)


def flat(ci: tuple) -> bool:
    """Rule 3 on a difference: its CI lies inside ±``curves.MARGIN``."""
    return -curves.MARGIN < ci[1] and ci[2] < curves.MARGIN


#: The outcome of a test read against a line: True (it holds), False (the data contradict it), None (undecided: the
#: CI straddles the line, so the test cannot decide; :func:`decide` turns that into a bound or **no verdict**).
Outcome = bool | None


def flat_outcome(ci: tuple) -> Outcome:
    """:func:`flat` three ways: True when the CI lies inside ±MARGIN; False when it lies entirely outside (at or above
    +MARGIN, or at or below −MARGIN); None when it straddles +MARGIN or −MARGIN."""
    if flat(ci):
        return True
    return False if ci[1] >= curves.MARGIN or ci[2] <= -curves.MARGIN else None


def better_outcome(diff: tuple) -> Outcome:
    """The Scope's rule 2 three ways on a :func:`paired` difference learner − rival (:data:`BETTER_RULE`): True when
    it is above 0 (:func:`above`), False when it is below 0 by the same test the other way (:func:`below`: the data
    contradict "better"), None when neither (undecided: :func:`decide` takes it both ways)."""
    return True if above(diff) else False if below(diff) else None


def above_text(diff: tuple) -> str:
    """How a :func:`paired` difference stands by the Scope's rule 2 (:func:`better_outcome`), for a row, with whether
    its CI also clears rule 3's margin where it is above 0: a description printed beside the test, not a second
    test. A difference not above 0 says "not shown above 0", so that the verdict table reads no p of it as one a
    verdict that asserts rests on."""
    outcome = better_outcome(diff)
    if outcome is None:
        return "not shown above or below 0 by rule 2: undecided"
    if outcome is False:
        return "below 0 by rule 2: contradicted, not shown above 0"
    return "above 0 by rule 2, " + (f"its CI above +{curves.MARGIN:g} too" if diff[1] > curves.MARGIN else
                                    f"its CI not clear of +{curves.MARGIN:g}")


def every(*outcomes: Outcome) -> Outcome:
    """The conjunction of outcomes: False when one is False, True when all are True, None otherwise."""
    if any(o is False for o in outcomes):
        return False
    return True if all(o is True for o in outcomes) else None


#: The verdict words of the rules in order of the support they give the seed's sentence, most first.
GRADES = tuple(curves.word(ok, partly) for ok, partly in ((True, False), (False, True), (False, False)))


def decide(rule, outcomes: dict[str, Outcome]) -> tuple[str, str]:
    """A rule's verdict from the outcomes of its tests, some of which may be undecided (None).

    ``rule`` maps a dict of decided outcomes (the same keys, each True or False) to a verdict word. It is computed
    with every undecided test taken both ways: the verdict stands when every way gives the same word, and it is
    **no verdict** when they give two words, neighbouring ones included (the Scope's no verdict: a CI that straddles
    the line its rule draws, where either side would give a different word). Returns (verdict, text): the text is
    empty when the verdict stands, else it names the undecided tests (the keys) and the words they leave open.
    """
    undecided = [k for k, v in outcomes.items() if v is None]
    words: list[str] = []
    for values in itertools.product((True, False), repeat=len(undecided)):
        word = rule({**outcomes, **dict(zip(undecided, values))})
        if word not in words:
            words.append(word)
    if len(words) == 1:
        return words[0], ""
    keys = f"{', '.join(undecided)} (a CI on its line) leave{'s' if len(undecided) == 1 else ''}"
    left = " or ".join(w.strip("*") for w in sorted(words, key=GRADES.index))
    return curves.NO_VERDICT, f"not decided: {keys} {left} open, so no verdict"


def learned(name: str, final: np.ndarray, start: np.ndarray | None, level: float) -> tuple[bool, str]:
    """Has learner ``name`` learned (:data:`BETTER_RULE`)? Its per-seed ``final`` above ``level`` (uniformly random
    agents) and above its own ``start`` (:func:`first_episodes`, the same seeds), both by rule 2; ``start`` None
    reads the random level alone, as the Scope's rule 2 does (:data:`START_READING`). Returns (whether, the
    differences as text)."""
    vs_random = _above_level(final, level)
    if start is None:
        return above(vs_random), ci_text(name, "random agents", vs_random)
    vs_start = paired(final, start)
    return above(vs_random) and above(vs_start), (f"{ci_text(name, 'random agents', vs_random)}; "
                                                  f"{ci_text(f'{name} final', 'its start', vs_start)}")


def learned_status(final: np.ndarray, start: np.ndarray | None, level: float) -> Outcome:
    """The Scope's rule 2 on a learner (``curves.Learned.decided``, with this section's own paired tests of
    :func:`learned`): True when its final lies above ``level`` and above its own ``start``, False when the data say
    it has not learned (its final significantly below ``level`` or below its start), None when the test cannot
    decide (a CI straddling 0). ``start`` None reads ``level`` alone."""
    tests = [_above_level(final, level)] + ([] if start is None else [paired(final, start)])
    if all(above(t) for t in tests):
        return True
    return False if any(below(t) for t in tests) else None


#: The words of :func:`learned_status`, as a row prints them.
STATUS = {True: "learned", False: "not learned: below", None: "cannot decide"}
#: The mark that opens the evidence of a degenerate row (:data:`DEGENERATE`).
DEGENERATE_MARK = curves.DEGENERATE
#: The verdict word "not consistent".
NOT_CONSISTENT = curves.word(False)


def favour(word: str, status: dict[str, Outcome], contradicted: bool) -> tuple[str, str]:
    """The Scope's rule 2 on a row that favours a learner (``curves.favoured``, on this section's tests):
    **not consistent** when a favoured learner has not learned (``status`` False: its final significantly below
    uniformly random agents or its own start); when a favoured learner's learned test cannot decide (None), the row
    is degenerate and gets **no verdict**, unless ``word`` (the row's own rule) is not consistent and the data
    contradict the sentence (``contradicted``: the row's own comparison significantly against it), which keeps it;
    otherwise ``word``. Returns (verdict, the text that opens the row's evidence, "" when none)."""
    # The row's own word stands in for the outcome: whatever it is, curves' rule keeps it or overrides it.
    decision = curves.favoured_decision(word != NOT_CONSISTENT, list(status.values()), contradicted)
    if decision:
        return word, ""
    not_learned = [k for k, v in status.items() if v is False]
    if not_learned:
        verb = "has" if len(not_learned) == 1 else "have"
        return NOT_CONSISTENT, f"rule 2: {', '.join(not_learned)} {verb} not learned (the data say so), so not consistent; "
    if decision is False:
        return word, ""
    undecided = [k for k, v in status.items() if v is None]
    return curves.NO_VERDICT, (f"{DEGENERATE_MARK}: the learned test of {', '.join(undecided)} cannot decide (a CI "
                               "straddles 0), and the row's comparison is not significantly against it, so no verdict; ")


def better(name: str, diffs: dict[str, tuple], final: np.ndarray, start: np.ndarray, level: float,
           window: str = "", gate: bool = True) -> tuple[list[str], str]:
    """The section's one test that learner ``name`` is better than each rival (:data:`BETTER_RULE`).

    Args:
        diffs: ``name − rival`` by rival, :func:`paired` tuples (finals, or the windows ``window`` names).
        final, start: ``name``'s per-seed final and start, for :func:`learned`.
        level: the uniformly random agents' level.
        window: a prefix naming the differences' window in the text (``"early "``).

    Returns:
        The outcome against each rival, by rival, three ways (:func:`better_outcome` on the difference, joined by
        :func:`every` with ``name``'s :func:`learned_status`): True when the difference is above 0 by the Scope's
        rule 2 and ``name`` has learned, False when the difference is below 0 by the same test or ``name`` has not
        learned, None otherwise (undecided, for :func:`decide`); and the text: each difference with where it stands
        (:func:`above_text`), then the learned test. With ``gate`` False the outcomes are the differences' alone,
        for a row that favours ``name`` and reads its learned test by :func:`favour`.
    """
    _, text = learned(name, final, start, level)
    status = learned_status(final, start, level)
    parts = [f"{window}{ci_text(name, rival, d)} ({above_text(d)})" for rival, d in diffs.items()]
    return ({rival: every(better_outcome(d), status) if gate else better_outcome(d) for rival, d in diffs.items()},
            "; ".join(parts) + f"; {text} ({STATUS[status]})")


@dataclass(frozen=True)
class Settling:
    """Rule 1's budget test (this section) of one learner at one size: has its final settled within the budget?

    Attributes:
        final: each seed's final (mean over the last 10 % of the episodes), shape ``(seeds,)``.
        half: the same seeds' mean over the 10 % of episodes that ends at half the budget: the final that rule 1
            would have read with half the budget. Same shape and seed order.
    """

    final: np.ndarray
    half: np.ndarray

    def __post_init__(self) -> None:
        final, half = np.asarray(self.final, dtype=float), np.asarray(self.half, dtype=float)
        if final.ndim != 1 or final.shape != half.shape or final.size < 2:
            raise ValueError(f"final and half must be per-seed arrays of one shape, at least 2 seeds; got shapes "
                             f"{final.shape} and {half.shape}")
        object.__setattr__(self, "final", final)
        object.__setattr__(self, "half", half)

    @functools.cached_property
    def gain(self) -> tuple:
        """``final − half`` paired over seeds (:func:`paired`): what the second half of the budget added."""
        return paired(self.final, self.half)

    @property
    def rising(self) -> bool:
        """*Still rising*: rule 1's one test, :func:`analysis.curves.rising`."""
        return curves.rising(self.final, self.half)

    @property
    def extended(self) -> np.ndarray:
        """The finals a verdict is re-read on (:func:`analysis.curves.extended`)."""
        return curves.extended(self.final, self.half)


def gain_gap(a: Settling, b: Settling) -> tuple:
    """``a``'s second-half gain minus ``b``'s, seed by seed, paired over seeds (:func:`paired`; the two share their
    seeds' order): rule 11's test that DL's gain does not exceed QUICR's."""
    return paired(a.final - a.half, b.final - b.half)


def rises(gain: tuple) -> bool:
    """:func:`analysis.curves.rising`'s test on a second-half gain already computed (:func:`paired`): its 95 % CI
    lies above +``curves.MARGIN``."""
    return gain[1] > curves.MARGIN


def settling(episodes: pd.DataFrame, algorithm: str, drivers: int | None = None) -> Settling:
    """The :class:`Settling` of one learner (at one size) of a study."""
    return Settling(per_seed(episodes, algorithm, 1 - FINAL, 1, drivers),
                    per_seed(episodes, algorithm, 0.5 - FINAL, 0.5, drivers))


def settling_table(report, settled: dict[tuple[str, int], Settling], counts: list[int], budget: int) -> None:
    """Rule 1's budget test of one study, printed above its claims: each learner's second-half gain at each size."""
    report.add(f"**Rule 1's budget test** at {budget} episodes (the rule at the top of the section): each learner's "
               f"final minus its final at half the budget (episodes {int((0.5 - FINAL) * budget)}–"
               f"{int(0.5 * budget) - 1}), paired over seeds; *still rising* when the 95 % CI lies above "
               f"+{curves.MARGIN:g}. Still rising: {rising_names(settled)}.", "")
    report.table(pd.DataFrame([{"agents": n, **{a: settling_text(settled[(a, n)]) for a in ALGORITHMS}}
                               for n in counts]))


def settling_text(s: Settling) -> str:
    """``+0.031 [+0.029, +0.033] still rising``: the second-half gain, its CI, and the mark when still rising."""
    return f"{number(s.gain[0])} [{number(s.gain[1])}, {number(s.gain[2])}]" + (" still rising" if s.rising else "")


def rising_names(settled: dict[tuple[str, int], Settling]) -> str:
    """The still-rising learners, grouped: ``quicr at 40, 400; local at 400`` (``none`` when there are none)."""
    sizes: dict[str, list[int]] = {}
    for (a, n), s in settled.items():
        if s.rising:
            sizes.setdefault(a, []).append(n)
    return "; ".join(f"{a} at {', '.join(map(str, ns))}" for a, ns in sizes.items()) or "none"


#: The mark that opens the evidence of a row rule 1 withholds (:func:`rule1_budget`): a learner it reads is still
#: rising, no long run shows it settled, and the Scope's extended re-read changes the verdict; its word is **no
#: verdict**, the reason this mark.
UNCONVERGED_MARK = "**unconverged**"
#: How a claim on the first episodes names its window ("learns quickly", "faster at first"): such a row reads a
#: curve's speed, not its end, and the Scope's rule 1 does not re-read it (:func:`early_window`).
EARLY_WINDOW = f"on the first {EARLY * 100:g} % of episodes"


def early_window(claim: str) -> bool:
    """Whether a claim row is read on the first episodes (its claim names :data:`EARLY_WINDOW`), and so exempt from
    rule 1's budget test: more budget does not change a curve's first episodes."""
    return EARLY_WINDOW in claim


def rule1_budget(claims: list[tuple[str, str, str, frozenset]], extended: list[tuple[str, str, str, frozenset]],
                 settled: dict[tuple[str, int], Settling],
                 longer: list[tuple[str, str, str, frozenset]] | None = None,
                 long_settled: dict[tuple[str, int], Settling] | None = None,
                 long_extended: list[tuple[str, str, str, frozenset]] | None = None) -> list[tuple[str, str, str]]:
    """The Scope's rule 1 on the budget (:data:`RULE1_BUDGET`), one function for Figs. 3, 6, 4 and 7.

    A row that reads no still-rising (learner, size) keeps its verdict, as does a no verdict row whose still-rising
    pairs the long runs do not all cover, and so does a row on the first episodes
    (:func:`early_window`), whose window more budget does not move; its evidence names the still-rising learners it
    is exempt from. A row on the finals that reads one is read on the long runs where they cover every such pair (each
    in ``long_settled``): the verdict is the one ``longer`` gives (the row read with every long final there is) when
    no pair the row reads is still rising at the long runs' own end; where one is, the row is read again on
    ``long_extended`` (the long finals of every pair still rising there raised by the long runs' own second-half gain
    once more: the Scope's re-read on the furthest data there is), and keeps the long finals' verdict when the two
    agree, else is **no verdict**, its evidence opened by :data:`UNCONVERGED_MARK` and both words. A row with a
    still-rising pair that has no long run is read by the Scope's re-read at the figure's budget: ``extended`` (every
    still-rising pair's :attr:`Settling.extended` finals) giving the same verdict, the row keeps it, and its evidence
    says so; giving another, the row is **no verdict**, opened by :data:`UNCONVERGED_MARK` and both words.

    Args:
        claims: (claim, measured text, verdict, the (learner, size) pairs whose finals it reads) on the finals as
            measured.
        extended: the same rows on the extended finals.
        settled: the :class:`Settling` of every (learner, size) at the figure's budget.
        longer: the same rows with every long final there is in place of the final at the budget; ``None``: no
            long runs.
        long_settled: the :class:`Settling` of every (learner, size) the long runs cover, in the long runs.
        long_extended: the rows of ``longer`` with each long final :attr:`Settling.extended` in the long runs (a
            pair still rising at their own end raised by its gain there once more); needed where a row's long runs
            are still rising at their end.

    Raises:
        ValueError: the re-read rows are not the same rows, or a row needs ``long_extended`` and none is given.
    """
    long_settled = long_settled or {}
    out = []
    for k, (claim, measured, word, reads) in enumerate(claims):
        for other in (extended, longer, long_extended):
            if other is not None and other[k][0] != claim:
                raise ValueError(f"the re-read claims are not the same rows: {claim!r} against {other[k][0]!r}")
        rising = sorted((a, n) for a, n in reads if settled[(a, n)].rising)
        covered = longer is not None and all(pair in long_settled for pair in rising)
        # A no verdict at the budget is kept unless long runs cover its still-rising learners: more data may decide
        # it (a re-read at the budget, a hypothetical, decides nothing).
        if not rising:
            out.append((claim, measured, word))
            continue
        names = ", ".join(f"{a} at {n}" for a, n in rising)
        if word == curves.NO_VERDICT and not covered:
            out.append((claim, f"{measured}; rule 1 (budget): still rising at the figure's budget: {names}, and no "
                        "long run covers it all; a no verdict at the budget stands", word))
            continue
        if early_window(claim):
            out.append((claim, f"{measured}; rule 1 (budget): a row on the first episodes, which more budget does "
                        f"not move, so not re-read (still rising at the figure's budget: {names})", word))
            continue
        ext_word = extended[k][2]
        re_read = ("re-read with each still-rising learner's finals raised by its second-half gain once more "
                   "(another half budget at the last half's pace, the Scope's rule 1)")
        missing = [pair for pair in rising if pair not in long_settled]
        if missing or longer is None:
            why = ", ".join(f"{a} at {n} has no long run" for a, n in missing or rising)
            head = f"rule 1 (budget): still rising at the figure's budget: {names}, and no long run covers it ({why})"
            out.append(_re_read(claim, word, ext_word,
                                stands=f"{measured}; {head}; {re_read}, the verdict is the same, so it stands",
                                changes=f"{head}; at the budget the rule gives {word.strip('*')}, {re_read} it gives "
                                        f"{ext_word.strip('*')}: the extended re-read changes it, so no verdict; "
                                        f"{measured}"))
            continue
        # The long runs cover every still-rising pair: the row is read on the long finals, their reading first.
        long_text, long_word = longer[k][1:3]
        budget_word = "" if long_word == word else f" (at the budget the rule would give {word.strip('*')})"
        still = sorted(pair for pair in reads if pair in long_settled and long_settled[pair].rising)
        if not still:
            out.append((claim, f"{long_text}; rule 1 (budget): still rising at the figure's budget: {names}; the long "
                        f"runs show {'it' if len(rising) == 1 else 'them'} settled (not still rising at their own "
                        f"end), so they decide, as read above on the long finals{budget_word}; at the figure's "
                        f"budget: {measured}", long_word))
            continue
        if long_extended is None:
            raise ValueError(f"{claim!r} reads long runs still rising at their own end, and no long_extended rows")
        still_names = ", ".join(f"{a} at {n}" for a, n in still)
        long_re_read = ("re-read on the long finals with each learner still rising there raised by its own "
                        "second-half gain in the long runs once more (the Scope's re-read on the furthest data)")
        ext_long_word = long_extended[k][2]
        head = (f"rule 1 (budget): still rising at the figure's budget: {names}; the long runs cover "
                f"{'it' if len(rising) == 1 else 'them'} and are still rising at their own end: {still_names}")
        out.append(_re_read(claim, long_word, ext_long_word,
                            stands=f"{long_text}; {head}; on the long finals the rule gives {long_word.strip('*')}, "
                                   f"{long_re_read} the same, so the long finals' verdict stands{budget_word}; at the "
                                   f"figure's budget: {measured}",
                            changes=f"{head}; on the long finals the rule gives {long_word.strip('*')}, "
                                    f"{long_re_read} it gives {ext_long_word.strip('*')}: the re-read changes it, so "
                                    f"no verdict{budget_word}; on the long finals: {long_text}; at the figure's "
                                    f"budget: {measured}"))
    return out


def _re_read(claim: str, word: str, re_word: str, *, stands: str, changes: str) -> tuple[str, str, str]:
    """The Scope's re-read of one row: its verdict ``word`` stands, with the evidence ``stands``, where the re-read
    gives the same word (``re_word``); otherwise the row is **no verdict**, its evidence ``changes`` opened by
    :data:`UNCONVERGED_MARK`."""
    if re_word == word:
        return claim, stands, word
    return claim, f"{UNCONVERGED_MARK}: {changes}", curves.NO_VERDICT


def first_episodes(episodes: pd.DataFrame, algorithm: str, drivers: int | None = None,
                   count: int = START_EPISODES) -> np.ndarray:
    """Each seed's mean performance over its first ``count`` episodes (all of them when the run is shorter)."""
    rows = episodes[episodes["algorithm"] == algorithm]
    if drivers is not None:
        rows = rows[rows["drivers"] == drivers]
    return rows[rows["episode"] < count].groupby("seed")["performance"].mean().to_numpy()


def ratio_ci(large: np.ndarray, small: np.ndarray, *, rng: np.random.Generator | None = None,
             resamples: int = RATIO_RESAMPLES) -> tuple[float, float, float]:
    """``mean(large) / mean(small)`` and its 95 % percentile bootstrap CI (rule 9).

    ``large`` and ``small`` are per-seed finals of different runs (two sizes), so each is resampled on its own,
    not in pairs. ``rng`` defaults to a new generator seeded with :data:`RATIO_SEED`.
    """
    large, small = np.asarray(large, dtype=float), np.asarray(small, dtype=float)
    rng = np.random.default_rng(RATIO_SEED) if rng is None else rng
    top = large[rng.integers(0, large.size, (resamples, large.size))].mean(axis=1)
    bottom = small[rng.integers(0, small.size, (resamples, small.size))].mean(axis=1)
    lo, hi = np.percentile(top / bottom, [2.5, 97.5])
    return float(large.mean() / small.mean()), float(lo), float(hi)


def keeps_side(ci: tuple[float, float, float], line: float = KEEPS) -> str:
    """Where a :func:`ratio_ci` lies against ``line`` (rule 9's, :data:`KEEPS`): ``"above"``, ``"below"`` or
    ``"contains"``."""
    return "above" if ci[1] > line else "below" if ci[2] < line else "contains"


def keeps_verdict(ci: tuple[float, float, float], learned: bool = True, line: float = KEEPS) -> str:
    """Rule 9: consistent when the ratio's CI lies above ``line`` (:data:`KEEPS`) and QUICR ends above uniformly
    random agents at the largest size (``learned``, rule 2), not consistent when the CI lies below it, partly
    otherwise when the CI contains it and QUICR has learned (a level kept below random agents' is no "high
    performance")."""
    side = keeps_side(ci, line)
    return verdict(side == "above" and learned, partly=side == "contains" and learned)


def keeps_text(ci: tuple[float, float, float]) -> str:
    """``0.640 [0.622, 0.659] (CI below the 80 % line)``: a ratio and its CI to three decimals, so that a narrow CI
    shows its width."""
    side = keeps_side(ci)
    where = "contains the" if side == "contains" else f"{side} the"
    return f"{ci[0]:.3f} [{ci[1]:.3f}, {ci[2]:.3f}] (CI {where} {KEEPS * 100:g} % line)"


def every_size(final: dict[tuple[str, int], np.ndarray], first: dict[tuple[str, int], np.ndarray],
               level: dict[int, float], counts: list[int],
               rivals: tuple[str, ...] = ("local", "q")) -> tuple[list[int], list[tuple[str, int]], str, str]:
    """Rule 10: QUICR against each rival at each size, by :func:`better`'s three outcomes on QUICR − rival.

    Args:
        final, first: per-seed finals and starts by (learner, size), the seeds of one size paired across learners.
        level: the uniformly random agents' level by size.

    Returns:
        The sizes where QUICR is better than every rival, the (rival, size) pairs where the rival is better than
        QUICR (QUICR − rival below 0 by rule 2 and the rival learned), the verdict (consistent when the first is
        every size, not consistent when the second is not empty or the first is, partly otherwise; an undecided
        difference or learned test is taken both ways, :func:`decide`), and the text, size by size.
    """
    parts = []
    outcomes: dict[str, Outcome] = {}
    for n in counts:
        beaten, text = better("QUICR", {r: paired(final[("quicr", n)], final[(r, n)]) for r in rivals},
                              final[("quicr", n)], first[("quicr", n)], level[n], gate=False)
        for r in rivals:
            outcomes[f"QUICR − {r} at {n}"] = beaten[r]
            if beaten[r] is not True:
                # A rival is better than QUICR only when it has learned (BETTER_RULE); read where it could be.
                outcomes[f"{r} learned at {n}"] = learned_status(final[(r, n)], first[(r, n)], level[n])
                text += f"; {r} at {n}: {STATUS[outcomes[f'{r} learned at {n}']]}"
        parts.append(f"{n}: {text}")

    def ahead(o: dict[str, Outcome], n: int) -> bool:
        return all(o[f"QUICR − {r} at {n}"] is True for r in rivals)

    def behind(o: dict[str, Outcome], r: str, n: int) -> bool:
        return o[f"QUICR − {r} at {n}"] is False and o.get(f"{r} learned at {n}") is True

    won = [n for n in counts if ahead(outcomes, n)]
    lost = [(r, n) for n in counts for r in rivals if behind(outcomes, r, n)]

    def rule(o: dict[str, bool]) -> str:
        # Better at no size is no support at all, even with no rival better: a setting where nothing learns.
        sizes = [n for n in counts if ahead(o, n)]
        lagging = any(behind(o, r, n) for n in counts for r in rivals)
        return verdict(len(sizes) == len(counts) and not lagging, partly=bool(sizes) and not lagging)

    word, note = decide(rule, outcomes)
    # The Scope's rule 2 on QUICR, the learner the row favours, at every size (favour).
    status = {n: learned_status(final[("quicr", n)], first[("quicr", n)], level[n]) for n in counts}
    word, mark = favour(word, {f"QUICR at {n}": status[n] for n in counts},
                        any(below(paired(final[("quicr", n)], final[(r, n)])) for n in counts for r in rivals))
    won = [n for n in won if status[n] is True]
    text = (mark + "; ".join(parts) + f"; QUICR better than both at: {', '.join(map(str, won)) or 'no size'}"
            + f"; a rival better than QUICR: {', '.join(f'{r} at {n}' for r, n in lost) or 'none'}"
            + (f"; {note}" if note else ""))
    return won, lost, word, text


def at_most_barely(ci: tuple) -> Outcome:
    """The one reading of "below random" in rules 7 and 8 (:data:`SECTION_RULES`): a final at most ``BARELY`` above
    the uniformly random agents' level, on the CI of final − level: True when the CI lies below +BARELY (a CI below 0,
    below random, included: poorer still), False when it lies at or above +BARELY, None when it straddles +BARELY."""
    return True if ci[2] < BARELY else False if ci[1] >= BARELY else None


def barely_above(gains: dict[str, list[np.ndarray]], counts: list[int]) -> tuple[str, str]:
    """Rule 8: each learner's per-seed final minus the random agents' level, at each size (``gains[a][i]``, size
    ``counts[i]``), decided on the 95 % bootstrap CI of its mean (:func:`_above_level`) by :func:`at_most_barely`,
    rule 7's part (b) at each size.

    A size *meets the line* when the CI lies below BARELY (named *below random* when it lies below 0, which meets it
    too), is *more than BARELY above* when it lies at or above BARELY, and is *not told apart* when it straddles
    BARELY (undecided); a learner meets the rule when every size meets the line, fails it when some size is more than
    BARELY above, and is undecided otherwise. Returns (measured text, verdict): consistent when every learner meets
    it, partly when some do, not consistent when none does, no verdict where an undecided learner could change that
    (:func:`decide`). The CIs are printed without their p: rule 8 reads the interval.
    """
    parts = []
    outcomes: dict[str, Outcome] = {}
    lines = (0.0, BARELY)
    for a, per_size in gains.items():
        cis = [_above_level(np.asarray(g, dtype=float), 0.0)[:3] for g in per_size]
        meets = [at_most_barely(ci) for ci in cis]
        where = ["below" if ci[2] < 0 else {True: "within", False: "above", None: "straddles"}[m]
                 for ci, m in zip(cis, meets)]
        labels = {"within": f"at most +{BARELY:g} above random at",
                  "below": f"below random (so at most +{BARELY:g} above it, rules 7 and 8's one reading) at",
                  "above": f"more than {BARELY:g} above random at",
                  "straddles": f"not told apart from +{BARELY:g} at"}
        text = "; ".join(f"{label} {', '.join(str(counts[i]) for i, w in enumerate(where) if w == key)} agents: "
                         + ", ".join(f"{number(cis[i][0], lines)} [{number(cis[i][1], lines)}, "
                                     f"{number(cis[i][2], lines)}]" for i, w in enumerate(where) if w == key)
                         for key, label in labels.items() if key in where)
        parts.append(f"{a} {text}")
        outcomes[f"{a} at most +{BARELY:g} above random at every size"] = every(*meets)

    def rule(o: dict[str, bool]) -> str:
        return verdict(all(o.values()), partly=any(o.values()))

    word, note = decide(rule, outcomes)
    return "; ".join(parts) + (f"; {note}" if note else ""), word


# --------------------------------------------------------------------------- the random-policy level


@functools.lru_cache(maxsize=8)
def walker_first_hits(side: int, horizon: int) -> np.ndarray:
    """P(one agent moving uniformly at random from the centre first stands on square j at step t), shape (T, S).

    Exact, by dynamic programming: column j of ``alive`` is the distribution over squares of a walker
    that has not yet stood on j; after each step the mass on j is its first hit then, and is moved out. The
    start square counts only when the walker comes back to it, as in the model.
    """
    from scipy import sparse

    squares = side * side
    step = sparse.csr_matrix((np.full(4 * squares, 0.25), (transition_table(side).ravel(), np.repeat(np.arange(squares), 4))),
                             shape=(squares, squares))  # step[t, s]: P(s -> t)
    alive = np.zeros((squares, squares))
    alive[(side // 2) * side + side // 2, :] = 1.0
    first = np.zeros((horizon, squares))
    diagonal = np.arange(squares)
    for t in range(horizon):
        alive = step @ alive
        first[t] = alive[diagonal, diagonal]
        alive[diagonal, diagonal] = 0.0
    first.setflags(write=False)  # cached: shared by every caller
    return first


def walker_visits(side: int, horizon: int) -> np.ndarray:
    """P(one random walker from the centre stands on square j after some step 1..T), shape (S,): the sum over
    steps of :func:`walker_first_hits`."""
    return walker_first_hits(side, horizon).sum(axis=0)


def random_level(p: GridProblem) -> float:
    """Exact E[G] / bound when every agent moves uniformly at random (agents are then independent).

    Paid once (the default), a token pays if any agent stands on it after some step:
    E[G] = sum_j V_j (1 − (1 − h_j)^n), with h_j from :func:`walker_visits`. Paid once per agent on it (eq. 11
    read literally), it pays V_j per agent standing on it at the first step anyone does: agent i is one of them
    at step t when it first hits j then (f_jt, :func:`walker_first_hits`) and none of the n − 1 others hit j
    before t, so E[G] = sum_j V_j sum_t n f_jt (1 − F_j,t−1)^(n−1), with F_j,t−1 the sum of f_js over s < t.
    """
    first = walker_first_hits(p.side, p.horizon)
    if p.per_agent:
        before = np.cumsum(first, axis=0) - first
        expected = p.agents * (first * (1.0 - before) ** (p.agents - 1)).sum(axis=0)
    else:
        expected = 1.0 - (1.0 - walker_visits(p.side, p.horizon)) ** p.agents
    return float(p.token_values @ expected / p.upper_bound())


def simulated_random_level(p: GridProblem, episodes: int, rng: np.random.Generator) -> float:
    """Mean G / bound of ``episodes`` episodes of uniformly random agents (a check on :func:`random_level`)."""
    from quicr_traffic.gridworld import episode_value

    total = sum(episode_value(p, rng.integers(0, 4, size=(p.agents, p.horizon))) for _ in range(episodes))
    return total / episodes / p.upper_bound()


def verdict(ok: bool, partly: bool = False) -> str:
    # The seed has no figure data: a verdict says whether its sentence holds (the report's words, curves.word).
    return curves.word(ok, partly)


# --------------------------------------------------------------------------- figures


def token_maps(problems: dict[str, GridProblem]):
    """The token values of each distribution (seed Figs. 2 and 5)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(problems), figsize=(4.6 * len(problems), 4.0), squeeze=False)
    for ax, (name, p) in zip(axes[0], problems.items()):
        image = ax.imshow(p.token_values.reshape(p.side, p.side), origin="lower", cmap="viridis", vmin=0, vmax=1)
        ax.plot([p.side // 2], [p.side // 2], marker="x", color="white", ms=9, mew=2)
        ax.set_title(f"{name} tokens, {p.side}×{p.side} (× = start)")
    fig.colorbar(image, ax=axes[0].tolist(), label="token value")
    return fig


def visit_maps(problems: dict[str, GridProblem], visits: dict[tuple[str, str], np.ndarray], algorithms: tuple[str, ...]):
    """Share of agent-steps on each square, one row per distribution, one column per learner.

    Every panel is drawn on one colour scale (the largest share of any panel), with one labelled colour bar, so
    that a colour means the same share in every panel.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(len(problems), len(algorithms), figsize=(4.0 * len(algorithms), 3.7 * len(problems)),
                             squeeze=False)
    shares = {key: v / v.sum() for key, v in visits.items()}
    vmax = max(float(shares[(name, a)].max()) for name in problems for a in algorithms)
    from matplotlib.ticker import MaxNLocator

    for r, (row, (name, p)) in enumerate(zip(axes, problems.items())):
        for c, (ax, algorithm) in enumerate(zip(row, algorithms)):
            image = ax.imshow(shares[(name, algorithm)].reshape(p.side, p.side), origin="lower", cmap="magma",
                              vmin=0, vmax=vmax)
            ax.set_title(f"{name}: {LABELS[algorithm]}")
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
            ax.yaxis.set_major_locator(MaxNLocator(integer=True))
            # The outer panels carry the axis names (an inner y label would run into its left neighbour).
            if r == len(problems) - 1:
                ax.set_xlabel("x (square column)")
            if c == 0:
                ax.set_ylabel("y (square row)")
    fig.colorbar(image, ax=axes.ravel().tolist(), label="share of agent-steps on the square (one scale, all panels)")
    return fig


#: The reference lines of the grid figures: (label, colour, line style).
START_LINE = (f"start level (first {START_EPISODES} episodes, pooled over learners)", "0.45", ":")
RANDOM_LINE = ("uniformly random agents (exact)", "0.2", "--")


def with_levels(fig, start: float | dict, random: float | dict, budget: int | None = None):
    """``fig`` (from :func:`quicr_traffic.plots.learning_curves` or :func:`~quicr_traffic.plots.scaling`) with the
    start and random-policy levels drawn: horizontal lines on a learning curve, a line over agents on a scaling
    plot (``dict`` levels by agent count); ``budget`` draws a vertical line at that episode. Its legend is redrawn."""
    axes = [ax for ax in fig.axes if ax.get_visible() and ax.get_label() != "<colorbar>"]
    for ax in axes:
        for (label, color, style), level in ((START_LINE, start), (RANDOM_LINE, random)):
            if isinstance(level, dict):
                x = sorted(level)
                ax.plot(x, [level[n] for n in x], color=color, ls=style, lw=1.2, label=label)
            else:
                ax.axhline(level, color=color, ls=style, lw=1.2, label=label)
        if budget is not None:
            ax.axvline(budget, color="0.5", lw=0.8, ls="-.", label=f"the figures' budget ({budget} episodes)")
    entries: dict[str, object] = {}
    own = [ax for ax in axes if ax.get_legend() is not None]  # a one-panel scaling plot keeps its legend on the axes
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            entries.setdefault(label, handle)
        if ax.get_legend() is not None:
            ax.get_legend().remove()
    for legend in list(fig.legends):
        legend.remove()
    where = dict(loc="center left", fontsize=8, frameon=False)
    if own:
        own[0].legend(list(entries.values()), list(entries), bbox_to_anchor=(1.01, 0.5), **where)
    else:
        fig.legend(list(entries.values()), list(entries), bbox_to_anchor=(1.0, 0.5), **where)
    return fig


# --------------------------------------------------------------------------- the section


def value_underfoot(p: GridProblem, visits: np.ndarray) -> float | np.ndarray:
    """Mean token value of the squares the agents stand on (visit-weighted, observed or not).

    ``visits`` of shape ``(S,)`` gives one number; ``(seeds, S)`` gives one per seed. High when the
    agents crowd onto the valuable squares, as the seed says local Q does; a learner that spreads out
    to observe more tokens stands on cheaper ones.
    """
    visits = np.asarray(visits, dtype=float)
    value = visits @ p.token_values / visits.sum(axis=-1)
    return float(value) if visits.ndim == 1 else value


def shared_first_observations(p: GridProblem, q: np.ndarray, epsilon: float, episodes: int,
                              rng: np.random.Generator) -> np.ndarray:
    """Replay ``episodes`` ε-greedy episodes per trial with fixed Q-tables and count the tokens' first observations.

    Args:
        q: Q-tables, shape ``(trials, n, L, S, 4)`` (``L = T`` with the step in the state, else 1); all zeros with
            ``epsilon = 1`` plays uniformly random agents.
        rng: the replays' draws (one uniform per agent-step, as in training).

    Returns:
        Totals over all replayed episodes, shape ``(4,)``: tokens of value > 0 first observed; of them, those first
        observed by two or more agents at the same step; the value the package paid for them all; the value the
        seed's eq. 11 read literally (once per agent on the token) would add, sum of ``(count − 1) V``.
    """
    n, horizon = p.agents, p.horizon
    agent = np.arange(n)
    timed = q.shape[2] > 1
    totals = np.zeros(4)
    for table in q:
        for _ in range(episodes):
            u = rng.random((n, horizon))
            remaining = p.token_values.copy()
            square = np.full(n, p.start, dtype=np.int64)
            for t in range(horizon):
                action = select_actions(table[agent, t if timed else 0, square], u[:, t], epsilon)
                square = p.next_square[square, action]
                count, occupied = step_outcome(square, p.squares)
                new = occupied[remaining[occupied] > 0]
                totals += (new.size, np.count_nonzero(count[new] > 1), remaining[new].sum(),
                           ((count[new] - 1) * remaining[new]).sum())
                remaining[occupied] = 0.0
    return totals


def return_share(p: GridProblem, q: np.ndarray, epsilon: float, episodes: int, rng: np.random.Generator) -> np.ndarray:
    """The shuttling measure: of the moves that change square, the share that go back to the square the agent
    came from (``s_{t+1} = s_{t−1} ≠ s_t``), in ``episodes`` ε-greedy episodes per trial replayed with fixed Q-tables.

    Args:
        q: Q-tables, shape ``(trials, n, L, S, 4)`` (``L = T`` with the step in the state, else 1); all zeros with
            ``epsilon = 1`` plays uniformly random agents.
        rng: the replays' draws (one uniform per agent-step, as in training).

    Returns:
        One share per trial, shape ``(trials,)``: returns over moves that leave a square entered by a move.
    """
    n, horizon = p.agents, p.horizon
    agent = np.arange(n)
    timed = q.shape[2] > 1
    shares = np.zeros(q.shape[0])
    for k, table in enumerate(q):
        back = moved = 0
        for _ in range(episodes):
            u = rng.random((n, horizon))
            before = square = np.full(n, p.start, dtype=np.int64)
            entered = np.zeros(n, dtype=bool)  # the square was entered by a move, so "back" is defined
            for t in range(horizon):
                nxt = p.next_square[square, select_actions(table[agent, t if timed else 0, square], u[:, t], epsilon)]
                leaves = entered & (nxt != square)
                back += int(np.count_nonzero(leaves & (nxt == before)))
                moved += int(np.count_nonzero(leaves))
                changed = nxt != square
                before = np.where(changed, square, before)
                entered |= changed
                square = nxt
        shares[k] = back / max(moved, 1)
    return shares


def shared_table(shared: dict[tuple[str, str], np.ndarray]) -> pd.DataFrame:
    """One row per (tokens, learner) of :func:`shared_first_observations` totals."""
    rows = []
    for (tokens, learner), (first, together, paid, extra) in shared.items():
        rows.append({"tokens": tokens, "agents": learner,
                     "first observations by two or more agents at once": f"{100 * together / max(first, 1):.1f} %",
                     "eq. 11 read literally: extra pay in the same episodes":
                         f"{100 * extra / paid:+.0f} % of G" if paid else "—"})
    return pd.DataFrame(rows)


def study_cost(s: Scenario) -> float:
    """Agent-steps of one study: episodes × agents × T, summed over sizes, times learners and seeds."""
    per_episode = sum(n * s.problem(n).horizon for n in s.drivers.count)
    return float(per_episode * s.learning.episodes * s.learning.seeds * len(s.learning.algorithms))


def start_level(episodes: pd.DataFrame, drivers: int | None = None) -> float:
    """The learners' shared starting level: the mean over learners of each one's first :data:`START_EPISODES`
    episodes (:func:`first_episodes`), the same window whatever the budget."""
    return float(np.mean([first_episodes(episodes, a, drivers).mean() for a in sorted(set(episodes["algorithm"]))]))


def section(report, data: dict, specs: dict[str, Scenario], quick: bool,
            parts: Sequence[Callable[..., int]] = ()) -> None:
    """Append the grid-world section to ``report`` (an ``analysis.text.Report``). ``parts`` are the parts after
    the figures' (e.g. :func:`analysis.grid_mechanism.part`), each called as ``part(report, problem, scenario,
    quick)`` on Fig. 3's problem and scenario, returning how many claim rows it printed; they live in modules of
    their own, which read this one."""
    from analysis.text import p_floor

    edge, rand = specs["grid_edge_40"], specs["grid_random_40"]
    problems = {"Edge": edge.problem(40), "Random": rand.problem(40)}
    scaling = specs["grid_edge_scaling"]
    long = specs[LONG["grid_edge_scaling"]]
    # 20 seeds: a paired sign-flip test over 10 cannot fall below p = 0.002, above the Holm threshold of the
    # verdict table; these runs cost seconds.
    ablation_seeds, ablation_episodes = (2, 500) if quick else (20, 2000)
    visit_seeds = 2 if quick else 20
    layout_seeds = 2 if quick else specs["grid_random_40"].learning.seeds
    studies_cost = sum(study_cost(specs[k]) for k in specs)
    solo_seeds, solo_episodes = (2, 400) if quick else (SOLO_SEEDS, edge.learning.episodes)
    extra_cost = ((2 * ablation_seeds * ablation_episodes * len(ALGORITHMS) + 2 * visit_seeds * edge.learning.episodes * 2
                   + layout_seeds * rand.learning.episodes * len(ALGORITHMS)) * 40
                  + 2 * len(CONTROL_SETTINGS) * solo_seeds * solo_episodes
                  + layout_seeds * rand.learning.episodes
                  # 2.7 trains 4 policies (analysis.grid_mechanism.POLICIES) of 40 agents
                  + MECHANISM_RUNS[quick][0] * MECHANISM_RUNS[quick][1] * 4 * 40) * edge.problem(40).horizon
    report.add(HEADING, "")
    lead_at = len(report.lines)  # the seed's-state lead goes here, first, once its claims below are judged
    report.add(GRID_NOTE, "")
    report.add(
        f"**Budget.** Figs. 3 and 6: {edge.learning.seeds} seeds × {edge.learning.episodes} episodes per learner "
        f"(40 agents, 20×20, T = 20; ε = {edge.learning.epsilon}, α = {edge.learning.alpha}). Figs. 4 and 7: "
        f"{scaling.learning.seeds} seeds × {scaling.learning.episodes} episodes "
        f"at {', '.join(str(n) for n in scaling.drivers.count)} agents. Their budget test: local Q and QUICR "
        f"at {long.drivers.count[0]} agents, {long.learning.seeds} seeds × {long.learning.episodes} "
        f"episodes ({LONG_FACTOR:g}× the figures' budget); Figs. 3 and 6 run on for {LONG_FACTOR_40:g}× their "
        "budget, every learner, the same seeds (rule 1's long runs at 40 agents). Figs. 3, 6, 4 and 7 again with the "
        "seed's state, the square alone, Figs. 3 and 6 again with eq. 11 read literally (a token paid once per agent "
        "on it), and with the square alone and a discount, Figs. 3 and 6 at γ = " + listed([f"{g:g}" for g in DISCOUNTS])
        + ", Figs. 4 and 7 at γ = " + listed([f"{g:g}" for g in SCALING_DISCOUNTS])
        + f" ({section_number('gridworld', 1)}), and each of these studies and the budget test's long runs at the "
        "largest size again with QUICR's agent removed for the whole episode (`quicr_episode` alone; the other "
        "learners' runs reused): each at its figure's budget. Rule 1's budgets are fixed per figure ("
        + ", ".join(f"{k}: {v}" for k, v in FIGURE_BUDGET.items()) + " episodes, at least "
        f"{curves.MIN_SEEDS} seeds). Cost: {studies_cost / 1e9:.2f} × 10⁹ agent-steps in the studies, and "
        f"{extra_cost / 1e9:.2f} × 10⁹ in the ablation, visit, single-agent, layout and mechanism runs computed with the section (wall times in appendix {section_number('grid_speed')}). "
        f"\"early\" is each seed's mean over the first {EARLY:.0%} of episodes ("
        + ", ".join(f"{int(EARLY * b)} episodes at {b}" for b in sorted(set(FIGURE_BUDGET.values()), reverse=True))
        + "), a share of the budget this project chose, so the rows on the first episodes (\"learns quickly\", "
        f"\"faster at first\") depend on that budget; \"final\" over the last {FINAL:.0%}; "
        "brackets are 95 % intervals: paired over seeds (bootstrap, with the sign-flip p and n; rule 2 asks for both) "
        f"between learners of one study, Welch between sizes; {p_floor(20)}, {p_floor(30)} (Definitions). The Random "
        "tokens are one layout (`token_seed = 0`) in every Random study, so their seeds sample learning noise only, "
        "not the layout. " + START_NOTE, "",
    )
    report.add("**Rules for this section's claims.** Rules 1–6 are the report's ([Definitions and verdict rules]"
               "(#definitions-and-verdict-rules)); rules 7–11 decide the seed's words in this section's claim tables "
               "(`analysis/gridworld.py`), and each claim row names its rule by number, or the test *better* defined "
               "below. Every claim row names its setting after the dash: the learners' state, (step, square), this "
               f"package's addition, or the square alone, the seed's ({section_number('gridworld', 1)}); the token pay where "
               "it is eq. 11 read literally; the discount γ where it is below 1; and, in a row that reads QUICR, its "
               "counterfactual: the agent removed for the whole episode (the seed's definition, Sec. 3.3) or at the "
               "current step only (this package's variant; the note above). Rule 6 reads the introduction's \"up to "
               "ten times better than standard Q-learning\", which covers both of the seed's problems, at Figs. 3 "
               "and 6: the normalised gain is (final − random agents' level) / (1 − that level) on G / bound, and Q "
               "counts where it has learned by this section's learned test (`ten_times_q`).",
               "", BETTER_RULE, "", UNDECIDED_RULE, "", NOT_TESTABLE_RULE, "", RULE1_BUDGET, "",
               RULE12_HERE, "",
               "\n".join(f"{number}. \"{words}\" ({where}): {rule}" for number, words, where, rule in SECTION_RULES),
               "")
    rules_at = len(report.lines)  # START_READING's count goes here, once every claim table is judged
    report.add(subtitle("gridworld", "The domain and its normaliser", 1), "")
    report.figure(token_maps(problems), "grid_tokens.png",
                  "Token values of the Edge (seed Fig. 2) and Random (Fig. 5) distributions, 40 agents")
    rows = []
    for side, agents, horizon in ((3, 1, 4), (3, 2, 2), (3, 2, 3), (4, 2, 3), (3, 3, 2)):
        for dist in ("edge", "random"):
            p = GridProblem.build(dist, side, agents, horizon, token_seed=1)
            best, bound = brute_force_optimum(p), p.upper_bound()
            rows.append({"grid": f"{side}×{side}", "agents": agents, "T": horizon, "tokens": dist,
                         "brute-force optimum": best, "bound": bound, "optimum / bound": best / bound})
    report.add("The bound against the true optimum by brute force over all 4^(nT) joint action sequences "
               "(tests/test_gridworld.py asserts bound ≥ optimum on these and on random 4×4 grids):", "")
    report.table(pd.DataFrame(rows))
    over = [r for r in rows if r["optimum / bound"] < 1 - 1e-9]
    report.add("So the normaliser is an upper bound, not the exact optimum G* of the traffic sections: it exceeds the "
               f"brute-force optimum in {len(over)} of these {len(rows)} small cases"
               + (": " + ", ".join(f"{r['grid']}, {r['agents']} agents, T = {r['T']}, {r['tokens']} tokens "
                                    f"(optimum / bound {r['optimum / bound']:.3f})" for r in over) if over else "")
               + ", and equals it in the others. Where it exceeds the optimum, a performance is lower than the "
               "share of the optimum it is; at the studies' sizes the optimum is not computed.", "")
    sizes = [(key, n) for key in ("grid_edge_40", "grid_random_40", "grid_edge_scaling", "grid_random_scaling")
             for n in specs[key].drivers.count]
    equal = [abs(specs[k].problem(n).upper_bound() - specs[k].problem(n).token_values.sum()) < 1e-9 for k, n in sizes]
    report.add(f"The bound equals the total token value in {sum(equal)} of the {len(equal)} study sizes run here"
               + ("." if all(equal) else ": " + ", ".join(f"{k} at {n}" for (k, n), e in zip(sizes, equal) if not e)
                  + " are below it."), "")
    best_rows = []
    for key in ("grid_edge_40", "grid_random_40"):
        episodes, _ = data[key]
        best_rows.append({"study": key, "bound (total token value)": float(episodes["optimum"].iloc[0]),
                          "best single episode, any learner": float(episodes["performance"].max()),
                          "best final (learner)": max((float(per_seed(episodes, a, 1 - FINAL, 1).mean()), a)
                                                      for a in ALGORITHMS)})
    report.add("How far the learners get from the bound (performance 1.0 = the bound):", "")
    report.table(pd.DataFrame([{**r, "best final (learner)": f"{r['best final (learner)'][0]:.3f} "
                                f"({r['best final (learner)'][1]})"} for r in best_rows]))

    check_episodes = 200 if quick else 2000
    rng = np.random.default_rng(2024)
    levels = {name: random_level(p) for name, p in problems.items()}
    literal_problems = {name: specs[LITERAL[key]].problem(40)
                        for key, name in (("grid_edge_40", "Edge"), ("grid_random_40", "Random"))}
    literal_levels = {name: random_level(p) for name, p in literal_problems.items()}
    report.add("**The random-policy level** drawn in every grid figure is computed exactly: agents that move "
               "uniformly at random are independent, so E[G] = Σ_j V_j (1 − (1 − h_j)^n), with h_j the probability "
               "that one walker from the centre stands on square j after some step (a dynamic programme over the "
               "walk). With eq. 11 read literally (`token_pay = \"per_agent\"`) a token pays V_j per agent on it at "
               "the first step anyone is: E[G] = Σ_j V_j Σ_t n f_jt (1 − F_j,t−1)^(n−1), with f_jt the probability "
               "that one walker first stands on j at step t and F_j,t−1 its sum over the steps before t; that G is "
               "divided by its own bound, n times the one-agent bound. Against "
               f"{check_episodes} simulated episodes of uniformly random agents, 40 agents:", "")
    report.table(pd.DataFrame([{"tokens": name, "token pay": pay, "bound": p.upper_bound(), "exact": random_level(p),
                                "simulated": simulated_random_level(p, check_episodes, rng)}
                               for pay, group in (("once", problems), ("per agent (eq. 11 literal)", literal_problems))
                               for name, p in group.items()]), ".4f")

    visits, shared = {}, {}
    replay_rng = np.random.default_rng(2025)
    for name, s in (("Edge", edge), ("Random", rand)):
        for algorithm in ("local", "quicr"):
            result = train_grid(problems[name], algorithm, s.learning.episodes, seed=s.learning.seed,
                                trials=visit_seeds, config=s.learning_config(),
                                visit_episodes=max(1, s.learning.episodes // 10))
            visits[(name, algorithm)] = result.visits  # (seeds, squares)
            shared[(name, algorithm)] = shared_first_observations(problems[name], result.q, s.learning.epsilon,
                                                                  REPLAY_EPISODES, replay_rng)
        shared[(name, "uniformly random agents")] = shared_first_observations(
            problems[name], np.zeros((visit_seeds, problems[name].agents, 1, problems[name].squares, 4)), 1.0, REPLAY_EPISODES, replay_rng)
    report.add("**The token rule departs from eq. 11 read literally.** The package pays a token once, however many "
               "agents observe it at the same step (the `quicr_traffic/gridworld.py` docstring); the seed's eq. 11, "
               "r_t = Σ_i Σ_j V_j I(s_{t,i} = L_j), read literally pays it once per agent standing on it at that step. "
               "Paying it once is this project's reading of \"Rewards are only received on the first observation of "
               "the token\"; the two differ (in G, and in QUICR's and DL's rewards, which lose nothing by removing one "
               "of several agents on a token) where two or more agents first observe a token at the same step, "
               f"counted here in {REPLAY_EPISODES} episodes per seed replayed with the final Q-tables of {section_number('gridworld', 4)}'s runs "
               f"(ε = {edge.learning.epsilon}, {visit_seeds} seeds, 40 agents) and for uniformly random agents. "
               "`[grid] token_pay = \"per_agent\"` implements eq. 11 as written; under it the current-step QUICR's reward "
               "*is* local Q's (removing agent i removes its own term only), and Figs. 3 and 6 run under it "
               f"(`{LITERAL['grid_edge_40']}`, `{LITERAL['grid_random_40']}`) are judged as variants in "
               f"{section_number('gridworld', 2)} and {section_number('gridworld', 3)}:", "")
    report.table(shared_table(shared))

    report.add(f"**The state.** The learners here see (step, square); the seed's see the square alone (\"its grid "
               f"coordinate\"). An ablation, Edge tokens, 40 agents, {ablation_seeds} seeds × {ablation_episodes} "
               "episodes per learner and state, `train_grid(..., observe_time=...)`; \"with − without\" pairs the "
               "final of seed i with the step and without it:", "")
    trained = state_ablation(problems["Edge"], edge, seeds=ablation_seeds, episodes=ablation_episodes)
    ablation = {k: r.performance for k, r in trained.items()}
    report.table(ablation_table(ablation, levels["Edge"]))
    shuttle_rng = np.random.default_rng(2026)
    shuttle = {k: return_share(problems["Edge"], r.q, edge.learning.epsilon, REPLAY_EPISODES, shuttle_rng)
               for k, r in trained.items()}
    walk = return_share(problems["Edge"], np.zeros((ablation_seeds, 40, 1, problems["Edge"].squares, 4)), 1.0,
                        REPLAY_EPISODES, shuttle_rng)
    report.add(f"**Do agents that see the square alone shuttle?** The share of moves that go "
               f"back to the square the agent came from, in {REPLAY_EPISODES} ε-greedy episodes per seed replayed "
               f"with each ablation run's final Q-tables (ε = {edge.learning.epsilon}; `return_share`); uniformly "
               f"random agents: {walk.mean():.3f}. \"alone − with\" pairs seed i's two runs:", "")
    report.table(pd.DataFrame([{
        "algorithm": a, "(step, square)": f"{shuttle[(a, True)].mean():.3f} ± {shuttle[(a, True)].std(ddof=1):.3f}",
        "square alone": f"{shuttle[(a, False)].mean():.3f} ± {shuttle[(a, False)].std(ddof=1):.3f}",
        "square alone − (step, square)": diff_text(paired(shuttle[(a, False)], shuttle[(a, True)])),
        "square alone − random agents": diff_text(_above_level(shuttle[(a, False)], float(walk.mean()))),
    } for a in ALGORITHMS]))
    more = [a for a in ALGORITHMS if above(paired(shuttle[(a, False)], shuttle[(a, True)]))]
    report.add(f"Read by rule 2: with the square alone the agents of {', '.join(more) or 'no learner'} go back more "
               "often than with the step.", "")
    discounted = discount_runs(data, specs, levels)
    report.add(f"**The square alone with a discount.** The learners above are undiscounted (γ = 1); the seed's "
               "footnote 2 allows a discount. Figs. 3 and 6 with the square alone again, with `[grid] discount` γ = "
               + ", ".join(f"{g:g}" for g in DISCOUNTS) + " (rule q's target r + γ max Q(s′, ·); "
               + ", ".join(f"`{k}`" for k in DISCOUNTED.values()) + f"), at the figures' budget and seeds; γ = 1 is "
               f"`{SQUARE['grid_edge_40']}` and `{SQUARE['grid_random_40']}`, the runs the square-alone claim rows "
               f"of {section_number('gridworld', 2)} and {section_number('gridworld', 3)} read. Every run of one learner and seed shares its draws across γ, so \"− at γ = 1\" "
               "is paired by seed; each learner's final against the uniformly random agents' level and against its "
               f"own start (first {START_EPISODES} episodes), both by rule 2, is the *learned* test:", "")
    report.table(discount_table(discounted))
    judged = [section_number("gridworld", part) for part, key in ((2, "grid_edge_40"), (3, "grid_random_40"),
                                                                   (5, "grid_edge_scaling"), (6, "grid_random_scaling"))
              if any(k == key for k, _ in {**DISCOUNTED, **DISCOUNTED_SCALING})]
    report.add(discount_reading(discounted, judged), "")
    controls = single_agent_controls({(name, per_agent): p for group, per_agent in ((problems, False),
                                                                                   (literal_problems, True))
                                      for name, p in group.items()}, edge, seeds=solo_seeds, episodes=solo_episodes)
    solo_layouts = layout_control(rand, layout_seeds)
    once = [c for c in controls.values() if not c.per_agent]
    same_pay = all(np.array_equal(controls[(name, True, 1.0, True)].performance,
                                  controls[(name, True, 1.0, False)].performance) for name in problems)
    report.add(f"**A single-agent control in every setting judged.** One Q-learner alone (n = 1) on each setting's "
               "40-agent problem: the same 20×20 grid, T = 20, the same tokens (Edge, and the 40-agent Random layout, "
               "`token_seed = 0`), and the setting's state, discount and token pay, "
               f"{solo_seeds} seeds × {solo_episodes} episodes"
               + (" (the figures' budget)" if solo_episodes == FIGURE_BUDGET["grid_edge_40"] else "")
               + ": every state, discount and pay a claim table of this section is judged in ("
               + "; ".join(f"{state} at γ = {listed([f'{g:g}' for g in gammas])}"
                           for state, gammas in control_states(once).items())
               + ", each with the token paid once; and (step, square) at γ = 1 with eq. 11 read literally), for "
               f"both token sets; and for Fig. 6's rows with one layout per seed ({section_number('gridworld', 3)}), "
               "seed k "
               f"alone on the Random layout of `token_seed = k`, {layout_seeds} seeds × {rand.learning.episodes} "
               "episodes (`single_agent_controls`, `layout_control`, computed with the section). With one agent Q's, "
               "local Q's and QUICR's rewards are the same, so no multiagent reward is in it; uniformly random agents "
               "here are one random walker, exactly "
               + ", ".join(f"{random_level(lone(p)):.3f} ({name})" for name, p in problems.items())
               + f" (and {solo_layouts.level_text()} over the layouts). "
               + ("With one agent a token is never shared, so eq. 11 read literally pays as the default does, and "
                  "those controls' runs equal the (step, square) ones bit for bit. " if same_pay else
                  "The eq. 11 controls' runs differ from the (step, square) ones. ")
               + f"Figs. 4 and 7 ({section_number('gridworld', 5)}, {section_number('gridworld', 6)}) take the "
               "control of their setting, run on this 40-agent problem (their larger sizes, on larger grids with a "
               "longer T, have none of their own):", "")
    report.table(single_agent_table([*controls.values(), solo_layouts]))
    report.add(single_agent_reading([*controls.values(), solo_layouts]), "")
    report.figure(visit_maps({"Edge, (step, square)": problems["Edge"], "Edge, square alone": problems["Edge"]},
                             {(f"Edge, {'(step, square)' if timed else 'square alone'}", a): r.visits.sum(axis=0)
                              for (a, timed), r in trained.items()}, ALGORITHMS),
                  "grid_visits_ablation.png",
                  f"The state ablation's runs (Edge, 40 agents, {ablation_seeds} seeds × {ablation_episodes} episodes): "
                  "share of agent-steps on each square over the last 10 % of episodes, with the step in the state "
                  "(top) and with the square alone (bottom); return shares (square alone): "
                  + ", ".join(f"{a} {shuttle[(a, False)].mean():.3f}" for a in ALGORITHMS))
    alone = {a: float(_final(ablation[(a, False)]).mean()) for a in ALGORITHMS}
    alone_label = f"square alone ({section_number('gridworld', 1)}: 40 agents, {ablation_seeds} seeds × {ablation_episodes} episodes)"
    state_line = ablation_reading(ablation, levels["Edge"], ablation_seeds, ablation_episodes,
                                  ablation_seeds >= curves.MIN_SEEDS)
    report.add(state_line, "")
    lead_runs: list[SeedStateRun] = []
    effect: list[tuple[int, int]] = []  # START_READING's count, figure by figure
    whole_runs: list[WholeEpisodeRun] = []

    for part, (key, name, fig) in enumerate((("grid_edge_40", "Edge", 3), ("grid_random_40", "Random", 6)), start=2):
        episodes, summary = data[key]
        s = specs[key]
        report.add(subtitle("gridworld", f"Seed Fig. {fig}: 40 agents, {name} tokens", part), "")
        start = start_level(episodes)
        report.figure(with_levels(plots.learning_curves(episodes, title=f"Grid world, {name} tokens, 40 agents"),
                                  start, levels[name]),
                      f"{key}_curves.png",
                      f"{name} tokens, 40 agents: performance G / bound vs episode, mean ± σ over {s.learning.seeds} "
                      f"seeds; dotted: the start level (first {START_EPISODES} episodes, {start:.3f}), pooled over the "
                      "four learners, not each learner's own start (the table below gives each learner's; the learned "
                      "test compares a learner with its own); dashed: uniformly random agents, computed "
                      f"exactly ({levels[name]:.3f})")
        underfoot = {a: value_underfoot(problems[name], visits[(name, a)]) for a in ("local", "quicr")}
        early = {a: per_seed(episodes, a, 0, EARLY) for a in ALGORITHMS}
        final = {a: per_seed(episodes, a, 1 - FINAL, 1) for a in ALGORITHMS}
        report.table(pd.DataFrame([{
            "algorithm": a, f"own start (first {START_EPISODES} episodes)": f"{first_episodes(episodes, a).mean():.3f}",
            "early": f"{early[a].mean():.3f} ± {early[a].std(ddof=1):.3f}",
            "final": f"{final[a].mean():.3f} ± {final[a].std(ddof=1):.3f}",
            "token value underfoot": (f"{underfoot[a].mean():.3f} ± {underfoot[a].std(ddof=1):.3f}"
                                      if a in underfoot else "—"),
        } for a in ALGORITHMS]))
        report.add(f"(Token value underfoot: the mean value of the squares the agents stand on, whether observed or "
                   f"not; local Q and QUICR re-run on trials 0–{visit_seeds - 1} of the study's seed with visit counts, last 10 % "
                   "of episodes.)", "")
        main_rows = figure_claims(report, episodes, s, key, name, levels[name], underfoot=underfoot,
                      control=controls[(name, True, 1.0, False)],
                      alone=alone if name == "Edge" else None, alone_label=alone_label, long=data[LONG_40[key]][0],
                      start_effect=effect, line="*State:* the claim table that follows rests on the learners' state (step, square), this package's "
                      "addition; the same claims with the seed's state, and with eq. 11 read literally, follow.")
        square_episodes, _ = data[SQUARE[key]]
        square = specs[SQUARE[key]]
        square_final = {a: per_seed(square_episodes, a, 1 - FINAL, 1) for a in ALGORITHMS}
        report.add(f"**The same claims with the seed's state, the square alone** (`{SQUARE[key]}`: this figure's "
                   f"scenario with `[grid] observe_time = false`, {square.learning.seeds} seeds × "
                   f"{square.learning.episodes} episodes; final "
                   + ", ".join(f"{a} {square_final[a].mean():.3f}" for a in ALGORITHMS)
                   + f"; uniformly random agents {levels[name]:.3f}; no visit runs, so the row on the token value underfoot is left out):", "")
        square_rows = figure_claims(report, square_episodes, square, key, name, levels[name], state=SQUARE_STATE,
                                    control=controls[(name, False, 1.0, False)],
                                    line="*State:* the square alone, as in the seed.", start_effect=effect)
        discounted_rows = []
        for gamma in DISCOUNTS:
            study = DISCOUNTED[(key, gamma)]
            gamma_episodes, _ = data[study]
            gamma_spec = specs[study]
            gamma_final = {a: per_seed(gamma_episodes, a, 1 - FINAL, 1) for a in ALGORITHMS}
            report.add(f"**The same claims with the seed's state and a discount, γ = {gamma:g}** (`{study}`: "
                       f"`{SQUARE[key]}` with `[grid] discount = {gamma:g}`, which the seed's footnote 2 allows; "
                       f"{gamma_spec.learning.seeds} seeds × {gamma_spec.learning.episodes} episodes; final "
                       + ", ".join(f"{a} {gamma_final[a].mean():.3f}" for a in ALGORITHMS)
                       + f"; uniformly random agents {levels[name]:.3f}; no visit runs, so the row on the token value "
                       "underfoot is left out):", "")
            discounted_rows.append((gamma, figure_claims(
                report, gamma_episodes, gamma_spec, key, name, levels[name], state=discounted_state(gamma),
                control=controls[(name, False, gamma, False)],
                line=f"*State:* the square alone, as in the seed; the learners discount by γ = {gamma:g}.",
                start_effect=effect)))
        lead_runs.append(seed_state_run(f"Fig. {fig} ({name})", square_episodes, {40: levels[name]}, square_rows,
                                        main_rows, tuple(discounted_rows)))
        literal_episodes, _ = data[LITERAL[key]]
        literal = specs[LITERAL[key]]
        literal_final = {a: per_seed(literal_episodes, a, 1 - FINAL, 1) for a in ALGORITHMS}
        same = np.array_equal(curves.seed_matrix(literal_episodes, "quicr")[0],
                              curves.seed_matrix(literal_episodes, "local")[0])
        report.add(f"**The same claims with eq. 11 read literally** (`{LITERAL[key]}`: this figure's scenario with "
                   f"`[grid] token_pay = \"per_agent\"`, {literal.learning.seeds} seeds × "
                   f"{literal.learning.episodes} episodes, state (step, square); G / its bound, "
                   f"{literal_problems[name].upper_bound():.1f}, n times the one-agent bound; final "
                   + ", ".join(f"{a} {literal_final[a].mean():.3f}" for a in ALGORITHMS)
                   + f"; uniformly random agents {literal_levels[name]:.3f}). QUICR's and local Q's runs are "
                   + ("identical bit for bit, every seed and episode (under this pay the current-step QUICR's reward is local Q's, and "
                      "the two share their seeds' draws)" if same else "not identical")
                   + "; no visit runs, so the row on the token value underfoot is left out:", "")
        literal_rows = figure_claims(report, literal_episodes, literal, key, name, literal_levels[name],
                                     control=controls[(name, True, 1.0, True)],
                                     state=LITERAL_STATE,
                                     line="*Token pay:* eq. 11 read literally; the state is (step, square), as in the "
                                          "main runs.", start_effect=effect)
        if name == "Random":
            layouts(report, s, main_rows, layout_seeds, effect, solo_layouts)
        settings = [("(step, square)", key, STATE, main_rows, levels[name], controls[(name, True, 1.0, False)]),
                    ("square alone", SQUARE[key], SQUARE_STATE, square_rows, levels[name],
                     controls[(name, False, 1.0, False)]),
                    *((f"square alone, γ = {g:g}", DISCOUNTED[(key, g)], discounted_state(g), rows_g, levels[name],
                       controls[(name, False, g, False)]) for g, rows_g in discounted_rows),
                    ("eq. 11 read literally", LITERAL[key], LITERAL_STATE, literal_rows, literal_levels[name],
                     controls[(name, True, 1.0, True)])]
        report.add(whole_intro(s.learning.seeds, s.learning.episodes), "")
        both = pd.concat([episodes, data[WHOLE[key]][0]], ignore_index=True)
        report.figure(with_levels(plots.learning_curves(both, title=f"Grid world, {name} tokens, 40 agents: QUICR's two "
                                                                    "counterfactuals"), start, levels[name]),
                      f"{WHOLE[key]}_curves.png",
                      f"{name} tokens, 40 agents, state (step, square): the figure's four learners and QUICR with the "
                      f"agent removed for the whole episode (`quicr_episode`), mean ± σ over {s.learning.seeds} seeds; "
                      "dotted: the start level of the figure above (pooled over its four learners); dashed: uniformly "
                      "random agents, computed exactly")
        for setting, study, state, rows_now, level, control in settings:
            base = data[study][0]
            combined = whole_episode(base, data[WHOLE[study]][0])
            run_label = f"Fig. {fig} ({name})"
            report.add(whole_setting_text(setting, study, base, combined), "")
            # The main runs' long runs continue Q's, local Q's and DL's runs here too (prefix_settling keeps the
            # learners whose runs they continue bit for bit; QUICR's, the variant's, are not these).
            rows_whole = figure_claims(report, combined, specs[study], key, name, level, state=state,
                                       control=control, start_effect=effect,
                                       counterfactual=EPISODE_COUNTERFACTUAL, quicr_only=True,
                                       line=whole_line(setting), long=data[LONG_40[key]][0] if study == key else None)
            whole_runs.append(whole_episode_run(run_label, setting, base, combined, rows_now, rows_whole))

    report.add(subtitle("gridworld", "Congregation: where the agents spend their steps", 4), "")
    crowd = {name: paired(value_underfoot(problems[name], visits[(name, "local")]),
                          value_underfoot(problems[name], visits[(name, "quicr")])) for name in problems}
    report.figure(visit_maps(problems, {k: v.sum(axis=0) for k, v in visits.items()}, ("local", "quicr")),
                  "grid_visits.png",
                  f"Share of agent-steps on each square, last 10 % of {edge.learning.episodes} episodes, "
                  f"{visit_seeds} seeds; token value underfoot, "
                  + "; ".join(f"{name}: {ci_text('local', 'QUICR', c)}" for name, c in crowd.items()))

    for part, (key, name, fig) in enumerate((("grid_edge_scaling", "Edge", 4), ("grid_random_scaling", "Random", 7)),
                                            start=5):
        episodes, summary = data[key]
        s = specs[key]
        counts = sorted(s.drivers.count)
        scale_levels = {n: random_level(s.problem(n)) for n in counts}
        starts = {n: start_level(episodes, n) for n in counts}
        report.add(subtitle("gridworld", f"Seed Fig. {fig}: scaling, {name} tokens", part), "")
        report.figure(with_levels(plots.scaling(summary, title=f"Grid world scaling, {name} tokens"), starts,
                                  scale_levels),
                      f"{key}_scaling.png",
                      f"{name} tokens: final performance G / bound vs agents (grid and T scaled), mean ± σ over "
                      f"{s.learning.seeds} seeds × {s.learning.episodes} episodes; dotted: the start level (first "
                      f"{START_EPISODES} episodes, pooled over learners) at each size; dashed: uniformly random agents at each size, computed exactly")
        report.table(scaling_table(episodes, s, counts, scale_levels, starts))
        long_key = LONG.get(key)
        long_episodes = data[long_key][0] if long_key else None
        long_spec = specs[long_key] if long_key else long_study(s, int(LONG_FACTOR * s.learning.episodes))
        test = budget_finals(episodes, long_episodes, data[SMALL[key]][0], counts, long_spec, key)
        long_budget = int(LONG_FACTOR * s.learning.episodes)
        settled, main_rows = scaling_figure_claims(
            report, episodes, s, key, name, scale_levels, counts, test,
            longer=long_run_settling(episodes, long_episodes, data[SMALL[key]][0], counts, long_budget),
            alone_gain={a: alone[a] - levels["Edge"] for a in ("q", "local")} if name == "Edge" else None,
            alone_label=alone_label, start_effect=effect, control=controls[(name, True, 1.0, False)])
        budget_test(report, episodes, long_episodes, counts, long_spec, scale_levels, name, key, test, settled)
        square_episodes, _ = data[SQUARE[key]]
        square = specs[SQUARE[key]]
        report.add(f"**The same claims with the seed's state, the square alone** (`{SQUARE[key]}`: this figure's "
                   f"scenario with `[grid] observe_time = false`, {square.learning.seeds} seeds × "
                   f"{square.learning.episodes} episodes; no long runs at the larger sizes; at 40 agents the "
                   f"long finals come from `{SQUARE[SMALL[key]]}`, whose first episodes are these runs):", "")
        report.table(scaling_table(square_episodes, square, counts, scale_levels,
                                   {n: start_level(square_episodes, n) for n in counts}))
        _, square_rows = scaling_figure_claims(
            report, square_episodes, square, key, name, scale_levels, counts, state=SQUARE_STATE,
            longer=long_run_settling(square_episodes, None, data[SQUARE[SMALL[key]]][0], counts, long_budget),
            line="*State:* the square alone, as in the seed.", start_effect=effect,
            control=controls[(name, False, 1.0, False)])
        discounted_rows = []
        for gamma in SCALING_DISCOUNTS:
            study, small_study = DISCOUNTED_SCALING[(key, gamma)], DISCOUNTED[(SMALL[key], gamma)]
            gamma_episodes, _ = data[study]
            gamma_spec = specs[study]
            continued = all(small_at(data[small_study][0], gamma_episodes, counts[0], long_budget, a) is not None
                            for a in ALGORITHMS)
            report.add(f"**The same claims with the seed's state and a discount, γ = {gamma:g}** (`{study}`: "
                       f"`{SQUARE[key]}` with `[grid] discount = {gamma:g}`, which the seed's footnote 2 allows; "
                       f"{gamma_spec.learning.seeds} seeds × {gamma_spec.learning.episodes} episodes; no long runs at "
                       "the larger sizes; at 40 agents the long finals come from "
                       + (f"`{small_study}`, whose first episodes are these runs):" if continued else
                          f"none, since `{small_study}`'s first episodes are not these runs):"), "")
            report.table(scaling_table(gamma_episodes, gamma_spec, counts, scale_levels,
                                       {n: start_level(gamma_episodes, n) for n in counts}))
            discounted_rows.append((gamma, scaling_figure_claims(
                report, gamma_episodes, gamma_spec, key, name, scale_levels, counts, state=discounted_state(gamma),
                longer=long_run_settling(gamma_episodes, None, data[small_study][0], counts, long_budget),
                line=f"*State:* the square alone, as in the seed; the learners discount by γ = {gamma:g}.",
                start_effect=effect, control=controls[(name, False, gamma, False)])[1]))
        lead_runs.append(seed_state_run(f"Fig. {fig} ({name})", square_episodes, scale_levels, square_rows, main_rows,
                                        tuple(discounted_rows)))
        # The whole-episode reading of each of the figure's studies, with the long finals the base study's rows read:
        # at 40 agents the 40-agent study's (its first episodes are these runs), at the largest size the long runs'.
        report.add(whole_intro(s.learning.seeds, s.learning.episodes), "")
        report.figure(with_levels(plots.scaling(pd.concat([summary, data[WHOLE[key]][1]], ignore_index=True),
                                                title=f"Grid world scaling, {name} tokens: QUICR's two counterfactuals"),
                                  starts, scale_levels),
                      f"{WHOLE[key]}_scaling.png",
                      f"{name} tokens, state (step, square): final performance vs agents of the figure's four learners "
                      f"and of QUICR with the agent removed for the whole episode (`quicr_episode`), mean ± σ over "
                      f"{s.learning.seeds} seeds × {s.learning.episodes} episodes; dotted: the start level of the figure "
                      "above at each size; dashed: uniformly random agents at each size, computed exactly")
        settings = [("(step, square)", key, SMALL[key], STATE, main_rows, controls[(name, True, 1.0, False)]),
                    ("square alone", SQUARE[key], SQUARE[SMALL[key]], SQUARE_STATE, square_rows,
                     controls[(name, False, 1.0, False)]),
                    *((f"square alone, γ = {g:g}", DISCOUNTED_SCALING[(key, g)], DISCOUNTED[(SMALL[key], g)],
                       discounted_state(g), rows_g, controls[(name, False, g, False)])
                      for g, rows_g in discounted_rows)]
        for setting, study, small_study, state, rows_now, control in settings:
            base = data[study][0]
            combined = whole_episode(base, data[WHOLE[study]][0])
            small_combined = whole_episode(data[small_study][0], data[WHOLE[small_study]][0])
            long_combined = (whole_episode(long_episodes, data[WHOLE[long_key]][0])
                             if study == key and long_key else None)
            report.add(whole_setting_text(setting, study, base, combined), "")
            report.table(scaling_table(combined, specs[study], counts, scale_levels,
                                       {n: start_level(combined, n) for n in counts}))
            whole_test = (budget_finals(combined, long_combined, small_combined, counts, long_spec, key)
                          if long_combined is not None else None)
            _, rows_whole = scaling_figure_claims(
                report, combined, specs[study], key, name, scale_levels, counts, whole_test, state=state,
                longer=long_run_settling(combined, long_combined, small_combined, counts, long_budget),
                counterfactual=EPISODE_COUNTERFACTUAL, quicr_only=True, line=whole_line(setting),
                start_effect=effect, control=control)
            whole_runs.append(whole_episode_run(f"Fig. {fig} ({name})", setting, base, combined, rows_now, rows_whole))
    for part in parts:
        # Their rows read no learned test: the own-start part changes none of them, and the count says so.
        effect.append((0, part(report, problems["Edge"], edge, quick)))
    literal_at = f"{section_number('gridworld', 2)} and {section_number('gridworld', 3)}"
    # The later insertion first, so that the earlier one does not move its place.
    report.lines[rules_at:rules_at] = [start_reading(effect), ""]
    report.lines[lead_at:lead_at] = (seed_state_lead(sorted(lead_runs, key=lambda r: r.label), literal_at, discounted,
                                                     control_lead([*controls.values(), solo_layouts]), whole_runs)
                                     + whole_episode_lead(sorted(whole_runs, key=lambda r: r.label)))
    report.add("**The grid-world studies' scenarios**, every study of this section (its runs, their seeds and "
               "budgets), as run:", "", "<details><summary>grid-world studies</summary>", "")
    for key, s in specs.items():
        report.add(f"{key}:", "", "```toml", to_toml(s).strip(), "```", "")
    report.add("</details>", "")


def scaling_table(episodes: pd.DataFrame, s: Scenario, counts: list[int], levels: dict[int, float],
                  starts: dict[int, float]) -> pd.DataFrame:
    """The finals (means over seeds) of a scaling study by size, beside its start and random-agent levels."""
    rows = []
    for n in counts:
        p = s.problem(n)
        row = {"agents": n, "grid": f"{p.side}×{p.side}", "T": p.horizon}
        row.update({a: float(per_seed(episodes, a, 1 - FINAL, 1, n).mean()) for a in ALGORITHMS})
        row[f"start (first {START_EPISODES} episodes, all)"] = starts[n]
        row["uniformly random agents"] = levels[n]
        rows.append(row)
    return pd.DataFrame(rows)


def figure_claims(report, episodes: pd.DataFrame, s: Scenario, key: str, name: str, level: float | np.ndarray, *,
                  underfoot: dict | None = None, alone: dict[str, float] | None = None,
                  alone_label: str = "square alone", state: str = STATE, line: str | None = None,
                  long: pd.DataFrame | None = None, start_effect: list[tuple[int, int]] | None = None,
                  mark: str = "", counterfactual: str = COUNTERFACTUAL,
                  quicr_only: bool = False, control: Control | None) -> list[tuple[str, str, str, bool]]:
    """Fig. 3's or 6's claims on one study (``key`` names the figure; ``s`` the study: the main runs or a
    variant): rule 1's budget test, then the claims, each verdict standing only as far as rule 1 lets it (``long``:
    the same study run longer, :data:`LONG_40`, whose settled learners decide), each row marked where it is
    :func:`degenerate`, the rows that favour a learner not testable where no learner has learned
    (:func:`untestable`). ``level``: the uniformly random agents' level, or one per seed (a layout per seed).
    ``start_effect`` gets (rows whose verdict at the budget the learned test's own-start part changes, rows): the
    count of :data:`START_READING`; ``mark`` opens every row's evidence (a sensitivity row's); ``counterfactual``:
    QUICR's, named in the rows that read it; ``quicr_only``: those rows (:func:`reads_quicr`) alone, for a
    :func:`whole_episode` study, whose other rows are the base study's; ``control``: the setting's single-agent
    control (:class:`Control`), whose failure sets every row aside. Returns the rows as printed
    (:func:`claims_table`)."""
    n = s.drivers.count[0]
    settled = {(a, n): settling(episodes, a) for a in ALGORITHMS}
    settling_table(report, settled, [n], s.learning.episodes)
    longer = prefix_settling(episodes, long, ALGORITHMS)
    if longer:
        report.add(f"Rule 1's long runs: the same seeds for {int(long['episode'].max()) + 1} episodes, whose first "
                   f"{s.learning.episodes} are these runs bit for bit; each learner's final at their end minus its "
                   "final at their half, and still rising by the same test: "
                   + ", ".join(f"{a} {settling_text(longer[a])}" for a in longer)
                   + "".join(f"; no long runs of {a} (the long runs do not continue its runs here)"
                             for a in ALGORITHMS if a not in longer) + ".", "")
    early = {a: per_seed(episodes, a, 0, EARLY) for a in ALGORITHMS}
    windows = {w: {a: per_seed(episodes, a, 0, w) for a in ALGORITHMS} for w in EARLY_SENSITIVITY}
    first = {a: first_episodes(episodes, a) for a in ALGORITHMS}

    def rows(final: dict[str, np.ndarray], dl_gain: tuple, gap: tuple, own_start: bool = True,
             early_windows: dict | None = None) -> list[tuple[str, str, str, frozenset]]:
        return [c for c in fig_claims(name, early, final, first, underfoot, dl_gain, level, gain_gap=gap, alone=alone,
                                      alone_label=alone_label, state=state, own_start=own_start,
                                      counterfactual=counterfactual, early_windows=early_windows)
                if reads_quicr(c) or not quicr_only]

    def pairs(rows_: list) -> list:
        return [(*c[:3], frozenset((a, n) for a in c[3])) for c in rows_]

    finals = {a: settled[(a, n)].final for a in ALGORITHMS}
    dl_gain = settled[("dl", n)].gain
    gap = gain_gap(settled[("dl", n)], settled[("quicr", n)])
    # The early window's sensitivity is printed in the rows as measured: the rows on the first episodes are not
    # re-read (rule 1 exempts them), so the re-reads below do without it.
    measured = rows(finals, dl_gain, gap, early_windows=windows)
    if start_effect is not None:
        start_effect.append((changed(measured, rows(finals, dl_gain, gap, own_start=False)), len(measured)))
    long_gain = longer["dl"].gain if "dl" in longer else dl_gain
    long_gap = gain_gap(longer["dl"], longer["quicr"]) if {"dl", "quicr"} <= set(longer) else gap
    long_rows = pairs(rows({**finals, **{a: v.final for a, v in longer.items()}}, long_gain, long_gap)) if longer else None
    # The Scope's re-read on the long runs: each learner still rising at their end raised by its gain there once more.
    long_extended = (pairs(rows({**finals, **{a: v.extended for a, v in longer.items()}}, long_gain, long_gap))
                     if longer else None)
    claims = rule1_budget(pairs(measured), pairs(rows({a: settled[(a, n)].extended for a in ALGORITHMS}, dl_gain, gap)),
                          settled, long_rows, {(a, n): v for a, v in longer.items()}, long_extended)
    reason = untestable({a: learned_status(finals[a], first[a], level) for a in ALGORITHMS})
    line = (line or STATE_LINE) + (RANDOM_LAYOUT if name == "Random" and np.ndim(level) == 0 else "")
    marks = [degenerate(c) for c in claims]
    claims = [(claim, mark + text, word) for claim, text, word in claims]
    return claims_table(report, claims, s, key, line=line, marks=marks, untestable=reason, control=control)


def changed(rows: list[tuple], others: list[tuple]) -> int:
    """How many of ``rows`` (claim, text, verdict, ...) have another verdict in ``others``, row for row."""
    return sum(1 for a, b in zip(rows, others, strict=True) if a[2] != b[2])


def prefix_settling(episodes: pd.DataFrame, long: pd.DataFrame | None, algorithms: tuple[str, ...],
                    drivers: int | None = None) -> dict[str, Settling]:
    """Rule 1's budget test of the long runs ``long`` (:class:`Settling` at their own end), by learner, for each of
    ``algorithms`` whose long runs begin as its runs in ``episodes`` bit for bit (at ``drivers``, when given) and
    have as many seeds: a run is a prefix of a longer one, so only then do they continue what rule 1 tested."""
    out = {}
    if long is None:
        return out
    for a in algorithms:
        runs, short = curves.seed_matrix(long, a)[0], curves.seed_matrix(episodes, a, drivers)[0]
        if runs.shape[0] == short.shape[0] and runs.shape[1] >= short.shape[1] \
                and np.array_equal(runs[:, :short.shape[1]], short):
            out[a] = settling(long, a)
    return out


def scaling_figure_claims(report, episodes: pd.DataFrame, s: Scenario, key: str, name: str, levels: dict[int, float],
                          counts: list[int], test: BudgetTest | None = None, *,
                          longer: dict[tuple[str, int], Settling] | None = None,
                          alone_gain: dict[str, float] | None = None, alone_label: str = "square alone",
                          state: str = STATE, line: str | None = None,
                          start_effect: list[tuple[int, int]] | None = None, counterfactual: str = COUNTERFACTUAL,
                          quicr_only: bool = False, control: Control | None
                          ) -> tuple[dict[tuple[str, int], Settling], list[tuple[str, str, str, bool]]]:
    """Fig. 4's or 7's claims on one study, under :func:`rule1_budget` with the long runs ``longer``
    (:func:`long_run_settling`; ``None`` or empty: no long runs), each row marked where it is :func:`degenerate`;
    returns rule 1's budget test of every (learner, size), and the rows as printed (:func:`claims_table`).
    ``start_effect``, ``counterfactual``, ``quicr_only`` and ``control`` (the setting's, run on its 40-agent
    problem): as :func:`figure_claims`'s."""
    settled = {(a, n): settling(episodes, a, n) for a in ALGORITHMS for n in counts}
    settling_table(report, settled, counts, s.learning.episodes)
    first = {(a, n): first_episodes(episodes, a, n) for a in ALGORITHMS for n in counts}
    longer = longer or {}

    def rows(final: dict[tuple[str, int], np.ndarray], own_start: bool = True) -> list[tuple[str, str, str, frozenset]]:
        return [c for c in scaling_claims(final, first, levels, counts, name, test, alone_gain=alone_gain,
                                          alone_label=alone_label, state=state, own_start=own_start,
                                          counterfactual=counterfactual)
                if reads_quicr(c) or not quicr_only]

    finals = {k: v.final for k, v in settled.items()}
    measured = rows(finals)
    if start_effect is not None:
        start_effect.append((changed(measured, rows(finals, own_start=False)), len(measured)))
    long_finals_ = {k: v.final for k, v in longer.items()}
    extended = {k: v.extended for k, v in settled.items()}
    long_extended = {k: v.extended for k, v in longer.items()}
    claims = rule1_budget(measured, rows(extended), settled, rows({**finals, **long_finals_}) if longer else None,
                          longer, rows({**finals, **long_extended}) if longer else None)
    reason = untestable({f"{a} at {n}": learned_status(finals[(a, n)], first[(a, n)], levels[n])
                         for a in ALGORITHMS for n in counts})
    line = (line or STATE_LINE) + (RANDOM_LAYOUT if name == "Random" else "")
    return settled, claims_table(report, claims, s, key, line=line, marks=[degenerate(c) for c in claims],
                                 untestable=reason, control=control)


#: The line above a claim table when the caller names no other.
STATE_LINE = "*State:* the claim table that follows rests on the learners' state (step, square), this package's addition."
#: Said above every Random claim table (the referee's minor 6): the studies fix one token layout.
RANDOM_LAYOUT = (" *Layout:* every Random study uses one token layout (`token_seed = 0`), so the CIs below cover "
                 "learning noise only, not the layout: each result is for that one layout.")


#: What a **degenerate** row is, said where the word is first used (the lead of the section): the Scope's rule 2,
#: the one rule of the traffic sections (``curves.favoured``), applied by :func:`favour`.
DEGENERATE = (
    "a claim row that favours a learner (it ends above, outperforms, learns faster or more quickly, keeps high "
    "performance: the *better* rows and rules 6, 9, 10 and 11) reads that learner's *learned* test, the Scope's rule 2 "
    "(`favour` in `analysis/gridworld.py`, the rule of the traffic sections): its final against the exact level of "
    f"uniformly random agents and against its own start (its mean over its first {START_EPISODES} episodes), paired "
    "over seeds. The row is **not consistent** when the data say the learner has not learned (its final significantly "
    "below either), and when the test cannot decide (a CI straddling 0) it is **degenerate** and gets **no verdict**, "
    "unless the row's own comparison is significantly against the sentence, which keeps its not consistent; "
    "otherwise the row's own rule decides. Its evidence cell then begins with \"degenerate\" and the learner whose "
    "test cannot decide. Rules 7 (\"performs poorly\"), 8 (a level near random agents') and 12 (a fall with the "
    "size) are claims on poor performance, decided by their own printed tests, with no degenerate override"
)


def degenerate(row: tuple) -> bool:
    """Whether a claim row (claim, evidence, verdict, ...) was marked degenerate by :func:`favour` (its evidence
    opens with :data:`DEGENERATE_MARK` and it has no verdict)."""
    return row[2] == curves.NO_VERDICT and row[1].startswith(DEGENERATE_MARK)


@dataclass(frozen=True)
class DiscountRun:
    """One learner's per-seed finals and starts in a square-alone study of Fig. 3 or 6 at one discount.

    Attributes:
        tokens: ``Edge`` or ``Random``.
        gamma: the learners' discount (1: the undiscounted square-alone study, :data:`SQUARE`).
        algorithm: the learner.
        final, start: per-seed means over the last 10 % and the first :data:`START_EPISODES` episodes, by seed.
        undiscounted: the same seeds' finals at γ = 1 (the same draws), for the paired difference.
        level: the uniformly random agents' level.
    """

    tokens: str
    gamma: float
    algorithm: str
    final: np.ndarray
    start: np.ndarray
    undiscounted: np.ndarray
    level: float

    @property
    def status(self) -> Outcome:
        """The Scope's rule 2 on the learner (:func:`learned_status`)."""
        return learned_status(self.final, self.start, self.level)


def discount_runs(data: dict, specs: dict[str, Scenario], levels: dict[str, float]) -> list[DiscountRun]:
    """The :class:`DiscountRun` of every learner of Figs. 3 and 6 with the square alone, at γ = 1 and at each of
    :data:`DISCOUNTS`."""
    runs = []
    for key, tokens in (("grid_edge_40", "Edge"), ("grid_random_40", "Random")):
        studies = [(1.0, SQUARE[key])] + [(g, DISCOUNTED[(key, g)]) for g in DISCOUNTS]
        base = data[SQUARE[key]][0]
        for gamma, study in studies:
            if specs[study].options.discount != gamma:
                raise ValueError(f"{study} runs with discount {specs[study].options.discount}, expected {gamma}")
            episodes = data[study][0]
            for a in ALGORITHMS:
                runs.append(DiscountRun(tokens, gamma, a, per_seed(episodes, a, 1 - FINAL, 1),
                                        first_episodes(episodes, a), per_seed(base, a, 1 - FINAL, 1), levels[tokens]))
    return runs


def discount_table(runs: list[DiscountRun]) -> pd.DataFrame:
    """The square-alone runs by tokens, γ and learner: start, final, the learned test and the change from γ = 1."""
    return pd.DataFrame([{
        "tokens": r.tokens, "γ": f"{r.gamma:g}", "algorithm": r.algorithm,
        f"own start (first {START_EPISODES})": f"{r.start.mean():.3f}",
        "final": f"{r.final.mean():.3f} ± {r.final.std(ddof=1):.3f}",
        "final − random agents": diff_text(_above_level(r.final, r.level)),
        "final − own start": diff_text(paired(r.final, r.start)),
        "learned (rule 2)": STATUS[r.status],
        "final − final at γ = 1": "—" if r.gamma == 1 else diff_text(paired(r.final, r.undiscounted)),
    } for r in runs])


def listed(items: list[str] | tuple[str, ...]) -> str:
    """``a, b and c``: the items in order, the last two joined by "and"."""
    return ", ".join(items[:-1]) + (" and " if len(items) > 1 else "") + items[-1]


def discount_reading(runs: list[DiscountRun], judged: list[str]) -> str:
    """What the discounted square-alone runs give, read by rule 2 (computed from :func:`discount_runs`): at each γ,
    the learners that have learned, and those whose final lies above their final at γ = 1; ``judged``: the parts of
    the section that judge the seed's claims on discounted runs."""
    parts = []
    for gamma in (1.0, *DISCOUNTS):
        at = [r for r in runs if r.gamma == gamma]
        has = [f"{r.algorithm} ({r.tokens})" for r in at if r.status is True]
        not_yet = [f"{r.algorithm} ({r.tokens})" for r in at if r.status is False]
        text = (f"at γ = {gamma:g} the learners that have learned (final above random agents and above their own "
                f"start) are {', '.join(has) or 'none'}; not learned (below either): {', '.join(not_yet) or 'none'}")
        if gamma != 1:
            up = [f"{r.algorithm} ({r.tokens})" for r in at if above(paired(r.final, r.undiscounted))]
            text += f"; final above the same learner's at γ = 1 (rule 2, paired): {', '.join(up) or 'none'}"
        parts.append(text)
    pairs = [f"{r.tokens} at γ = {r.gamma:g}" for r in runs if r.algorithm == "quicr" and r.status is True]
    tail = ("QUICR has learned with the square alone in: " + ", ".join(pairs) if pairs else
            "QUICR has learned with the square alone at no (tokens, γ) run here")
    where = listed(judged) if judged else "no part"
    return ("Read by rule 2: " + "; ".join(parts) + f". So {tail}. The square-alone claim rows at γ = 1 (the seed's "
            "notation) read the undiscounted runs; the same claims, by the same rules and under the same guards (the "
            "single-agent control of each setting, below), are "
            f"judged on the discounted runs as rows of their own, whose claim names the discount, in {where}: one "
            f"sensitivity over γ, each such claim marked \"{GAMMA_MARK}\", not one verdict setting per discount (the "
            "lead's table gives each sentence's word across the discounts).")


#: Seeds of the single-agent control (:func:`single_agent_controls`): 20, so that a paired sign-flip p can fall below
#: the Holm thresholds of the verdict table (over 10 it cannot go below 0.002).
SOLO_SEEDS = 20
#: The settings the section's claim rows are judged in, as the single-agent control varies them: (the state is
#: (step, square), the discount γ, the token pay is eq. 11 read literally). Every one is run for Edge and Random
#: tokens (:func:`single_agent_controls`); the discounts of Figs. 4 and 7 are among those of Figs. 3 and 6.
CONTROL_SETTINGS = ((True, 1.0, False), (False, 1.0, False), *((False, g, False) for g in DISCOUNTS),
                    (True, 1.0, True))


def lone(p: GridProblem) -> GridProblem:
    """``p``'s grid, horizon, token values and pay with one agent (the Random layout is the 40-agent one, not the
    layout one agent would draw)."""
    return GridProblem(p.side, 1, p.horizon, p.values, p.token_pay)


@dataclass(frozen=True)
class Control:
    """The single-agent control of one setting: a lone Q-learner (:func:`lone`) with the setting's tokens, state,
    discount and token pay. With one agent Q's, local Q's and QUICR's rewards are the same (the counterfactual
    without the agent observes nothing), so it has no multiagent reward in it: where it ends below uniformly random
    agents (one random walker), Q-learning itself fails on the setting's problem, and no claim of the setting is
    testable here (:data:`NOT_TESTABLE_RULE`).

    Attributes:
        tokens: ``Edge`` or ``Random``.
        timed: the state is (step, square); False: the square alone.
        gamma: the discount.
        per_agent: the token pay is eq. 11 read literally (``token_pay = "per_agent"``).
        performance: the lone learner's performance, shape ``(seeds, episodes)``.
        level: one random walker's exact level (:func:`random_level`), or one per seed, shape ``(seeds,)``, when
            each seed has its own token layout (``layouts``).
        layouts: seed k runs on the Random layout of ``token_seed = k`` (Fig. 6's layout rows).
    """

    tokens: str
    timed: bool
    gamma: float
    per_agent: bool
    performance: np.ndarray
    level: float | np.ndarray
    layouts: bool = False

    @property
    def final(self) -> np.ndarray:
        return _final(self.performance)

    @property
    def start(self) -> np.ndarray:
        return _first(self.performance)

    @property
    def vs_random(self) -> tuple:
        """Final − the random walker's level, paired over seeds (:func:`paired`)."""
        return paired(self.final, np.broadcast_to(np.asarray(self.level, dtype=float), self.final.shape))

    @property
    def below_walker(self) -> bool:
        """Its final lies below the random walker's level by rule 2 (:func:`below`), by whatever amount."""
        return below(self.vs_random)

    @property
    def fails(self) -> bool:
        """The control fails (:data:`NOT_TESTABLE_RULE`): its final lies below the random walker's level by rule 2
        and by more than rule 3's margin, the CI of final − walker wholly below −``curves.MARGIN``: a failure of
        practical size, not a shortfall of a few hundredths."""
        return self.below_walker and self.vs_random[2] < -curves.MARGIN

    @property
    def short(self) -> bool:
        """Below the walker by rule 2 but not by the margin (:attr:`fails` False): its setting is judged as usual,
        its rows noting the shortfall (:meth:`short_note`)."""
        return self.below_walker and not self.fails

    @property
    def state(self) -> str:
        return "(step, square)" if self.timed else "square alone"

    @property
    def pay(self) -> str:
        return "once per agent on it (eq. 11 read literally)" if self.per_agent else "once"

    @property
    def setting(self) -> str:
        """``Edge, square alone, γ = 1, token paid once``."""
        tokens = "Random, one layout per seed" if self.layouts else self.tokens
        return f"{tokens}, {self.state}, γ = {self.gamma:g}, token paid {self.pay}"

    def level_text(self) -> str:
        level = np.asarray(self.level, dtype=float)
        return f"{float(level):.3f}" if level.ndim == 0 else f"{level.min():.3f}–{level.max():.3f}"

    def reason(self) -> str:
        """The text that opens the evidence of a row this control sets aside (:func:`claims_table`)."""
        return (f"the single-agent control of this setting fails ({section_number('gridworld', 1)}: a lone "
                f"Q-learner with the same tokens, state, discount and token pay ends at {self.final.mean():.3f} "
                f"against one random walker's {self.level_text()}, {ci_text('lone Q', 'random walker', self.vs_random)}"
                f", below it by rule 2 and by more than rule 3's margin, its CI wholly below −{curves.MARGIN:g}), so no "
                "claim of this setting is testable here; ")

    def short_note(self) -> str:
        """The text that closes the evidence of a row whose setting's control is below the walker by less than the
        margin (:attr:`short`): the row is judged as usual. Its CI is printed without its p, which no verdict rests on."""
        return (f"; the single-agent control of this setting ends below one random walker by less than rule 3's margin "
                f"({ci_text('lone Q', 'random walker', self.vs_random[:3])}, its CI not wholly below "
                f"−{curves.MARGIN:g}; {section_number('gridworld', 1)}), so the setting is judged as usual")


def single_agent_controls(problems: dict[tuple[str, bool], GridProblem], s: Scenario, *, seeds: int,
                          episodes: int) -> dict[tuple[str, bool, float, bool], Control]:
    """The single-agent control of every setting judged (:data:`CONTROL_SETTINGS`), for each problem of
    ``problems`` (keyed (tokens, whether eq. 11 is read literally), the 40-agent problems): ``seeds`` trials of the
    study's seed, ``episodes`` episodes. Keyed (tokens, timed, γ, per agent)."""
    out = {}
    for (tokens, per_agent), p in problems.items():
        one = lone(p)
        level = random_level(one)
        for timed, gamma, literal in CONTROL_SETTINGS:
            if literal == per_agent:
                perf = train_grid(one, "q", episodes, seed=s.learning.seed, trials=seeds, config=s.learning_config(),
                                  observe_time=timed, discount=gamma).performance
                out[(tokens, timed, gamma, per_agent)] = Control(tokens, timed, gamma, per_agent, perf, level)
    return out


def layout_control(s: Scenario, seeds: int) -> Control:
    """The single-agent control of Fig. 6's layout rows (:func:`layout_runs`): seed k's lone Q-learner on the Random
    layout of ``token_seed = k``, trial k of the study's seed, the study's episodes, state (step, square), each seed
    read against its own layout's random walker."""
    n = s.drivers.count[0]
    perf, levels = [], []
    for k in range(seeds):
        one = lone(replace(s, options=replace(s.options, token_seed=k)).problem(n))
        levels.append(random_level(one))
        perf.append(train_grid(one, "q", s.learning.episodes, seed=s.learning.seed, trials=[k],
                               config=s.learning_config()).performance[0])
    return Control("Random", True, 1.0, False, np.array(perf), np.array(levels), layouts=True)


def single_agent_table(controls: list[Control]) -> pd.DataFrame:
    """The controls by setting: own start, final, final against the random walker and its own start, learned, and
    whether the control fails (below the random walker by rule 2), which sets the setting's claim rows aside."""
    return pd.DataFrame([{
        "tokens": "Random, a layout per seed" if c.layouts else c.tokens, "state": c.state, "γ": f"{c.gamma:g}",
        "token pay": c.pay, "seeds × episodes": f"{c.performance.shape[0]} × {c.performance.shape[1]}",
        f"own start (first {START_EPISODES})": f"{c.start.mean():.3f}",
        "final": f"{c.final.mean():.3f} ± {c.final.std(ddof=1):.3f}",
        "random walker": c.level_text(),
        "final − random walker": diff_text(c.vs_random),
        "final − own start": diff_text(paired(c.final, c.start)),
        "learned (rule 2)": STATUS[learned_status(c.final, c.start, c.level)],
        f"fails (below the walker, CI wholly below −{curves.MARGIN:g}): its setting's rows not testable":
            "yes" if c.fails else "no, below by less than the margin" if c.short else "no",
    } for c in controls])


def control_states(controls: list[Control]) -> dict[str, list[float]]:
    """The states of ``controls`` and the discounts each is run at, in :data:`CONTROL_SETTINGS`' order."""
    out: dict[str, list[float]] = {}
    for c in controls:
        if c.gamma not in out.setdefault(c.state, []):
            out[c.state].append(c.gamma)
    return out


def single_agent_reading(controls: list[Control]) -> str:
    """Where each control ends against the random walker (rule 2, paired over seeds), and which settings that sets
    aside, computed."""
    def side(c: Control) -> str:
        return "below" if c.fails else "short" if c.short else "above" if above(c.vs_random) else "not told apart from"

    labels = {"below": f"below the random walker by more than rule 3's margin (its CI wholly below −{curves.MARGIN:g})",
              "short": f"below the random walker by less than rule 3's margin (its CI not wholly below "
                       f"−{curves.MARGIN:g})",
              "above": "above the random walker", "not told apart from": "not told apart from the random walker"}
    groups: dict[str, list[str]] = {}
    for c in controls:
        groups.setdefault(side(c), []).append(c.setting)
    order = [w for w in labels if w in groups]
    text = ("Read by rule 2 (paired over seeds), the lone Q-learner ends "
            + ", ".join(f"{labels[where]} in {len(groups[where])} setting"
                        f"{'' if len(groups[where]) == 1 else 's'} ({'; '.join(groups[where])})" for where in order)
            + ".")
    failed = groups.get("below", [])
    if failed:
        text += (f" So in {'that setting' if len(failed) == 1 else f'those {len(failed)} settings'} a lone Q-learner "
                 "ends below one random walker by a difference of practical size, with no other agent and no "
                 "multiagent reward in the problem, and "
                 f"every claim row of {'it' if len(failed) == 1 else 'them'} (each figure's, at every size, with "
                 "either counterfactual, whatever its "
                 "rule) reads **not testable here** (the rule at the top of the section); the other settings are "
                 "judged as they are.")
    else:
        text += " So no setting's control fails, and every setting is judged as it is."
    if "short" in groups:
        text += (f" A control below the walker by less than the margin ({'; '.join(groups['short'])}) does not fail: "
                 f"its CI reaches inside rule 3's equivalence margin, ±{curves.MARGIN:g}, so the shortfall is not "
                 "shown to be of practical size, and its setting is judged as usual, each of its claim rows noting "
                 "the shortfall.")
    return text


def layout_runs(s: Scenario, seeds: int) -> tuple[pd.DataFrame, np.ndarray]:
    """Fig. 6 with one token layout per seed (the referee's minor 14): seed ``k``'s runs, every learner, on the
    Random layout of ``token_seed = k``, trial ``k`` of the study's seed, for the study's episodes, state (step,
    square). Returns the tidy episodes table (a study's columns) and each seed's uniformly random agents' level,
    shape ``(seeds,)``; the rows of one seed are paired across learners, as in a study."""
    n = s.drivers.count[0]
    frames, levels = [], np.zeros(seeds)
    for k in range(seeds):
        p = replace(s, options=replace(s.options, token_seed=k)).problem(n)
        levels[k] = random_level(p)
        for a in ALGORITHMS:
            perf = train_grid(p, a, s.learning.episodes, seed=s.learning.seed, trials=[k],
                              config=s.learning_config()).performance[0]
            frames.append(pd.DataFrame({"algorithm": a, "drivers": n, "seed": k, "episode": np.arange(perf.size),
                                        "performance": perf}))
    return pd.concat(frames, ignore_index=True), levels


#: How the claims of :func:`layout_runs` name their setting: the main runs' state, a layout per seed.
LAYOUT_STATE = "state: step and square; tokens: one Random layout per seed"


def layouts(report, s: Scenario, main: list[tuple[str, str, str, bool]], seeds: int,
            effect: list[tuple[int, int]], control: Control) -> None:
    """Fig. 6's claims again on :func:`layout_runs`, each row marked a sensitivity of the main table's (whose one
    layout gives the verdict), and which of the seed's sentences change their verdict, computed (``main``: the main
    runs' rows as printed; ``effect``: :func:`figure_claims`'s count; ``control``: :func:`layout_control`)."""
    episodes, levels = layout_runs(s, seeds)
    report.add(f"**Fig. 6 with one token layout per seed** (`layout_runs`: seed k on the Random layout of "
               f"`token_seed = k`, k = 0–{seeds - 1}, every learner, {s.learning.episodes} episodes, state (step, "
               "square), computed with the section; each seed's final is read against its own layout's uniformly "
               f"random agents' level, {levels.min():.3f} to {levels.max():.3f}). Each row is a sensitivity of the "
               "main table's, whose one layout gives the sentence's verdict:", "")
    rows = figure_claims(report, episodes, s, "grid_random_40", "Random", levels, state=LAYOUT_STATE,
                         line="*Layout:* one Random layout per seed; the state is (step, square), as in the main runs.",
                         start_effect=effect, mark=f"{SENSITIVITY} ", control=control)
    one = {r[0].split(f" {VARIANT} ")[0]: r[2] for r in main}
    each = {r[0].split(f" {VARIANT} ")[0]: r[2] for r in rows}
    shared = [k for k in each if k in one]
    moved = [f"{k}: {one[k].strip('*')} → {each[k].strip('*')}" for k in shared if one[k] != each[k]]
    report.add(f"With one layout per seed, {len(shared) - len(moved)} of Fig. 6's {len(shared)} sentences judged both "
               "ways keep their verdict" + ("; changed: " + "; ".join(moved) if moved else "") + ".", "")


def state_ablation(p: GridProblem, s: Scenario, *, seeds: int, episodes: int) -> dict[tuple[str, bool], object]:
    """Every learner trained with the state (step, square) (``True``) and the square alone, as
    :func:`~quicr_traffic.learners.train_grid` results (performance, final Q-tables, and visit counts over the
    last 10 % of the episodes, for the shuttling measure and the visit maps)."""
    return {(a, timed): train_grid(p, a, episodes, seed=s.learning.seed, trials=seeds, config=s.learning_config(),
                                   observe_time=timed, visit_episodes=max(1, episodes // 10))
            for a in ALGORITHMS for timed in (True, False)}


def _first(perf: np.ndarray) -> np.ndarray:
    return perf[:, :START_EPISODES].mean(axis=1)


def _final(perf: np.ndarray) -> np.ndarray:
    return perf[:, -max(1, perf.shape[1] // 10):].mean(axis=1)


def ablation_table(runs: dict[tuple[str, bool], np.ndarray], level: float) -> pd.DataFrame:
    """First :data:`START_EPISODES` episodes and last 10 % with and without the step, and the two tests of
    :func:`ablation_fails`."""
    fails = ablation_fails(runs, level)
    rows = []
    for a in ALGORITHMS:
        timed, alone = runs[(a, True)], runs[(a, False)]
        rows.append({
            "algorithm": a,
            f"(step, square): first {START_EPISODES} episodes": float(_first(timed).mean()),
            "(step, square): last 10 %": float(_final(timed).mean()),
            f"square alone: first {START_EPISODES} episodes": float(_first(alone).mean()),
            "square alone: last 10 %": float(_final(alone).mean()),
            "with − without, last 10 %": diff_text(paired(_final(timed), _final(alone))),
            "square alone − random agents, last 10 %": diff_text(_above_level(_final(alone), level)),
            "fails without the step": "yes" if fails[a] else "no",
        })
    return pd.DataFrame(rows)


def _above_level(values: np.ndarray, level: float) -> tuple:
    return paired(values, np.full(values.shape, level))


def ablation_fails(runs: dict[tuple[str, bool], np.ndarray], level: float) -> dict[str, bool]:
    """A learner *fails without the step* when its final with the square alone is not above the random-policy level
    (:func:`above` on the per-seed difference) and is below its final with the step (:func:`above` on the pair)."""
    return {a: not above(_above_level(_final(runs[(a, False)]), level))
            and above(paired(_final(runs[(a, True)]), _final(runs[(a, False)]))) for a in ALGORITHMS}


def ablation_reading(runs: dict[tuple[str, bool], np.ndarray], level: float, seeds: int, episodes: int,
                     enough: bool) -> str:
    """The sentence on the state printed above every claim table, read from the ablation.

    Without the step a learner ends *above* the random agents' level when its final with the square alone is above
    it by rule 2, *at or below* it when its mean is not above it and rule 2 does not put it above, and is *not told
    apart* from it otherwise (a mean above, not by rule 2). ``enough``: the ablation meets rule 1's seed count; below
    it the sentence says that it is descriptive.
    """
    alone = {a: float(_final(runs[(a, False)]).mean()) for a in ALGORITHMS}
    timed = {a: float(_final(runs[(a, True)]).mean()) for a in ALGORITHMS}
    high = [a for a in ALGORITHMS if above(_above_level(_final(runs[(a, False)]), level))]
    low = [a for a in ALGORITHMS if a not in high and alone[a] <= level]
    unclear = [a for a in ALGORITHMS if a not in high and a not in low]
    head = ("**State:** each figure's first claim table below rests on the learners' state (step, square), this "
            f"package's addition; the seed's state is the square alone, judged in the tables after it. In the ablation of {section_number('gridworld', 1)} ({seeds} seeds × {episodes} episodes, Edge, "
            "40 agents" + ("" if enough else f"; below rule 1's {curves.MIN_SEEDS} seeds, so descriptive") + "), "
            "without the step ")
    count = ("every learner ends" if len(low) == len(ALGORITHMS) else "no learner ends" if not low else
             f"{len(low)} of {len(ALGORITHMS)} learners end")
    parts = [f"{count} at or below the level of uniformly random agents, {level:.3f}"
             + ((": " + ", ".join(f"{a} {alone[a]:.3f} (with the step {timed[a]:.3f})" for a in low)) if low else "")]
    parts += [f"{a} ends at {alone[a]:.3f} against random agents' {level:.3f}, above it by rule 2 (with the step "
              f"{timed[a]:.3f})" for a in high]
    parts += [f"{a} ends at {alone[a]:.3f} against random agents' {level:.3f}, not above it by rule 2 (with the step "
              f"{timed[a]:.3f})" for a in unclear]
    return head + "; ".join(parts) + "."



@dataclass(frozen=True)
class SeedStateRun:
    """One figure's runs with the seed's state (the square alone), as the section's lead sums them up.

    Attributes:
        label: the figure, e.g. ``Fig. 3 (Edge)``.
        quicr: at each size, (agents, QUICR's mean final, the uniformly random agents' level, QUICR's per-seed final
            minus that level as a :func:`paired` tuple).
        learned: the learners that have *learned* (:func:`learned`) and the sizes where they have.
        rows: the figure's claim rows with the square alone, as printed (:func:`claims_table`).
        main: the same figure's claim rows with (step, square), as printed.
        discounted: (γ, the figure's claim rows with the square alone and that discount, as printed), one per
            discount the figure was judged at (:data:`DISCOUNTED`, :data:`DISCOUNTED_SCALING`); empty when none.
    """

    label: str
    quicr: list[tuple[int, float, float, tuple]]
    learned: dict[str, list[int]]
    rows: list[tuple[str, str, str, bool]]
    main: list[tuple[str, str, str, bool]]
    discounted: tuple[tuple[float, list[tuple[str, str, str, bool]]], ...] = ()


def seed_state_run(label: str, episodes: pd.DataFrame, levels: dict[int, float], rows: list, main: list,
                   discounted: tuple[tuple[float, list], ...] = ()) -> SeedStateRun:
    """The :class:`SeedStateRun` of one figure's study with the square alone (``episodes``; ``levels``: the uniformly
    random agents' level at each of its sizes; ``discounted``: the figure's rows at each discount)."""
    quicr = []
    has: dict[str, list[int]] = {}
    sizes = sorted(levels)
    for n in sizes:
        at = n if len(sizes) > 1 else None
        final = per_seed(episodes, "quicr", 1 - FINAL, 1, at)
        quicr.append((n, float(final.mean()), levels[n], _above_level(final, levels[n])))
        for a in ALGORITHMS:
            if learned(a, per_seed(episodes, a, 1 - FINAL, 1, at), first_episodes(episodes, a, at), levels[n])[0]:
                has.setdefault(a, []).append(n)
    return SeedStateRun(label, quicr, has, rows, main, discounted)


def control_lead(controls: list[Control]) -> str:
    """The lead's item on the single-agent controls (:class:`Control`): the settings whose control fails, with its
    figures, and so are not testable here, and how the others end, computed."""
    failed = [c for c in controls if c.fails]
    others = [c for c in controls if not c.fails]
    up = sum(1 for c in others if above(c.vs_random))
    short = [c for c in others if c.short]
    apart = len(others) - up - len(short)
    ends = listed([part for part, k in (
        (f"ends above the walker in {up}", up),
        (f"ends below it by less than rule 3's margin in {len(short)} ("
         + "; ".join(f"{c.setting}: {ci_text('lone Q', 'random walker', c.vs_random[:3])}" for c in short)
         + ")", len(short)),
        (f"is not told apart from it in {apart}", apart)) if k]) if others else ""
    judged = (f" {'That setting is' if len(short) == 1 else 'Those settings are'} judged as usual, each of "
              "its rows noting the shortfall." if short else "")
    text = (f"* The single-agent control of every setting judged ({section_number('gridworld', 1)}: a lone Q-learner "
            "with the setting's tokens, state, discount and token pay) ")
    if failed:
        text += (f"ends below one uniformly random walker by rule 2 and by more than rule 3's margin (its CI wholly "
                 f"below −{curves.MARGIN:g}) in "
                 + "; ".join(f"{c.setting} ({c.final.mean():.3f} against {c.level_text()})" for c in failed)
                 + f", so every claim row of {'that setting' if len(failed) == 1 else 'those settings'} reads **not "
                 "testable here**")
    else:
        text += f"ends below one uniformly random walker by more than rule 3's margin in no setting"
    return text + (f"; of the other {len(others)} it {ends} (rule 2)." if others else ".") + judged


def seed_state_lead(runs: list[SeedStateRun], literal: str, discounted: list[DiscountRun] = (),
                    control: str = "", whole: list[WholeEpisodeRun] = ()) -> list[str]:
    """The lead of the section (Markdown lines): the claims judged with the seed's own state, computed from their
    rows. Where QUICR ends against uniformly random agents at each figure's sizes (rule 2), which learners have
    learned at all, the tally of the rows' verdicts and how many are :func:`degenerate` (the word defined here), and
    the seed's sentences on QUICR with their verdict in both states. ``literal`` names where eq. 11 read literally
    is judged; ``discounted``: the square-alone runs of Figs. 3 and 6 with a discount (:func:`discount_runs`), whose
    QUICR finals a last item sums up; ``control``: the item on the single-agent controls (:func:`control_lead`), last;
    ``whole``: the figures' runs read with the seed's definition of QUICR's counterfactual (:class:`WholeEpisodeRun`),
    whose words the table gives, this package's variant's beside them where they differ (a sensitivity reading), and
    whose QUICR finals each figure's item gives beside the variant's. The table has no claim and verdict columns, so
    the verdict table does not gather it twice."""
    def side(ci: tuple) -> str:
        return "below" if below(ci) else "above" if above(ci) else "not told apart from"

    seed_runs = {(w.label, w.setting): w for w in whole}
    places = []
    for run in runs:
        sizes = [n for n, *_ in run.quicr]
        finals = ", ".join(f"{final:.3f}" for _, final, _, _ in run.quicr)
        randoms = ", ".join(f"{level:.3f}" for _, _, level, _ in run.quicr)
        sides = {side(ci) for *_, ci in run.quicr}
        where = (f"{next(iter(sides))} them by rule 2" if len(sides) == 1 else
                 "; ".join(f"{side(ci)} them at {n}" for n, *_, ci in run.quicr) + " (rule 2)")
        cis = ", ".join(f"{ci_text('QUICR', 'random agents', ci[:3])}" for *_, ci in run.quicr) if len(sizes) == 1 else ""
        agents = f"{sizes[0]} agents" if len(sizes) == 1 else f"{', '.join(map(str, sizes))} agents"
        learners = "; ".join(f"{a} at {', '.join(map(str, ns))}" for a, ns in run.learned.items()) or "none"
        seed_reading = ""
        if (w := seed_runs.get((run.label, "square alone"))) is not None:
            at_level = {n: level for n, _, level, _ in run.quicr}
            by_side: dict[str, list[int]] = {}
            for n, _, final in w.finals:
                by_side.setdefault(side(_above_level(final, at_level[n])), []).append(n)
            seed_reading = (", with the seed's definition of its counterfactual at "
                            + ", ".join(f"{final.mean():.3f}" for _, _, final in w.finals) + (
                                f", {next(iter(by_side))} them by rule 2" if len(by_side) == 1 else " ("
                                + ", ".join(f"{where_} them at {listed([str(n) for n in ns])}"
                                            for where_, ns in by_side.items()) + ", by rule 2)"))
        places.append(f"* {run.label}, {agents}: QUICR (this package's variant) at {finals} against uniformly random "
                      f"agents' {randoms}, {where}" + (f" ({cis})" if cis else "") + seed_reading
                      + f"; learners that have learned (Q, local Q, DL and this package's variant of QUICR): "
                      f"{learners}.")
    quicr = [r for r in discounted if r.algorithm == "quicr" and r.gamma != 1]
    if quicr:
        places.append(f"* Figs. 3 and 6 with the square alone and a discount ({section_number('gridworld', 1)}): QUICR "
                      "(this package's variant; the seed's definition's finals are in the comparison of the two "
                      "below) at "
                      + "; ".join(f"{r.tokens}, γ = {r.gamma:g}: {r.final.mean():.3f} against random agents' "
                                  f"{r.level:.3f} ({STATUS[r.status]})" for r in quicr) + ".")
    if control:
        places.append(control)
    rows = [r for run in runs for r in run.rows]

    def tally(rows_: list) -> str:
        counts = {w: sum(1 for r in rows_ if r[2].strip("*") == w) for w in (*curves.VERDICT_WORDS, curves.NOT_TESTABLE)}
        return ", ".join(f"{k} {w}" for w, k in counts.items() if k)

    marked = sum(1 for r in rows if r[3])
    gammas = sorted({g for run in runs for g, _ in run.discounted})
    at_gamma = {g: [r for run in runs for h, rows_ in run.discounted if h == g for r in rows_] for g in gammas}
    figures = {g: [run.label for run in runs if any(h == g for h, _ in run.discounted)] for g in gammas}
    judged: dict[tuple[str, ...], list[float]] = {}  # the discounts by the figures judged at them
    for g in gammas:
        judged.setdefault(tuple(figures[g]), []).append(g)
    with_discount = "".join(
        f" With the square alone and γ = {g:g} ({listed(figures[g])}): {len(at_gamma[g])} "
        f"row{'' if len(at_gamma[g]) == 1 else 's'}, "
        f"{sum(1 for r in at_gamma[g] if r[3])} degenerate; {tally(at_gamma[g])}." for g in gammas)

    def cell(row: tuple[str, str, str, bool] | None) -> str:
        return "—" if row is None else row[2].strip("*") + (", **degenerate**" if row[3] else "")

    def seed_word(label: str, setting: str, sentence: str) -> tuple | None:
        run_ = seed_runs.get((label, setting))
        return None if run_ is None else next((r for r in run_.whole if r[0].split(f" {VARIANT} ")[0] == sentence), None)

    def both(label: str, setting: str, sentence: str, row: tuple | None) -> str:
        # The seed's definition's word, and this package's variant's in brackets where it gives another.
        seed_row = seed_word(label, setting, sentence)
        if seed_row is None:
            return cell(row) + " (this package's variant)" if row is not None else "—"
        return cell(seed_row) + ("" if row is None or cell(row) == cell(seed_row) else f" (variant: {cell(row)})")

    def seed_or_variant(label: str, setting: str, sentence: str, row: tuple) -> str:
        seed_row = seed_word(label, setting, sentence)
        return (seed_row or row)[2].strip("*")

    def by_sentence(rows_: list) -> dict[str, tuple]:
        return {r[0].split(f" {VARIANT} ")[0]: r for r in rows_}

    table = []
    for run in runs:
        main = by_sentence(run.main)
        gamma_rows = {g: by_sentence(rows_) for g, rows_ in run.discounted}
        for row in run.rows:
            sentence = row[0].split(f" {VARIANT} ")[0]
            if "QUICR" in sentence:
                at = {g: gamma_rows.get(g, {}).get(sentence) for g in gammas}
                table.append({"figure": run.label, "the seed's sentence": sentence,
                              "square alone (the seed's state)": both(run.label, "square alone", sentence, row),
                              **{f"square alone, γ = {g:g}": both(run.label, f"square alone, γ = {g:g}", sentence, r)
                                 for g, r in at.items()},
                              **({"across the discounts (γ < 1), the seed's definition": across_gammas(
                                  {g: seed_or_variant(run.label, f"square alone, γ = {g:g}", sentence, r)
                                   for g, r in at.items() if r is not None})} if gammas else {}),
                              "(step, square) (this package's)": both(run.label, "(step, square)", sentence,
                                                                      main.get(sentence))})
    lines = [
        ("**The seed's own setting first: learners that see the square alone.** The seed's learners observe \"its grid "
         "coordinate\", the square alone; this package's main runs add the step, so that a learner sees (step, "
         "square). Every claim of this section is judged in both states (and with eq. 11 read literally, "
         f"{literal})" + "".join(f"; the claims of {listed(labels)} also with the square alone and a discount, "
                                 f"γ = {listed([f'{g:g}' for g in gs])}, which the seed's footnote 2 allows"
                                 for labels, gs in judged.items())
         + ". QUICR's verdicts in the table below are those of the seed's definition of its counterfactual (Sec. 3.3: "
         "the agent removed for the whole episode); this package's variant (the agent removed at the current step "
         "only), judged in every such setting too, is a sensitivity reading, its word in brackets where it gives "
         "another, and the next part of this lead compares the two. With the square alone, undiscounted (γ = 1, the "
         "seed's notation), at each figure's budget:"),
        "",
        *places,
        "",
        (f"Of the {len(rows)} claim rows with the square alone and γ = 1 (QUICR's with this package's variant), {marked} "
         f"{'is' if marked == 1 else 'are'} degenerate and so get{'s' if marked == 1 else ''} **no verdict**, where, "
         f"by this section's definition, {DEGENERATE}. All {len(rows)} rows: {tally(rows)}.{with_discount} The "
         "seed's sentences on QUICR, as judged in the two states" + (", and in the seed's with a discount" if gammas else "")
         + ", with the seed's definition of the counterfactual and this package's variant's word in brackets where "
           "it differs (the rows below each figure give the evidence):"),
        "",
    ]
    from analysis.text import markdown_table

    return lines + [markdown_table(pd.DataFrame(table)), ""] if table else lines


#: The rules of the rows that favour a learner (it ends above, outperforms, learns faster, keeps high performance),
#: as a claim names its rule ("(rule: 9)"): the rows :data:`NOT_TESTABLE_RULE` reads as not testable here. The other
#: rules (7, 8, 12, and the signature's 2) are claims on poor performance or on where agents stand.
FAVOURING = ("better", "6", "9", "10", "11")
#: The mark that opens the evidence of a row :data:`NOT_TESTABLE_RULE` sets aside.
NOT_TESTABLE_MARK = f"**{curves.NOT_TESTABLE}**"


def favours(claim: str) -> bool:
    """Whether a claim row favours a learner: the rule it names (``(rule: 10)``) is one of :data:`FAVOURING`."""
    named = re.search(r"\(rule: (\w+)", claim)
    return named is not None and named.group(1) in FAVOURING


def untestable(status: dict[str, Outcome]) -> str | None:
    """:data:`NOT_TESTABLE_RULE` on one setting: the reason its rows that favour a learner are not testable here,
    when every learner (at every size; ``status`` by name, :func:`learned_status`) has not learned, the data say
    so (its final significantly below the uniformly random agents' level or its own start); None otherwise."""
    if not status or any(v is not False for v in status.values()):
        return None
    return (f"no learner has learned in this setting (every one's final is significantly below the uniformly random "
            f"agents' level or its own start, by rule 2: {', '.join(status)}), so a claim that favours one is not "
            "testable here; ")


def across_gammas(words: dict[float, str]) -> str:
    """One seed sentence's verdict words at the discounts it was judged at (``words`` by γ), as the γ sensitivity
    counts them once: the word, when every γ gives it; otherwise ``depends on γ`` and each γ's word."""
    if not words:
        return "—"
    if len(set(words.values())) == 1:
        return f"{next(iter(words.values()))} at every γ ({listed([f'{g:g}' for g in words])})"
    return "depends on γ: " + ", ".join(f"{w} at {g:g}" for g, w in words.items())


def whole_intro(seeds: int, episodes: int) -> str:
    """The paragraph that opens a figure's rows with the whole-episode counterfactual (:data:`WHOLE`)."""
    return (f"**The same claims with the agent removed for the whole episode: QUICR as the seed defines it** "
            f"(`quicr_episode`: agent i in the absorbing state at every step, so the counterfactual's token history is "
            f"the other agents' alone, as the seed asks ({SEED_COUNTERFACTUAL}); the rows above use this package's variant, the "
            "agent removed at the current step only; the note at the head of the section). Each of this figure's "
            "studies above was "
            f"run again with `quicr_episode` alone ({seeds} seeds × {episodes} episodes, every other option the "
            "same); a trial's draws do not depend on the learner, so its runs pair seed by seed with the study's other "
            "learners, whose runs are reused as they are. The rows are the claims above that read QUICR, by the same "
            "rules; the claims that do not read QUICR read the same runs as above and are not repeated. Rule 1's budget "
            "test is printed again above each table; its other learners' gains are those of the study above:")


def whole_setting_text(setting: str, study: str, base: pd.DataFrame, combined: pd.DataFrame) -> str:
    """The line above one study's whole-episode rows: the study, and QUICR's final under both readings at each size,
    paired by seed (:func:`paired`: whole episode − current step)."""
    parts = []
    for n in sorted(set(base["drivers"])):
        now, whole = per_seed(base, "quicr", 1 - FINAL, 1, n), per_seed(combined, "quicr", 1 - FINAL, 1, n)
        parts.append(f"at {n} agents {now.mean():.3f} → {whole.mean():.3f} ({ci_text('whole episode', 'current step', paired(whole, now))})")
    return (f"*{setting}* (`{WHOLE[study]}` with the other learners of `{study}`): QUICR's final, agent removed at the "
            "current step → for the whole episode, " + "; ".join(parts) + ":")


def whole_line(setting: str) -> str:
    """The line above a claim table on a :func:`whole_episode` study."""
    return (f"*Setting:* {setting}; QUICR's agent removed for the whole episode (`quicr_episode`, the seed's "
            "definition). Only the rows that read QUICR.")


@dataclass(frozen=True)
class WholeEpisodeRun:
    """One figure's study read with both of QUICR's counterfactuals (:data:`WHOLE`), as the section's lead sums it up.

    Attributes:
        label: the figure, e.g. ``Fig. 3 (Edge)``.
        setting: the study's state, discount or token pay, e.g. ``square alone, γ = 0.9``.
        finals: at each size, (agents, QUICR's per-seed final with the agent removed at the current step, the same
            seeds' final with it removed for the whole episode).
        current: the study's rows that read QUICR, with the current-step counterfactual, as printed
            (:func:`claims_table`).
        whole: the same claims on the :func:`whole_episode` study, as printed.
        rivals: at each size, (agents, the other learners' per-seed finals by learner, the same seeds), for the
            lead's headline (:func:`seed_definition_headline`); empty when not given.
    """

    label: str
    setting: str
    finals: tuple[tuple[int, np.ndarray, np.ndarray], ...]
    current: list[tuple[str, str, str, bool]]
    whole: list[tuple[str, str, str, bool]]
    rivals: tuple[tuple[int, dict[str, np.ndarray]], ...] = ()


def whole_episode_run(label: str, setting: str, base: pd.DataFrame, combined: pd.DataFrame, current: list,
                      whole: list) -> WholeEpisodeRun:
    """The :class:`WholeEpisodeRun` of the base study ``base`` and its :func:`whole_episode` reading ``combined``;
    ``current``: the base study's rows as printed, of which those that name the current-step counterfactual are kept."""
    sizes = sorted(set(base["drivers"]))
    finals = tuple((n, per_seed(base, "quicr", 1 - FINAL, 1, n), per_seed(combined, "quicr", 1 - FINAL, 1, n))
                   for n in sizes)
    rivals = tuple((n, {a: per_seed(base, a, 1 - FINAL, 1, n) for a in ALGORITHMS if a != "quicr"}) for n in sizes)
    return WholeEpisodeRun(label, setting, finals, [r for r in current if COUNTERFACTUAL in r[0]], whole, rivals)


#: The learners as the lead's headline names them.
NAMES = {"q": "Q", "local": "local Q", "dl": "DL", "quicr": "QUICR"}
#: The setting whose rows the lead's headline on the seed's counterfactual reads: the main runs.
HEADLINE_SETTING = "(step, square)"


def seed_definition_headline(runs: list[WholeEpisodeRun], setting: str = HEADLINE_SETTING) -> str:
    """What the seed's definition of QUICR's counterfactual (``quicr_episode``) gives for the section's headline
    sentences, computed from the runs of ``setting``: at each figure and size, QUICR's final under the seed's
    definition and under this package's variant against the best of the other learners there (the highest mean
    final), by rule 2 paired over seeds; then the word of each of the figure's sentences on QUICR under the seed's
    definition, with the variant's where it differs. "" when no run of ``setting`` has its rivals."""
    chosen = [run for run in runs if run.setting == setting and run.rivals]
    if not chosen:
        return ""

    def side(ci: tuple) -> str:
        return "above" if above(ci) else "below" if below(ci) else "not told apart from"

    def word(row: tuple | None) -> str:
        return "—" if row is None else row[2].strip("*") + (", degenerate" if row[3] else "")

    parts, words = [], []
    for run in chosen:
        rivals = dict(run.rivals)
        for n, now, whole in run.finals:
            best = max(rivals[n], key=lambda a: rivals[n][a].mean())
            vs, label = paired(whole, rivals[n][best]), NAMES.get(best, best)
            parts.append(f"{run.label} at {n} agents: QUICR {whole.mean():.3f} against {label}'s "
                         f"{rivals[n][best].mean():.3f} (the best of the others), {side(vs)} it by rule 2 "
                         f"({ci_text('QUICR', label, vs)}); with this "
                         f"package's variant {now.mean():.3f}, {side(paired(now, rivals[n][best]))} it")
        now_rows = {r[0].split(f" {VARIANT} ")[0]: r for r in run.current}
        for row in run.whole:
            key = row[0].split(f" {VARIANT} ")[0]
            a, b = word(now_rows.get(key)), word(row)
            words.append(f"{run.label}: {short_sentence(key)}: {b}" + ("" if a == b else f" (this package's variant: {a})"))
    return (f"**What the seed's definition gives for the headline sentences.** In the main runs, state {setting}, with "
            "QUICR's agent removed for the whole episode as the seed defines it: " + "; ".join(parts) + ". So, under the "
            "seed's definition, the seed's sentences on QUICR there read: " + "; ".join(words) + ".")


def whole_episode_lead(runs: list[WholeEpisodeRun]) -> list[str]:
    """The section lead's part on QUICR's two counterfactuals (Markdown lines), computed from the runs and their rows:
    QUICR's finals under both, paired by seed and read by rule 2; the seed's sentences that read QUICR with both
    verdicts side by side; and how many verdicts the reading changes, and which. Its tables have no claim and verdict
    columns, so the verdict table does not gather the rows twice."""
    if not runs:
        return []
    finals, sides = [], {"above": [], "below": [], "not told apart from": []}
    for run in runs:
        for n, now, whole in run.finals:
            diff = paired(whole, now)
            finals.append({"figure": run.label, "setting": run.setting, "agents": n,
                           "QUICR, this package's variant (`quicr`, current step)": f"{now.mean():.3f}",
                           "QUICR, the seed's definition (`quicr_episode`, whole episode)": f"{whole.mean():.3f}",
                           "seed's definition − variant (paired)": diff_text(diff)})
            side = "above" if above(diff) else "below" if below(diff) else "not told apart from"
            sides[side].append((run.label, run.setting, n))

    def cells(items: list[tuple[str, str, int]]) -> str:
        grouped: dict[tuple[str, str], list[int]] = {}
        for label, setting, n in items:
            grouped.setdefault((label, setting), []).append(n)
        return "; ".join(f"{label}, {setting} at {', '.join(map(str, ns))}" for (label, setting), ns in grouped.items())

    up, down, apart = sides["above"], sides["below"], sides["not told apart from"]
    reading = (f"Read by rule 2 (paired over seeds), of these {len(finals)} (figure, setting, agents) cells QUICR's "
               f"final under the seed's definition lies above its final under this package's variant in {len(up)}"
               + (f" ({cells(up)})" if up else "") + f", below it in {len(down)}" + (f" ({cells(down)})" if down else "")
               + f", and is not told apart from it in {len(apart)}.")
    settings = list(dict.fromkeys(run.setting for run in runs))

    def word(row: tuple | None) -> str:
        return "—" if row is None else row[2].strip("*") + (", degenerate" if row[3] else "")

    def sentence(row: tuple) -> str:
        return row[0].split(f" {VARIANT} ")[0]

    table: dict[tuple[str, str], dict[str, str]] = {}
    same, changed, tally_now, tally_whole = 0, [], {}, {}
    for run in runs:
        now = {sentence(r): r for r in run.current}
        for row in run.whole:
            key = sentence(row)
            before = now.get(key)
            a, b = word(before), word(row)
            table.setdefault((run.label, key), {})[run.setting] = a if a == b else f"{a} → {b}"
            tally_whole[b] = tally_whole.get(b, 0) + 1
            if before is not None:
                tally_now[a] = tally_now.get(a, 0) + 1
                if a == b:
                    same += 1
                else:
                    changed.append(f"{run.label}, {run.setting}: {short_sentence(key)}: {a} → {b}")
    rows = [{"figure": label, "the seed's sentence": key, **{setting: cells_.get(setting, "—") for setting in settings}}
            for (label, key), cells_ in table.items()]

    def tally(counts: dict[str, int]) -> str:
        # In the verdict words' order, as every tally of the report; "degenerate" rows after their word.
        order = {w: k for k, w in enumerate(curves.VERDICT_WORDS)}
        return ", ".join(f"{k} {w}" for w, k in sorted(counts.items(),
                                                        key=lambda item: (order.get(item[0].split(",")[0], len(order)),
                                                                          item[0])))

    judged = same + len(changed)
    from analysis.text import markdown_table

    return [
        ("**QUICR as the seed defines it: the agent removed for the whole episode.** In the seed's r_t(s_t − s_{t,i} "
         f"+ c) agent i is moved to the absorbing state c, and {SEED_COUNTERFACTUAL}. Only the whole-episode "
         "counterfactual, `quicr_episode`, meets that: agent i is in the absorbing state at every step, so the "
         "counterfactual's token history is the other agents' alone, and an agent's rewards over an episode sum to "
         "G − G_{−i}, the episode's difference reward; it is paid for a token it alone first observes and charged it "
         "again when another agent first reaches it later (in the world without it, that agent would have been paid "
         "then). The seed's formula itself, eq. 4 (d_t^i(s_t) = r_t(s_t) − r_t(s_t − s_{t,i} + c), with the grid "
         "world's r_t of eq. 11 paying for *unobserved* tokens), is written per step and does not say whether the "
         "tokens agent i observed before step t stay observed in the counterfactual: the current-step variant is a "
         "literal reading of that formula too. This report takes the whole-episode counterfactual as the seed's "
         "definition: of the two, only it meets the conditions the seed states in Sec. 3.3, on which its alignment "
         "argument rests. The choice is an interpretation, and every verdict it turns is named (the glance's "
         "*QUICR's counterfactual* bullet, and the table below). "
         "This package's `quicr` is a variant: it removes agent i at the current step only, so the tokens it "
         "observed before stay observed in the counterfactual, which then depends on agent i's past actions; it is "
         "cheaper, and kept beside the seed's definition as a sensitivity reading, as the package's `quicr` learner and "
         "this project's earlier studies use it (each figure's first claim tables and the row tallies above are the "
         "variant's; the table above gives the seed's definition's words). Every "
         "study whose rows read QUICR was run again with `quicr_episode` alone, at its figure's budget and seeds, and "
         "its rows are judged by the same rules (each figure's part has them, after the variant's rows). QUICR's "
         "finals under the two, paired by seed (the runs share each seed's draws), follow the headline:"),
        "",
        *([headline, ""] if (headline := seed_definition_headline(runs)) else []),
        markdown_table(pd.DataFrame(finals)),
        "",
        reading,
        "",
        ("The seed's sentences that read QUICR under the two counterfactuals, by setting (one word where both give "
         "it, else this package's variant → the seed's definition):"),
        "",
        markdown_table(pd.DataFrame(rows)),
        "",
        (f"Of the {judged} verdicts judged both ways, {same} are the same under both counterfactuals"
         + (f" and {len(changed)} change{'s' if len(changed) == 1 else ''}: " + "; ".join(changed) if changed
            else ", and none changes") + ". "
         + f"With this package's variant (current step) these rows are {tally(tally_now) or 'none'}; with the seed's "
           f"definition (whole episode), {tally(tally_whole) or 'none'}."),
        "",
    ]


def claims_table(report, claims: list[tuple[str, str, str]], s: Scenario, key: str, line: str | None = None,
                 marks: list[bool] | None = None, untestable: str | None = None,
                 control: Control | None = None) -> list[tuple[str, str, str, bool]]:
    """The claims under a line naming their state, each verdict withdrawn where the study is below rule 1
    (``curves.enough``, at the budget of figure ``key``); ``marks`` (row for row) say which rows :func:`favour` made
    degenerate (their evidence already opens with the mark and their verdict is **no verdict**); ``untestable``
    (the reason, :func:`untestable`) sets every row that :func:`favours` a learner to **not testable here**, its
    evidence opened by :data:`NOT_TESTABLE_MARK` and the reason, its numbers kept; a ``control`` that fails
    (:attr:`Control.fails`, the setting's single-agent control) sets every row so, whatever its rule, its evidence
    opened by the mark and the control's figures (:meth:`Control.reason`); a ``control`` below the walker by less
    than rule 3's margin (:attr:`Control.short`) leaves the rows judged, each closed by :meth:`Control.short_note`.
    Returns the rows as printed, (claim,
    measured, verdict, whether marked degenerate)."""
    full = FIGURE_BUDGET[key]
    report.add(line or STATE_LINE, "")
    if not curves.enough(s.learning.seeds, s.learning.episodes, full):
        report.add(f"Rule 1: {s.learning.seeds} seeds × {s.learning.episodes} episodes is below {curves.MIN_SEEDS} seeds "
                   f"× {full} episodes, so these claims get **no verdict**; the numbers are descriptive.", "")
        claims = [(claim, measured, curves.NO_VERDICT) for claim, measured, _ in claims]
    elif control is not None and control.fails:
        claims = [(claim, f"{NOT_TESTABLE_MARK}: {control.reason()}{measured}", NOT_TESTABLE_MARK)
                  for claim, measured, _ in claims]
        marks = [False] * len(claims)
    elif untestable:
        claims = [(claim, f"{NOT_TESTABLE_MARK}: {untestable}{measured}", NOT_TESTABLE_MARK) if favours(claim)
                  else (claim, measured, word) for claim, measured, word in claims]
        marks = [m and not favours(c[0]) for m, c in zip(marks or [False] * len(claims), claims, strict=True)]
    if control is not None and control.short:
        # Below the walker by less than rule 3's margin: judged as usual, each row noting it.
        claims = [(claim, measured + control.short_note(), word) for claim, measured, word in claims]
    marks = marks or [None] * len(claims)
    # A degenerate row (DEGENERATE) has its mark and its no verdict from favour(); its numbers stay.
    rows = [(claim, measured, word, bool(mark)) for (claim, measured, word), mark in zip(claims, marks, strict=True)]
    report.table(pd.DataFrame([r[:3] for r in rows], columns=["seed's claim", "measured here", "verdict"]))
    return rows


def normalised_gain(final: np.ndarray, level: float | np.ndarray) -> np.ndarray:
    """Per seed, the final's improvement on the uniformly random agents' level as a share of what is left above it:
    ``(final − level) / (1 − level)``, G / bound read as the traffic sections read G / G* (the Scope's rule 6)."""
    return (np.asarray(final, dtype=float) - level) / (1.0 - np.asarray(level, dtype=float))


def ten_times_q(final: dict, start: dict, level: float | np.ndarray) -> tuple[str, str, str]:
    """The Scope's rule 6 on the introduction's "up to ten times better than standard Q-learning" at one size:
    per seed, QUICR's normalised gain minus ten times Q's (:func:`normalised_gain`), above 0 by rule 2, counted
    only where Q has learned (this section's learned test) and read where QUICR has (:func:`favour`). Returns
    (verdict, the mark of a degenerate or against-the-sentence row, the evidence)."""
    gain = {a: normalised_gain(final[a], level) for a in ("quicr", "q")}
    diff = _above_level(gain["quicr"] - 10 * gain["q"], 0.0)
    q_status = learned_status(final["q"], start["q"], level)
    ratio = float(gain["quicr"].mean() / gain["q"].mean()) if gain["q"].mean() > 0 else None
    text = (f"QUICR's normalised gain − 10 × Q's = {number(diff[0])} [{number(diff[1])}, {number(diff[2])}] (p = "
            f"{diff[3]:.2g}, n = {diff[4]}) ({above_text(diff)}); normalised gains on the random level: QUICR "
            f"{gain['quicr'].mean():.3f}, Q {gain['q'].mean():.3f}"
            + (f" (ratio {ratio:.2f}, printed beside, not read)" if ratio is not None else "")
            + f"; Q {STATUS[q_status]} (rule 6 counts a rival that has learned)")
    if q_status is not True:
        return curves.NO_VERDICT, "", text + "; Q not counted, so no (size, rival) counts: no verdict"
    word, note = decide(lambda o: verdict(o["QUICR − 10 × Q"]), {"QUICR − 10 × Q": better_outcome(diff)})
    word, mark = favour(word, {"QUICR": learned_status(final["quicr"], start["quicr"], level)}, below(diff))
    return word, mark, text + (f"; {note}" if note else "")


def poor(final: dict, learner: str, other_baseline: str, level: float) -> tuple[str, str]:
    """Rule 7, "``learner`` performs poorly" (:data:`SECTION_RULES`): part (a), *below the others*, each rival but
    the other baseline minus ``learner`` above 0 by the Scope's rule 2, three ways (:func:`better_outcome`: above,
    below, undecided), *in part* when only against the best of them (the highest mean final), which every learner
    but the best is; part (b), *poor against random*, the CI of its final minus ``level`` (uniformly random agents)
    below +BARELY. Consistent when both hold in full; partly when one of them holds in full; not consistent when
    neither does (part (a) in part alone is not support); no verdict where an undecided test (a difference not
    told from 0, a CI on +BARELY) leaves two of these open (:func:`decide`). Returns (measured text,
    verdict): each difference with where it stands, then which part holds."""
    rivals = [a for a in ALGORITHMS if a not in (learner, other_baseline)]
    tests = {a: paired(final[a], final[learner]) for a in rivals}
    best = max(rivals, key=lambda a: final[a].mean())
    against = _above_level(final[learner], level)[:3]  # the CI decides: printed without its p
    low = at_most_barely(against)  # the one reading of "below random" that rule 8 shares
    below = {a: better_outcome(tests[a]) for a in rivals}
    low_key = f"{learner} − random agents against +{BARELY:g}"
    outcomes = {**{f"{a} − {learner}": below[a] for a in rivals}, low_key: low}

    def rule(o: dict[str, bool]) -> str:
        # Below the best of the others alone is not support: every learner but the best is (minor 3).
        below_all = all(o[f"{a} − {learner}"] for a in rivals)
        return verdict(below_all and o[low_key], partly=below_all or o[low_key])

    word, note = decide(rule, outcomes)
    low_text = {True: f"below +{BARELY:g}: poor against random", False: f"not below +{BARELY:g}: not poor against random",
                None: f"straddles +{BARELY:g}: not decided"}[low]
    if against[2] < 0:
        low_text = "below random: poor against random, by rules 7 and 8's one reading"
    others = [a for a in rivals if a != best]
    if all(below[a] is True for a in rivals):
        part_a = f"holds (below each of {', '.join(rivals)})"
    elif below[best] is True:
        part_a = (f"holds in part only (below {best}, the best of the others, not shown below "
                  + ", ".join(a for a in others if below[a] is not True) + "; in part alone it is no support)")
    elif below[best] is None:
        part_a = f"not decided (not told apart from {best}, the best of the others)"
    else:
        part_a = f"fails (above {best}, the best of the others, by rule 2)"
    part_b = {True: "holds", False: "fails", None: "not decided"}[low]
    text = ("; ".join(f"{ci_text(a, learner, tests[a])} ({above_text(tests[a])})" for a in rivals)
            + f"; {ci_text(learner, 'random agents', against, (BARELY,))} ({low_text})"
            + f"; rule 7: (a) below the others {part_a}, (b) poor against random {part_b}" + (f"; {note}" if note else ""))
    return text, word


def fig_claims(name: str, early: dict, final: dict, first: dict, underfoot: dict | None, dl_gain: tuple,
               level: float, *, gain_gap: tuple, alone: dict[str, float] | None = None, alone_label: str = "square alone",
               state: str = STATE, own_start: bool = True,
               counterfactual: str = COUNTERFACTUAL,
               early_windows: dict[float, dict] | None = None) -> list[tuple[str, str, str, frozenset]]:
    """The seed's claims on Figs. 3 and 6, each with its rule and the learners it compares.

    Args:
        early, final, first: per-seed means over the first 5 %, the last 10 % and the first
            :data:`START_EPISODES` episodes.
        underfoot: per-seed token value underfoot of local Q and QUICR (:func:`value_underfoot`).
        dl_gain: DL's second-half gain, :attr:`Settling.gain` (rule 11 reads its CI against rule 3's margin).
        gain_gap: DL's second-half gain minus QUICR's, paired over seeds (:func:`gain_gap`): rule 11's flatness
            fails where it is above 0 by rule 2 (DL still gains on QUICR).
        level: the uniformly random agents' level, read by rules 7 and 11 and by "QUICR ends highest" (a learner
            below random agents has not learned).
        alone: the state ablation's finals with the square alone (mean over seeds), where it ran the figure's
            problem; quoted in the rows it bears on (``alone_label`` names it), never part of a verdict.
        state: the learners' state (and token pay), named in every claim after :data:`VARIANT`: the figure's runs
            with the seed's state, or with eq. 11 read literally, give the same claims' variants. A row that reads
            QUICR also names its counterfactual, ``counterfactual`` (:data:`COUNTERFACTUAL`, or
            :data:`EPISODE_COUNTERFACTUAL` on a :func:`whole_episode` study). Without ``underfoot`` (no visit runs)
            the "because" claim is left out.
        own_start: the learned test reads the learner's own start; False: the random level alone (the count of
            :data:`START_READING`).
        early_windows: per other fraction of the episodes (:data:`EARLY_SENSITIVITY`), the per-seed means over that
            first window, like ``early``: the rows on the first episodes print the word each gives (the window
            moved; the verdict is ``early``'s). None: not printed.

    Returns:
        (claim, measured text, verdict, the learners the row compares) rows; an undecided test leaves a row
        **no verdict** only where it could change the word (:func:`decide`).
    """
    start = first if own_start else dict.fromkeys(first)
    def seed_state(*learners: str) -> str:
        if alone is None:
            return ""
        return f"; {alone_label}: " + ", ".join(f"{a} {alone[a]:.3f}" for a in learners)

    def judged(rule, outcomes: dict[str, Outcome]) -> tuple[str, str]:
        word, note = decide(rule, outcomes)
        return word, (f"; {note}" if note else "")

    crowd = paired(underfoot["local"], underfoot["quicr"]) if underfoot else None
    others = [a for a in ALGORITHMS if a != "quicr"]
    best_other = max(others, key=lambda a: final[a].mean())
    best = paired(final["quicr"], final[best_other])
    dl_first = paired(first["dl"], first["quicr"])
    fastest = max(ALGORITHMS, key=lambda a: first[a].mean())
    local_text, local_verdict = poor(final, "local", "q", level)
    q_text, q_verdict = poor(final, "q", "local", level)

    def beats(learner: str, label: str, rivals: dict[str, str], window: dict = final,
              prefix: str = "") -> tuple[dict[str, Outcome], str]:
        # Every "better" claim goes through better(): rivals maps each rival's key to its label in the text. The
        # outcomes come back keyed by the difference they read ("early QUICR − local"), as decide() names them.
        outcomes, text = better(label, {rival_label: paired(window[learner], window[r]) for r, rival_label in rivals.items()},
                                final[learner], start[learner], level, window=prefix, gate=False)
        return {f"{prefix}{label} − {rival}": o for rival, o in outcomes.items()}, text

    def favoured(word: str, note: str, learner: str, label: str, *diffs: tuple) -> tuple[str, str, str]:
        # The Scope's rule 2 on the favoured learner (favour): its learned test, and the row's differences
        # significantly against it.
        status = learned_status(final[learner], start[learner], level)
        word, mark = favour(word, {label: status}, any(below(d) for d in diffs))
        return word, mark, note

    def against(learner: str, rivals, window: dict = final) -> list[tuple]:
        return [paired(window[learner], window[r]) for r in rivals]

    claims = [
        (f"Local Q performs poorly (rule: 7) {VARIANT} {state}", local_text + seed_state("local", "quicr", "dl"),
         local_verdict, frozenset(("local", "quicr", "dl"))),
        (f"Q performs poorly (its performance; the cause the seed gives, little influence on its reward, is judged "
         f"in {section_number('gridworld', 7)}) (rule: 7) {VARIANT} {state}",
         q_text + seed_state("q", "quicr", "dl"), q_verdict, frozenset(("q", "quicr", "dl"))),
    ]
    if crowd is not None:
        crowd_word, crowd_note = judged(lambda o: verdict(o["local − QUICR"]), {"local − QUICR": better_outcome(crowd)})
        # Rule: local's agents stand on more valuable squares than QUICR's (rule 2, paired over the visit seeds).
        # That is what the seed's cause would leave behind, not a test that it is the cause: labelled a signature.
        claims.insert(1, ((f"… because all its agents go for the valuable tokens (a signature only: token value "
                          f"underfoot, local above QUICR; rule: 2) {VARIANT} {state}"),
                          ci_text("local", "QUICR", crowd) + f" ({above_text(crowd)}); a signature of the seed's "
                          "cause, not a test of it" + crowd_note, crowd_word, frozenset(("local", "quicr"))))
    if name == "Edge":
        won, text = beats("q", "Q", {"local": "local"})
        word, mark, note = favoured(*judged(lambda o: verdict(o["Q − local"]), won), "q", "Q", *against("q", ["local"]))
        claims.append((f"Q eventually outperforms local Q (rule: better, at the top) {VARIANT} {state}",
                       mark + text + seed_state("q", "local") + note, word, frozenset(("q", "local"))))
    else:
        won, text = beats("local", "local", {"q": "Q"})
        word, mark, note = favoured(*judged(lambda o: verdict(o["local − Q"]), won), "local", "local",
                                    *against("local", ["q"]))
        claims.append(((f"Q does even worse than local Q (rule: better, at the top: local better than Q) {VARIANT} "
                       f"{state}"), mark + text + seed_state("q", "local") + note, word, frozenset(("q", "local"))))
    highest, highest_text = beats("quicr", "QUICR", {best_other: best_other})
    stays, stays_text = beats("quicr", "QUICR", {"dl": "DL"})
    dl_learned_text = learned("DL", final["dl"], start["dl"], level)[1]
    dl_key = "DL learned"
    flat_key = f"DL's second-half gain inside ±{curves.MARGIN:g}"
    dl_flat = flat_outcome(dl_gain)
    gap_key = "DL's second-half gain not above QUICR's"
    # One-sided: only a gain shown above QUICR's (DL still closing on it) fails; a flat DL beside a flat QUICR has a
    # difference near 0, which must not make the row undecided.
    dl_gaining = above(gain_gap)
    # The seed itself says DL is faster at first, so "quickly" is against the two baselines (partly: one).
    # The rows on the first episodes at one window: (word, mark, note, the test's text).
    def quick_at(window: dict) -> tuple[str, str, str, str]:
        outcomes, text = beats("quicr", "QUICR", {"local": "local", "q": "Q"}, window, "early ")
        return (*favoured(*judged(lambda o: verdict(all(o.values()), partly=any(o.values())), outcomes), "quicr",
                          "QUICR", *against("quicr", ["local", "q"], window)), text)

    def faster_at(window: dict) -> tuple[str, str, str, str]:
        outcomes, text = beats("dl", "DL", {"quicr": "QUICR"}, window, "early ")
        return (*favoured(*judged(lambda o: verdict(o["early DL − QUICR"]), outcomes), "dl", "DL",
                          *against("dl", ["quicr"], window)), text)

    def window_moved(at: Callable[[dict], tuple[str, str, str, str]]) -> str:
        # The window's sensitivity, as rule 9's line's: each other window's word, the verdict staying EARLY's.
        if not early_windows:
            return ""
        return (f"; the window moved (a sensitivity of the early window, the first {EARLY * 100:g} % of episodes, "
                "which decides): " + ", ".join(f"on the first {w * 100:g} % {at(window)[0].strip('*')}"
                                                for w, window in early_windows.items()))

    quick_word, quick_mark, quick_note, quick_text = quick_at(early)
    highest_word, highest_mark, highest_note = favoured(
        *judged(lambda o: verdict(o[f"QUICR − {best_other}"]), highest), "quicr", "QUICR", best)
    faster_word, faster_mark, faster_note, faster_text = faster_at(early)
    stays_word, stays_mark, stays_note = favoured(
        *judged(lambda o: verdict(o["QUICR − DL"] and o[dl_key] and o[flat_key] and o[gap_key],
                                  partly=o["QUICR − DL"]),
                {**stays, dl_key: learned_status(final["dl"], start["dl"], level), flat_key: dl_flat,
                 gap_key: not dl_gaining}),
        "quicr", "QUICR", *against("quicr", ["dl"]))
    flat_text = {True: "inside", False: "outside",
                 None: f"straddles {'+' if dl_gain[1] < curves.MARGIN < dl_gain[2] else '−'}"}[dl_flat]
    ten_word, ten_mark, ten_text = ten_times_q(final, start, level)
    claims += [
        ((f"QUICR learns quickly (rule: better, at the top, {EARLY_WINDOW}, than Q and "
         f"local Q; the seed has DL faster at first) {VARIANT} {state}"),
         quick_mark + quick_text + quick_note + window_moved(quick_at), quick_word, frozenset(("quicr", "local", "q"))),
        (f"QUICR ends highest (rule: better, at the top, than the best of the others) {VARIANT} {state}",
         f"{highest_mark}{highest_text} (the best of the others: {best_other})" + seed_state(*ALGORITHMS) + highest_note,
         highest_word, frozenset(ALGORITHMS)),
        (f"QUICR up to ten times better than standard Q-learning (the seed's introduction; rule: 6) {VARIANT} {state}",
         ten_mark + ten_text, ten_word, frozenset(("quicr", "q"))),
        ((f"DL learns faster than QUICR at first (rule: better, at the top, {EARLY_WINDOW}) {VARIANT} {state}"),
         # The first episodes' difference is a description beside the rule's early window: printed without its p,
         # so that the verdict table does not read it as a p the verdict rests on.
         faster_mark + faster_text + f"; first {START_EPISODES} episodes (a description): "
         f"{ci_text('DL', 'QUICR', dl_first[:3])} (highest there: "
         f"{fastest})" + faster_note + window_moved(faster_at), faster_word, frozenset(("dl", "quicr"))),
        # Rule 11. The flatness is rule 3's margin on rule 1's second-half gain, not a significance test: its CI is
        # printed without the p, so that the verdict table does not read that p as one the verdict rests on.
        (f"DL stagnates below QUICR (rule: 11) {VARIANT} {state}",
         f"{stays_mark}{stays_text}; {dl_learned_text}; DL's final − its final at half the budget (rule 1's gain): "
         f"{ci_text('final', 'half', dl_gain[:3])} ({flat_text}{'' if dl_flat is None else ' ±'}{curves.MARGIN:g}); "
         f"DL's gain against QUICR's over the same half: {ci_text('DL gain', 'QUICR gain', gain_gap)} ("
         + ("above 0 by rule 2: DL still gains on QUICR, so not shown flat" if dl_gaining else
            "not shown above 0 by rule 2: DL's gain does not exceed QUICR's") + ")"
         + seed_state("quicr", "dl")
         + stays_note, stays_word, frozenset(("quicr", "dl"))),
    ]
    return [((f"{claim}; {counterfactual}" if "quicr" in reads else claim), text, word, reads)
            for claim, text, word, reads in claims]


@dataclass(frozen=True)
class BudgetTest:
    """QUICR's per-seed finals (sorted by seed) in the budget test of one scaling figure.

    ``small_budget`` and ``large_budget``: the scaling study's finals at the smallest and the largest size (the
    figure's budget); ``large_budget_long``: the long runs' mean over the same window (the same runs, when they
    continue the scaling study's); ``large_long``: the long runs' final at their end; ``small_long``: the smallest
    size at the long budget (:func:`small_at`), ``None`` when no study ran it that long. ``enough``: rule 1 for the
    long runs (``LONG_FACTOR`` × the figure's budget).
    """


    small: int
    large: int
    budget: int
    long_episodes: int
    small_budget: np.ndarray
    large_budget: np.ndarray
    large_budget_long: np.ndarray
    large_long: np.ndarray
    small_long: np.ndarray | None
    enough: bool
    #: QUICR's second-half gain in the long runs (:attr:`Settling.gain`), still rising by :func:`rises`.
    rising: tuple = ()


def budget_finals(episodes: pd.DataFrame, long: pd.DataFrame | None, small_study: pd.DataFrame | None,
                  counts: list[int], s: Scenario, key: str) -> BudgetTest | None:
    """The :class:`BudgetTest` of the scaling study ``episodes`` and its long runs ``long`` (study ``s``), or
    ``None`` when the long runs were not run."""
    if long is None:
        return None
    budget = int(episodes["episode"].max()) + 1
    small, large = counts[0], s.drivers.count[0]
    at_budget, end = long_finals(long, budget, "quicr")
    return BudgetTest(
        small=small, large=large, budget=budget, long_episodes=s.learning.episodes,
        small_budget=per_seed(episodes, "quicr", 1 - FINAL, 1, small),
        large_budget=per_seed(episodes, "quicr", 1 - FINAL, 1, large), large_budget_long=at_budget, large_long=end,
        small_long=small_at(small_study, episodes, small, s.learning.episodes),
        enough=curves.enough(s.learning.seeds, s.learning.episodes, int(LONG_FACTOR * FIGURE_BUDGET[key])),
        rising=settling(long, "quicr").gain)


def budget_evidence(test: BudgetTest | None) -> str:
    """Rule 9's ratio at the long budget, for the evidence of the row that decides it at the figure's budget."""
    if test is None:
        return ""
    tail = "" if test.enough else ", below rule 1 so descriptive"
    if test.small_long is None:
        return (f"; budget test (QUICR at {test.large} after {test.long_episodes} episodes over at {test.small} after "
                f"{test.budget}{tail}): {keeps_text(ratio_ci(test.large_long, test.small_budget))}")
    return (f"; budget test (both sizes at {test.long_episodes} episodes, {test.small_long.size} seeds{tail}): "
            f"{keeps_text(ratio_ci(test.large_long, test.small_long))}")


def scaling_claims(final: dict[tuple[str, int], np.ndarray], first: dict[tuple[str, int], np.ndarray],
                   level: dict[int, float], counts: list[int], name: str, test: BudgetTest | None = None,
                   alone_gain: dict[str, float] | None = None, alone_label: str = "square alone",
                   state: str = STATE, own_start: bool = True,
                   counterfactual: str = COUNTERFACTUAL) -> list[tuple[str, str, str, frozenset]]:
    """The seed's claims on Figs. 4 and 7, each with its rule and the (learner, size) pairs whose finals it reads.

    Args:
        final: each learner's per-seed finals at each size, ``final[(algorithm, agents)]``.
        first: the same seeds' starts (:func:`first_episodes`), for :func:`learned`.
        level: the uniformly random agents' level at each size.
        test: the figure's budget test, quoted in rule 9's row.
        alone_gain: Q's and local Q's finals with the square alone minus the random agents' level, where the state
            ablation ran the figure's smallest problem.
        state: the learners' state, named in every claim after :data:`VARIANT` (the runs with the seed's state give
            the same claims' variants).
        own_start: the learned test reads the learner's own start; False: the random level alone.
        counterfactual: QUICR's counterfactual, named in the rows that read QUICR (:func:`fig_claims`).

    Returns:
        (claim, measured text, verdict, the pairs read): :func:`rule1_budget` re-reads a row that reads a
        still-rising pair.
    """
    small, large = counts[0], counts[-1]
    first = first if own_start else dict.fromkeys(first)
    # The random agents' level itself falls with the size, so the drop is read on the normalised gain
    # (final − random)/(1 − random) at each size, by rule 12 (the 95 % CIs at the two sizes apart).
    gain = {(a, n): (final[(a, n)] - level[n]) / (1 - level[n]) for a in ("q", "local") for n in (small, large)}
    gain_ci = {key: curves.interval(values) for key, values in gain.items()}

    def drop(a: str, label: str) -> tuple[str, str]:
        # Below random agents a normalised gain is negative and shrinks with the random level itself, so there
        # it does not decide alone: the raw final must tell the same story (RULE12_HERE).
        falls = gain_ci[(a, large)][1] < gain_ci[(a, small)][0]
        raw = welch_ci(final[(a, small)], final[(a, large)])
        below_at = [n for n in (small, large) if below(_above_level(final[(a, n)], level[n]))]
        text = (f"{label} at {small}: {final[(a, small)].mean():.3f} (random agents {level[small]:.3f}), at {large}: "
                f"{final[(a, large)].mean():.3f} (random agents {level[large]:.3f}); raw final "
                f"{ci_text(f'@{small}', f'@{large}', raw)} (Welch); normalised gain {gain[(a, small)].mean():+.3f} "
                f"[{gain_ci[(a, small)][0]:+.3f}, {gain_ci[(a, small)][1]:+.3f}] at {small} → "
                f"{gain[(a, large)].mean():+.3f} [{gain_ci[(a, large)][0]:+.3f}, {gain_ci[(a, large)][1]:+.3f}] at "
                f"{large}")
        if not below_at:
            return text, verdict(falls)
        text += (f"; below random agents (rule 2) at {', '.join(map(str, below_at))}, so the normalised gain alone "
                 f"does not decide: it {'falls' if falls else 'does not fall'}, the raw final "
                 f"{'falls' if above(raw) else 'does not fall'}")
        return text, verdict(falls and above(raw), partly=falls or above(raw))
    quicr_drop = welch_ci(final[("quicr", small)], final[("quicr", large)])
    ratio = ratio_ci(final[("quicr", large)], final[("quicr", small)])
    learned_text = learned("QUICR", final[("quicr", large)], first[("quicr", large)], level[large])[1]
    quicr_status = learned_status(final[("quicr", large)], first[("quicr", large)], level[large])
    # The Scope's rule 2 on QUICR at the largest size (favour); the ratio's CI below the line is the row's own
    # comparison against it.
    keeps_word, keeps_mark = favour(keeps_verdict(ratio), {f"QUICR at {large}": quicr_status},
                                    keeps_side(ratio) == "below")
    at_lines = {line: favour(keeps_verdict(ratio, line=line), {f"QUICR at {large}": quicr_status},
                             keeps_side(ratio, line) == "below")[0].strip("*") for line in KEEPS_LINES}
    lines_text = (f"; the line moved (a sensitivity of rule 9's line, {KEEPS:g}, which decides): "
                  + ", ".join(f"at {line:g} {w}" for line, w in at_lines.items()))
    _, lost, every_word, every_text = every_size(final, first, level, counts)
    # One size where a rival is better decides rule 10's "not consistent" whatever the other sizes do: the row reads
    # those sizes' pairs alone, so that rule 1 withholds it only where more training could undo that lead.
    every_reads = (frozenset(pair for rival, n in lost for pair in (("quicr", n), (rival, n))) if lost
                   else frozenset((a, n) for a in ("quicr", "local", "q") for n in counts))
    drop_rule = "rule: 12 on the normalised gain, as read here"
    ends = frozenset((small, large))
    claims = [(f"Q deteriorates as agents are added ({drop_rule}) {VARIANT} {state}", *drop("q", "Q"),
               frozenset(("q", n) for n in ends))]
    if name == "Edge":
        claims.append((f"Local Q also scales poorly ({drop_rule}) {VARIANT} {state}", *drop("local", "local"),
                       frozenset(("local", n) for n in ends)))
        text, word = barely_above({a: [final[(a, n)] - level[n] for n in counts] for a in ("q", "local")}, counts)
        if alone_gain is not None:
            text += f"; {alone_label}, minus random agents: " + ", ".join(f"{a} {g:+.3f}" for a, g in alone_gain.items())
        claims.append((f"Q and local Q perform barely above random at every size (rule: 8) {VARIANT} {state}", text,
                       word, frozenset((a, n) for a in ("q", "local") for n in counts)))
    claims += [
        ("QUICR " + ("achieves high performance even with many agents" if name == "Edge"
                     else "is not strongly affected by the size of the problem")
         + f" (rule: 9) {VARIANT} {state}; {counterfactual}",
         f"{keeps_mark}QUICR at {large} / at {small} = {keeps_text(ratio)}; "
         f"{ci_text(f'QUICR@{small}', f'QUICR@{large}', quicr_drop)}; at {large}: {learned_text} "
         f"({STATUS[quicr_status]})" + budget_evidence(test) + lines_text,
         keeps_word, frozenset(("quicr", n) for n in ends)),
        ("QUICR outperforms local and Q" + (" (Fig. 4: \"in contrast\")" if name == "Edge" else "")
         + f" at every size (rule: 10) {VARIANT} {state}; {counterfactual}", every_text, every_word, every_reads),
    ]
    return claims


def long_finals(long: pd.DataFrame, budget: int, algorithm: str) -> tuple[np.ndarray, np.ndarray]:
    """Per-seed finals of a long run at the figures' budget (its episodes ``0.9 budget .. budget − 1``) and at its end."""
    n = int(long["episode"].max()) + 1
    return (per_seed(long, algorithm, (1 - FINAL) * budget / n, budget / n),
            per_seed(long, algorithm, 1 - FINAL, 1))


def small_at(small_study: pd.DataFrame | None, episodes: pd.DataFrame, small: int, budget: int,
             algorithm: str = "quicr", half: bool = False) -> np.ndarray | None:
    """A learner's per-seed mean over episodes ``0.9 budget .. budget − 1`` at the smallest size, read from the
    40-agent study (:data:`SMALL`, the same problem run longer): its first seeds, when they begin as the scaling
    study's runs bit for bit and run at least ``budget`` episodes; ``None`` otherwise. ``half``: the same seeds' mean
    over the 10 % of episodes that ends at ``budget / 2`` instead (rule 1's budget test of that long final)."""
    if small_study is None:
        return None
    longer, _ = curves.seed_matrix(small_study, algorithm)
    short, _ = curves.seed_matrix(episodes, algorithm, small)
    seeds, length = short.shape
    if longer.shape[0] < seeds or longer.shape[1] < budget or not np.array_equal(longer[:seeds, :length], short):
        return None
    stop = budget // 2 if half else budget
    return longer[:seeds, int(stop - FINAL * budget):stop].mean(axis=1)


def long_run_settling(episodes: pd.DataFrame, long: pd.DataFrame | None, small_study: pd.DataFrame | None,
                      counts: list[int], long_episodes: int) -> dict[tuple[str, int], Settling]:
    """Rule 1's budget test (:class:`Settling`) of the long finals at ``long_episodes`` (the long budget) that rule 1's
    scaling check may use, by (learner, size): local Q and QUICR at the largest size from the long runs ``long`` when
    their first episodes are the scaling study's runs bit for bit, and every learner at the smallest size from the
    40-agent study (:func:`small_at`). A pair missing here has no long run."""
    out = {}
    if long is not None:
        large = int(long["drivers"].iloc[0])
        out = {(a, large): v for a, v in prefix_settling(episodes, long, LONG_ALGORITHMS, large).items()}
    for a in ALGORITHMS:
        at = small_at(small_study, episodes, counts[0], long_episodes, a)
        if at is not None:
            out[(a, counts[0])] = Settling(at, small_at(small_study, episodes, counts[0], long_episodes, a, half=True))
    return out


def long_run_finals(episodes: pd.DataFrame, long: pd.DataFrame | None, small_study: pd.DataFrame | None,
                    counts: list[int], long_episodes: int) -> dict[tuple[str, int], np.ndarray]:
    """The per-seed long finals of :func:`long_run_settling`, by (learner, size)."""
    return {k: v.final for k, v in long_run_settling(episodes, long, small_study, counts, long_episodes).items()}


def budget_test(report, episodes: pd.DataFrame, long: pd.DataFrame | None, counts: list[int], s: Scenario,
                levels: dict[int, float], name: str, key: str, test: BudgetTest | None,
                settled: dict[tuple[str, int], Settling]) -> None:
    """Is QUICR's fall with scale under-training? The long runs ``long`` of the study ``s`` (``None``: not run, and
    ``s`` is what they would have been), after rule 1's budget test of the figure (``settled``, printed above the
    claims); ``test`` holds QUICR's finals of both (:func:`budget_finals`)."""
    budget = int(episodes["episode"].max()) + 1
    large, small = s.drivers.count[0], counts[0]
    rising = {a: [n for n in counts if settled[(a, n)].rising] for a in ("local", "quicr")}
    rising_text = (f"At the figure's budget QUICR is still rising (rule 1) at "
                   f"{', '.join(map(str, rising['quicr'])) or 'no size'} and local Q at "
                   f"{', '.join(map(str, rising['local'])) or 'no size'} (agents; the budget test above the claims).")
    report.add("**Is the fall with scale under-training?**", "")
    if long is None or test is None:
        report.add(f"{rising_text} No long runs for {name} tokens: local Q and QUICR at {large} agents for "
                   f"{s.learning.episodes} episodes would add {study_cost(s) / 1e9:.2f} × 10⁹ agent-steps, more than "
                   "this machine's share allowed; whether the fall closes with training is open here.", "")
        return
    start = start_level(long)
    report.figure(with_levels(plots.learning_curves(long, title=f"Grid world, {name} tokens, {large} agents, "
                                                                 f"{s.learning.episodes} episodes"),
                              start, levels.get(large, random_level(s.problem(large))), budget=budget),
                  f"{LONG[key]}_curves.png",
                  f"{name} tokens, {large} agents: local Q and QUICR for {s.learning.episodes} episodes, mean ± σ "
                  f"over {s.learning.seeds} seeds; dotted: the start level (first {START_EPISODES} episodes, "
                  f"{start:.3f}, pooled over the two learners); dashed: uniformly random agents, computed exactly; dash-dot: the figures' budget")
    scaling_runs = {a: curves.seed_matrix(episodes, a, large)[0] for a in LONG_ALGORITHMS}
    long_runs = {a: curves.seed_matrix(long, a)[0] for a in LONG_ALGORITHMS}
    prefix = all(long_runs[a].shape[0] == scaling_runs[a].shape[0]
                 and np.array_equal(long_runs[a][:, :budget], scaling_runs[a]) for a in LONG_ALGORITHMS)
    rows, ends = [], {}
    for a in LONG_ALGORITHMS:
        at_budget, end = long_finals(long, budget, a)
        ends[a] = end
        rows.append({"algorithm": a, f"final at {budget}": float(at_budget.mean()),
                     f"final at {s.learning.episodes}": float(end.mean()),
                     "gain": ci_text(str(s.learning.episodes), str(budget), paired(end, at_budget)),
                     "gain over the second half (rule 1)": settling_text(settling(long, a))})
    report.add(f"The long runs: local Q and QUICR at {large} agents for {s.learning.episodes} episodes, "
               f"{s.learning.seeds} seeds; \"final at {budget}\" is each seed's mean over episodes "
               f"{int((1 - FINAL) * budget)}–{budget - 1} of the same runs. "
               + (f"Their first {budget} episodes are the scaling study's {large}-agent runs bit for bit (a run is a "
                  "prefix of a longer one)." if prefix else
                  f"(Their first {budget} episodes differ from the scaling study's {large}-agent runs.)"), "")
    report.table(pd.DataFrame(rows))
    vs_local = paired(ends["quicr"], ends["local"])
    if test.small_long is None:
        reading = (f"QUICR at {small} agents was not run for {s.learning.episodes} episodes, so the gap between the "
                   "sizes at the long budget is not measured here")
    else:
        reading = (under_training(test) + f" (QUICR at {small} at {s.learning.episodes} episodes: the {SMALL[key]} "
                   f"study's first {test.small_long.size} seeds, the scaling study's runs continued bit for bit)")
    report.add(("Reading (computed from the rows above): " if test.enough else
                "Reading (descriptive: the long runs are below rule 1): ")
               + f"at {large} agents, {reading}. At the end of the long runs {ci_text('QUICR', 'local', vs_local)}, "
               "so QUICR " + ("ends above local Q" if above(vs_local) else "ends below local Q" if below(vs_local)
                             else "and local Q are not told apart (rule 2)") + f" at {large} agents. {rising_text}", "")


def under_training(test: BudgetTest) -> str:
    """Whether QUICR's fall with scale is under-training, read from the budget test (``test.small_long`` given).

    The gap QUICR@small − QUICR@large at the figure's budget and at the long budget, and the share of it that
    closed; its narrowing is the per-seed gain at the largest size minus the per-seed gain at the smallest (the
    same runs at both budgets), with a Welch interval. "Part of the fall is under-training" needs that narrowing
    above 0; "the fall is under-training" needs, beyond it, rule 9's ratio at the long budget to pass (CI above
    :data:`KEEPS`). Whether QUICR at the largest size is still rising at the end of the long runs (rule 1,
    :func:`rises`) is said either way.
    """
    small, large, budget, long_budget = test.small, test.large, test.budget, test.long_episodes
    ratio_budget = ratio_ci(test.large_budget, test.small_budget)
    ratio_long = ratio_ci(test.large_long, test.small_long)
    gap_budget = float(test.small_budget.mean() - test.large_budget.mean())
    gap_long = float(test.small_long.mean() - test.large_long.mean())
    narrowing = welch_ci(test.large_long - test.large_budget_long, test.small_long - test.small_budget)
    gap = (f"the gap QUICR@{small} − QUICR@{large} is {gap_budget:+.3f} at {budget} episodes and {gap_long:+.3f} at "
           f"{long_budget} (both sizes)"
           + (f", so {100 * (1 - gap_long / gap_budget):.0f} % of it closed" if gap_budget > 0 else "")
           + f"; its narrowing, {narrowing[0]:+.3f} [{narrowing[1]:+.3f}, {narrowing[2]:+.3f}] (Welch), is "
           + ("above 0" if above(narrowing) else "not above 0"))
    rising = (f"QUICR at {large} is {'still' if rises(test.rising) else 'not shown to be'} rising at the end "
              f"(rule 1: its final minus its final at half the budget is "
              f"{test.rising[0]:+.3f} [{test.rising[1]:+.3f}, {test.rising[2]:+.3f}])")
    at_long = f"rule 9's ratio at {long_budget} episodes is {keeps_text(ratio_long)}"
    if keeps_side(ratio_budget) == "above":
        return f"there is no fall by rule 9 at the figure's budget (ratio {keeps_text(ratio_budget)}); {gap}"
    if not above(narrowing):
        return f"the long runs give no sign that the fall is under-training: {gap}; {at_long}; {rising}"
    if keeps_side(ratio_long) == "above":
        return (f"the fall below rule 9's line at the figure's budget is under-training: {gap}; {at_long}, which "
                f"passes rule 9; {rising}")
    if rises(test.rising):
        return (f"part of the fall is under-training: {gap}; {at_long}, which does not pass rule 9, and {rising}, "
                "so how much of the rest more training would close is open")
    return (f"part of the fall is under-training: {gap}; the rest is not closed within these runs: {at_long}, which "
            f"does not pass rule 9, and {rising}")


GRID_NOTE = (
    "The domain as built in `quicr_traffic/gridworld.py` (its docstring is the full definition): all agents start on "
    "the centre square; four moves, action 0 = right; a move off the grid stays put; after each step an agent observes "
    "its square's token, which pays its value only the first time anyone observes it in the episode, once however "
    "many observe it at that step (`token_pay = \"per_agent\"` in a scenario's [grid] pays it once per agent on it "
    f"instead, eq. 11 read literally; {section_number('gridworld', 1)}). The learners' state is (step, square), not the seed's (the square alone); the "
    f"ablation in {section_number('gridworld', 1)} measures the difference (`observe_time = false` in a scenario's "
    "[grid] runs the seed's state). "
    "The learners of every claim row are undiscounted (γ = 1, the seed's notation) but in the rows whose claim names "
    "a discount: the square-alone runs again with a discount (`[grid] discount`, which the seed's footnote 2 allows), "
    f"judged as rows of their own; {section_number('gridworld', 1)} says what the discount changes. QUICR's "
    "counterfactual: in the seed's eq. 4, r_t(s_t − s_{t,i} + c), agent i is moved to the absorbing state c, which "
    f"observes nothing, and {SEED_COUNTERFACTUAL}. That is the seed's definition: agent i in the absorbing state for "
    "the whole episode, the learner `quicr_episode`, so that the counterfactual's token history is the other agents' "
    "alone and does not depend on anything agent i did (an agent's rewards over an episode then sum to G − G_{−i}, "
    "which `tests/test_token_rewards.py` checks against a replay without the agent; with one agent, both readings "
    "of QUICR and local Q pay the global reward, and `tests/test_grid_learners.py` checks that their runs are Q's bit "
    "for bit under either token pay). "
    "The package's `quicr` is this package's variant: agent i is removed at the current step only, so the tokens it "
    "observed at earlier steps stay observed in the counterfactual, which then depends on agent i's past actions; it "
    "is cheaper, and kept beside the seed's definition, as the package's `quicr` learner and this project's "
    "earlier studies use it. Each figure's claim tables give the rows with this package's variant first, then the "
    "rows that read QUICR with the seed's definition (their setting line names `quicr_episode`); both are run in "
    "every study whose rows read QUICR and judged by the same rules. Every claim row that reads QUICR names its "
    "counterfactual, and the section's lead (above) says what the seed's definition gives. With eq. 11 read "
    "literally, QUICR's reward equals local Q's under this package's variant (removing agent i removes its own term "
    "only); the rows set apart as *by construction* follow from that variant, while under the seed's definition "
    "the reward is not local Q's "
    "under that pay and its rows are judged as any other. DL's counterfactual puts the agent on the square right of "
    "its previous one. A consequence of "
    "first-observation pay: two agents reaching a new token together get nothing under QUICR, both get it in full "
    "under local Q. Performance is G divided by an upper bound: the best assignment of distinct tokens to the n·T "
    "(agent, step) slots with a square at distance d only observable from step d on, solved exactly by the greedy "
    f"rule on its transversal matroid ({section_number('gridworld', 1)} says where it equals the total token value). "
    "This normaliser is an upper bound, not the exact optimum G* the traffic sections divide by: it can exceed the "
    f"optimum ({section_number('gridworld', 1)} compares it with the brute-force optimum on small grids and says "
    "where it exceeds it)."
)
#: What "its own start" is in this section (the referee's minor 3), said in the budget paragraph.
START_NOTE = (
    f"A learner's *own start* in this section is its mean over its first {START_EPISODES} episodes, a fixed count, "
    "not the first W = 2 % of the budget that sections 3–9 use (`START_EPISODES` in `analysis/gridworld.py`): so "
    "that the start level of one problem is the same at every budget it is run at (2,000, 4,000 and 10,000 "
    "episodes here), and the long runs and the figures share it."
)


#: Why the learned test also reads a learner's own start, which the Scope's rule 2 does not (the referee's minor 4);
#: :func:`start_reading` adds how many rows it changes.
START_READING = (
    "**Why the learned test here also reads the learner's own start.** The Scope's rule 2 reads no later baseline "
    "than the random level, since a learner's first episodes can already hold learning. Here every learner starts "
    f"from all-zero Q-tables on the same problem, and a final below its own first {START_EPISODES} episodes, even "
    "one above the random level, is a learner that lost what its first episodes held: no learned solution, which the "
    "seed's \"reach a lower performing solution\" asks for. The part can fail a learner that reached its level "
    f"within its first {START_EPISODES} episodes, the Scope's reason to read no later baseline; the count says how "
    "much it moves here."
)


def start_reading(effect: list[tuple[int, int]]) -> str:
    """:data:`START_READING` with its count: ``effect`` holds, claim table by claim table, (rows whose verdict at the
    figure's budget the own-start part changes, rows) (:func:`figure_claims`)."""
    moved, rows = sum(m for m, _ in effect), sum(n for _, n in effect)
    return (f"{START_READING} Computed: read with the random level alone, {moved} of the {rows} claim rows of this "
            f"section would get another verdict at the figure's budget (before rule 1's budget test and the "
            f"not-testable guards), in {sum(1 for m, _ in effect if m)} of its {len(effect)} claim tables.")


def insert_section(report_text: str, section_text: str) -> str:
    """``report_text`` with its grid-world section replaced, or inserted before the traffic figures (or appendix B)."""
    lines = report_text.splitlines()
    if HEADING in lines:
        start = lines.index(HEADING)
        end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
        lines = lines[:start] + section_text.rstrip("\n").splitlines() + [""] + lines[end:]
    else:
        before = (title("fig8", "").rstrip(), title("appendix", "").rstrip())
        at = next((i for i, line in enumerate(lines) if line.startswith(before)), len(lines))
        lines = lines[:at] + section_text.rstrip("\n").splitlines() + [""] + lines[at:]
    return "\n".join(lines) + "\n"
