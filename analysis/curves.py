"""Learning-curve statistics and the verdict rules of the report, in one place.

Every definition the report prints ("final", "peak", "episodes to 90 %", the
random level, the normalised gain; the first three from :mod:`quicr_traffic.curves`,
shared with ``quicr-traffic run``'s summary) and every rule that turns a measurement into
a verdict is a function here, and :data:`DEFINITIONS` / :data:`RULES` are the
sentences the report prints about them, so the text and the code cannot drift.

Seeds share common random numbers (trial ``i`` of every algorithm sees the same
start roads and draws), so comparisons between learners are paired by seed
(:func:`quicr_traffic.stats.paired_comparison`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from analysis.outline import number

# The definitions of "final", "peak" and "episodes to 90 %" live in the package, so that
# quicr-traffic run's summary and this report print the same numbers under the same names.
from quicr_traffic.curves import (  # noqa: F401 (re-exported for the report's sections)
    FINAL_FRACTION, LEVEL, censored_median, episodes_to_level, final_per_seed, median_text, peak, trailing,
    window_size,
)
from quicr_traffic.tables import evaluation_rows, training_rows
from quicr_traffic.stats import bootstrap_ci, paired_comparison, PairedComparison

#: Significance level of every test in the report.
ALPHA = 0.05
#: Equivalence margin of "nearly identical", in units of G*.
MARGIN = 0.02
#: A verdict needs at least this many seeds.
MIN_SEEDS = 10
#: Rule 3 is decided by which side of ±MARGIN a CI bound falls, and at 3 decimals 0.0196 and 0.0204 both print
#: "0.020": a number this close to one of its lines prints with a fourth decimal (:func:`rule3_text`).
NEAR_LINE = 0.0005
#: Rule 4's size: the paired rise and drop must each have a 95 % CI above this (in G/G*).
RISE_AND_DROP = 0.05
#: Rule 4's word where its rise cannot be measured (:func:`room_to_rise`): not a verdict of the rules.
NOT_TESTABLE = "not testable here"
#: A grid-world learner's *own start* (section 2): its mean over this many first episodes, at every budget.
GRID_START_EPISODES = 20
#: An alignment at or above this is "aligned" (sections 1 and 2.7); under it, a reward's sign disagrees with ΔG's in
#: at least one deviation in ten.
ALIGNED = 0.9
#: Rule 6: QUICR's normalised gain is at most 1, so a ratio of 10 needs a rival gain of at most 1/10; below this
#: the ratio is set by the rival's near-zero gain rather than by QUICR's, and is said to be unstable.
SMALL_GAIN = 0.1
#: Rule 4 needs its sign-flip tests: the fewest held-out seeds whose exact floor 2/2ⁿ is below ALPHA (2/2⁶ = 0.031).
MIN_TEST_SEEDS = 6

DEFINITIONS = (
    "**Performance** is G/G*, with G* the exact optimum (1.0 is the best achievable). "
    "**final**: each seed's mean over the last 10 % of episodes; the tables give the mean over seeds ± σ over seeds. "
    "**Smoothing** is a *trailing* running mean of W episodes (W = 2 % of the episodes, at least 5), so a smoothed "
    "value at episode e uses episodes e − W + 1 … e only (no look-ahead); before episode W − 1 it is the mean of the "
    "episodes so far (a partial window). "
    "**peak**: the maximum of the seed-averaged curve after that smoothing; **peak episode** is the last episode of "
    "the window where it occurs. Rule 4 and its rows use the **clear peak** instead: the maximum over the windows "
    "that do not overlap the first W episodes (those ending at episode 2W − 1 or later), so that a rise from the "
    "start can be measured against them. "
    "**episodes to 90 %**: per seed, the first episode at which its trailing W-episode mean reaches 0.9·G*; seeds "
    "that never do are censored at the budget, and the tables give the median over seeds (\"> budget\" when half "
    "or more never reach it) beside the count of seeds that did. "
    "**random level** G_random: the exact expectation of G/G* when every driver is on an independent uniform "
    "road (drivers who act uniformly at random end there in both problems: uniform starts, and a symmetric walk "
    "keeps the uniform distribution), shown as a dashed line; **episode 0** is each algorithm's own first episode "
    "(all Q-tables zero, so all algorithms play the same random episode on a seed). "
    "**normalised gain** (G − G_random)/(G* − G_random): 0 at random, 1 at the optimum; the one other gain, "
    "**gain over its own start** (final − episode 0)/(1 − episode 0), measures from a learner's own first episode "
    "instead of the exact random level. "
    "**greedy**: the ε = 0 policy evaluated without learning (`eval_every`), drawn as markers. "
    "**p floor**: the smallest p the two-sided sign-flip test can print. Up to 16 seeds the test is exact over all "
    f"2ⁿ sign vectors and its floor is 2/2ⁿ ({2 / 2 ** 10:.2g} at n = 10, {2 / 2 ** 5:g} at n = 5); above 16 seeds it "
    "draws 100,000 random "
    "sign vectors, and a printed 1e-05 is that resampling's floor, not a measured probability. At 10 seeds a "
    "percentile bootstrap interval is narrower than it should be (it under-covers at small n), which is one reason "
    "rule 2 also asks for the exact test's p; that p cannot go below 2/2¹⁰, above the Holm threshold of the report's "
    "family of tests, so a verdict resting on it is marked ‡ in appendix C: more seeds, not another test, would keep "
    "it."
)

RULES = (
    "Verdict words compare a measurement with the seed's sentence: **consistent** (the sentence holds), "
    "**partly consistent**, **not consistent**, or **no verdict** (the study is too small to judge, or its test "
    "cannot decide: a CI that straddles the line the rule draws, where either side would give a different word). The seed's "
    "text has no figure data, so \"consistent\" means the qualitative sentence holds here, not that a number was "
    "reproduced. Rules, applied by `analysis/curves.py`:\n\n"
    f"1. A verdict needs at least {MIN_SEEDS} seeds and the scenario's full episode budget; otherwise **no verdict**. "
    "The budget must also be enough: a learner is *still rising* when its final minus its final at half the budget "
    f"(the 10 % of episodes that ends there), paired over seeds, has a 95 % CI above +{MARGIN}. Every verdict read "
    "on learners' finals (rules 2, 3, 6 and 12–14) is read again with each still-rising learner's finals raised by "
    "that gain once more (another half budget at the last half's pace), and withheld (**no verdict**) where that "
    f"changes it: in sections {number('fig8')}–{number('single')}, on the SUMO ring and freeway "
    f"({number('ring')}, {number('freeway')}: on the score in the episodes, the one measured along the way; an "
    f"allocation placed afresh has no half-budget value, and is read as settled when its learners' scores in the "
    f"episodes are) and in the learning rules (section {number('rules')}); the robustness grid (section "
    f"{number('robustness')}) counts its cells so. Each section prints the gains. Rules 4 and 5 read a curve's "
    "shape and speed, not its end, and are not read again. Section "
    f"{number('gridworld')} applies the same test (its rows on the first episodes, a curve's speed, not read "
    "again), and where its long runs show a still-rising learner settled, they decide.\n"
    "2. \"A ends above B\": the paired per-seed difference of final performance has a two-sided sign-flip p < 0.05 "
    "and a 95 % bootstrap CI above 0 (n seeds, the test and the CI are printed with it). A claim that a learner ends "
    "above or outperforms another also needs that learner to have **learned** (`curves.learned`): its final above "
    "the random level by rule 2, paired over seeds (the exact level; on SUMO's measured scores, which have none, "
    "and in the robustness grid's cells at T = 4, whose G* varies with each episode's start roads, each seed's "
    "episode 0, the same uniformly random episode for every learner). No later baseline is read: every learner "
    "updates from its first episode, so its first episodes can already contain learning, and a learner that reached "
    "its level within them would fail a test against them whatever its level. Where the data say it has not learned "
    "(its final significantly below the random level), the claim is **not consistent**; where its test cannot "
    "decide (a CI straddling 0), the row is **degenerate** and gets **no verdict**, unless the claim's own "
    "comparison is significantly against it (e.g. a rival significantly above), which stays **not consistent**, the "
    "row marked *against the sentence*. The two cases are not symmetric by design: a lead for the favoured learner "
    "supports the sentence only if that learner has learned, which the test cannot tell, while a rival significantly "
    "above it contradicts the sentence whether it has learned or not (`curves.favoured`, the one rule of every "
    "traffic section; section "
    + number("gridworld") + " states its own learned test). The row prints the test.\n"
    f"3. \"A and B perform nearly identically\": **consistent** when the 95 % CI of the paired difference lies "
    f"inside ±{MARGIN} of G* (an equivalence margin; a significant difference inside the margin is stated as such). "
    "When the CI leaves the margin, the difference is *significant* when it passes rule 2 in either direction: "
    f"**partly consistent** when significant with its mean within ±{2 * MARGIN:g}, **not consistent** when "
    f"significant beyond ±{2 * MARGIN:g}, and **no verdict** (not shown either way) when not significant. A CI bound "
    f"within {NEAR_LINE:g} of ±{MARGIN} (and a difference within {NEAR_LINE:g} of ±{2 * MARGIN:g}) prints with 4 "
    "decimals, so that the side of the line it falls on shows.\n"
    "4. \"rises, then falls\": the clear peak's window is located on the even-numbered seeds and tested on the "
    "odd-numbered ones (so the seeds that choose the window do not test it), by two paired changes: the rise, the "
    "peak window minus the first W episodes, and the drop, the peak window minus the final. Each change is *above* "
    f"rule 4's line when its 95 % CI lies above {RISE_AND_DROP} with a sign-flip p < 0.05, *below* it when its CI "
    f"lies wholly below {RISE_AND_DROP}, and otherwise *straddles* it. **Not consistent** when the data contradict "
    "the shape: the peak is not in the first half of the episodes, or a change lies below the line. Otherwise **no "
    "verdict** when a change straddles the line (either side would give a different word), or when the test seeds "
    f"are too few for the exact test, which on n test seeds cannot go below 2/2ⁿ, to reach 0.05 (fewer than "
    f"{MIN_TEST_SEEDS} test seeds, fewer than {2 * MIN_TEST_SEEDS} seeds; {2 / 2 ** (MIN_SEEDS // 2):g} at the "
    f"{MIN_SEEDS // 2} of {MIN_SEEDS}). Otherwise, both changes above the line: **consistent** when every test "
    "seed's mean over the peak window exceeds its final mean, **partly consistent** when only their mean does. "
    f"Rule 4 is *{NOT_TESTABLE}* (in place of a verdict) where no learner of the study ends more than {RISE_AND_DROP} "
    "above the seeds' episode 0 on the score read: a rise of the line's size is then not shown to be possible.\n"
    "5. \"learns slowly\" (Q against QUICR): Q's median episodes to 90 % is at least 3× QUICR's, or Q's is censored "
    "while QUICR's is not; **no verdict** when QUICR's is censored too (neither reaches the level).\n"
    "6. \"up to ten times better\", two sentences: the introduction's \"than standard Q-learning\", judged against "
    "Q, and the abstract's \"up to a ten fold increase in performance over existing methods\", judged against Q, "
    "local Q and DL. Performance is read as the normalised gain, the improvement on the random level: per seed, "
    "QUICR's normalised gain minus ten times the rival's (95 % bootstrap CI over seeds, paired), at each size and "
    "rival the sentence names, counting a (size, rival) only where the rival has learned by rule 2 (its final above "
    "the exact random level; a rival not shown above it may have a gain of 0 or less, and ten times that is at most "
    "0, so the sentence would hold against it for any learner that learned and would say nothing about QUICR; a "
    "small positive gain is a real test, QUICR's gain having to exceed ten times it, and counts): **consistent** "
    "when the CI lies above 0 at a counted (size, rival) where QUICR has learned (rule 2), **not consistent** when "
    "it lies below 0 at every counted one, **no verdict** otherwise or where none counts. The count moves with the "
    "rivals: a rival that falls to the random level leaves it, and the sentence is then read on the others, so a "
    "rival doing worse can turn consistent into not consistent (the every-rival reading below is printed beside for "
    "that reason). A difference, not a "
    "ratio: it grows as the rival does worse (a rival below random included), with no near-zero denominator to "
    f"make it unstable; the ratio of normalised gains is printed beside, flagged unstable where the rival's own gain "
    f"has a CI reaching {SMALL_GAIN:g} or below, and the abstract's sentence is read again with every rival counted "
    "and on raw final G/G* (two sensitivity readings, the second the paired ratio of finals against 10). Rule 1 "
    "reads rule 6 both ways: a learner still "
    "falling (its final minus its final at half the budget has a CI below −0.02) is read again with that change "
    "once more too, as a rising one is.\n"
    "7.–11. The grid world's own rules (\"performs poorly\", \"barely above random\", \"holds up with many agents\", "
    f"\"at every size\", \"stagnates\") are defined at the top of section {number('gridworld')}, each from rules 2 "
    "and 3. **Local forms**, each stated in full where it is applied: section "
    f"{number('gridworld')} states how its long runs enter rule 1, its own form of rule 12 (raw finals beside the "
    "normalised gain, partly consistent when only one falls) and its own learned test (the final above the exact "
    f"random level and above the learner's own start, its mean over its first {GRID_START_EPISODES} episodes, both "
    "by rule 2, unlike the learned test above, which reads the random level alone); section 6.6 states which of its "
    "two scores gives its answer; section 9 states the rule of its λ sweep for the seed's mechanism, "
    "whose rows are this project's readings and are counted apart.\n"
    "12. \"rises / falls / improves with drivers\": the 95 % CIs over seeds at the smallest and the largest size do "
    "not overlap, in the claimed direction.\n"
    "13. \"constant\" (unaffected by the number of drivers): the range of the means over the sizes is at most 0.05; "
    "rule 1 reads it both ways, as rule 6: a level moves with a learner still falling as with one still rising.\n"
    "14. \"ends below its initial level\": at the largest size, episode 0 minus the final is above 0 by rule 2.\n\n"
    "Other words in the claim tables: **not judged** (a study that checks execution rather than the claim: the SUMO "
    f"highway, sections {number('sumo', 1)}–{number('sumo', 3)}); **{NOT_TESTABLE}** (rule 4 without room to rise; in section {number('gridworld')}, every claim of a setting where a lone Q-learner, the single-agent control, ends below one random walker, and a claim that favours a learner in a setting where no learner has learned); **seen in N episodes** / **not seen** (a description, for a claim the seed makes of "
    "another domain); in the learning-rules section *holds* (rule 2 against each of the three other schemes) and "
    "*not shown against …* (names the schemes against which rule 2 fails); in the robustness section a "
    "claim's count of the cells where it holds, and of those that rule 1 (a still-rising learner) or rule 4 (too "
    "few seeds) leaves undecided (at 500 drivers, with fewer seeds than rule 1 asks: a description by sign "
    "agreement, not a verdict). The verdicts at a glance, after this Scope, gather every claim table, whatever its "
    "words, per seed sentence and setting, counting the verdict words of these rules apart from the other words; "
    "appendix C, the verdict table, lists every row with its evidence and the multiplicity correction."
)


# --------------------------------------------------------------------------- curves


def seed_matrix(episodes: pd.DataFrame, algorithm: str, drivers: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Performance per (seed, episode) of one algorithm's training rows, and the seed ids (sorted)."""
    rows = training_rows(episodes)
    rows = rows[rows["algorithm"] == algorithm]
    if drivers is not None:
        rows = rows[rows["drivers"] == drivers]
    table = rows.pivot_table(index="seed", columns="episode", values="performance", aggfunc="mean").sort_index()
    return table.to_numpy(), table.index.to_numpy()


def speed_text(times: np.ndarray, budget: int) -> str:
    """``median 41 (30/30 seeds reach it)`` or ``> 2000 (13/30 reach it)``."""
    reached = int(np.isfinite(times).sum())
    return f"{median_text(censored_median(times), budget)} ({reached}/{times.size} seeds reach it)"


@dataclass(frozen=True)
class CurveStats:
    """One algorithm's curve statistics over seeds (see :data:`DEFINITIONS`)."""

    algorithm: str
    seeds: int
    episodes: int
    episode0: float
    early: float
    peak: float
    peak_episode: int
    final: np.ndarray
    peak_window: np.ndarray
    to_level: np.ndarray
    greedy_final: float
    #: Rule 4 without selection bias: the peak episode located on the even-numbered seeds, and the odd-numbered
    #: seeds' means over that window and over the final 10 % (with fewer than 4 seeds: all seeds for both).
    held_out_peak_episode: int = 0
    held_out_window: np.ndarray = field(default_factory=lambda: np.empty(0))
    held_out_final: np.ndarray = field(default_factory=lambda: np.empty(0))
    #: The same test seeds' means over the curve's first W episodes (W: :func:`window_size`), for the rise.
    held_out_start: np.ndarray = field(default_factory=lambda: np.empty(0))
    #: The clear peak of all seeds (:func:`clear_peak`): what rule 4's rows print.
    clear_peak: float = math.nan
    clear_peak_episode: int = 0
    #: Each seed's mean over the 10 % of episodes that ends at half the budget (rule 1's budget test).
    half_final: np.ndarray = field(default_factory=lambda: np.empty(0))
    #: Each seed's episode 0 (all Q-tables zero: the same uniformly random episode for every learner on a seed).
    first: np.ndarray = field(default_factory=lambda: np.empty(0))

    @property
    def final_mean(self) -> float:
        return float(self.final.mean())

    @property
    def final_std(self) -> float:
        return float(self.final.std(ddof=1)) if self.final.size > 1 else 0.0


def early_episodes(n: int) -> int:
    """How many of ``n`` episodes "early (first 5 %)" averages: 5 % of them, at least one."""
    return max(1, int(0.05 * n))


def clear_peak(matrix: np.ndarray) -> tuple[float, int]:
    """``(peak, peak episode)`` over the trailing windows that do not overlap the first W episodes.

    Rule 4 compares the peak window with the first W episodes, so a window that shares episodes with them (or a
    partial window of the first W − 1) cannot be its peak. A curve too short to have such a window gives its last.
    """
    w = window_size(matrix.shape[1])
    smooth = trailing(matrix.mean(axis=0), w)
    first = min(2 * w - 1, smooth.size - 1)
    episode = first + int(np.argmax(smooth[first:]))
    return float(smooth[episode]), episode


def curve_stats(episodes: pd.DataFrame, algorithm: str, drivers: int | None = None) -> CurveStats:
    """Statistics of one algorithm's runs (one driver count)."""
    matrix, _ = seed_matrix(episodes, algorithm, drivers)
    greedy = evaluation_rows(episodes)
    greedy = greedy[greedy["algorithm"] == algorithm]
    if drivers is not None:
        greedy = greedy[greedy["drivers"] == drivers]
    greedy_final = float(greedy[greedy["episode"] == greedy["episode"].max()]["performance"].mean()) if len(greedy) else math.nan
    return matrix_stats(matrix, algorithm, greedy_final)


def matrix_stats(matrix: np.ndarray, algorithm: str, greedy_final: float = math.nan) -> CurveStats:
    """:func:`curve_stats` of a performance matrix (seeds × episodes) given directly (the robustness grid's cells)."""
    n = matrix.shape[1]
    peak_value, peak_episode = peak(matrix)
    start = max(0, peak_episode - window_size(n) + 1)
    locate, test = (matrix[0::2], matrix[1::2]) if matrix.shape[0] >= 4 else (matrix, matrix)
    _, held_out_episode = clear_peak(locate)
    clear_value, clear_episode = clear_peak(matrix)
    held_start = max(0, held_out_episode - window_size(n) + 1)
    return CurveStats(
        held_out_peak_episode=held_out_episode,
        held_out_window=test[:, held_start: held_out_episode + 1].mean(axis=1),
        held_out_final=final_per_seed(test), held_out_start=test[:, : window_size(n)].mean(axis=1),
        algorithm=algorithm, seeds=matrix.shape[0], episodes=n, episode0=float(matrix[:, 0].mean()),
        early=float(matrix[:, : early_episodes(n)].mean()), peak=peak_value,
        peak_episode=peak_episode, final=final_per_seed(matrix),
        peak_window=matrix[:, start: peak_episode + 1].mean(axis=1), to_level=episodes_to_level(matrix),
        greedy_final=greedy_final, clear_peak=clear_value, clear_peak_episode=clear_episode,
        half_final=half_final_per_seed(matrix), first=matrix[:, 0],
    )


def half_final_per_seed(matrix: np.ndarray) -> np.ndarray:
    """Each seed's mean over the 10 % of the episodes that ends at half the budget (episodes 0.4 n .. 0.5 n − 1):
    the final that half the budget gives."""
    n = matrix.shape[1]
    stop = max(1, n // 2)
    return matrix[:, max(0, stop - max(1, int(round(FINAL_FRACTION * n)))): stop].mean(axis=1)


def rising(final: np.ndarray, half: np.ndarray) -> bool:
    """Rule 1's *still rising*, on per-seed finals and the same seeds' finals at half the budget: their paired
    difference (:func:`compare`) has a 95 % CI above rule 3's margin. The one test of every section."""
    final, half = np.asarray(final, dtype=float), np.asarray(half, dtype=float)
    return final.size == half.size and final.size > 1 and compare(final, half).ci[0] > MARGIN


def falling(final: np.ndarray, half: np.ndarray) -> bool:
    """*Still falling*, :func:`rising`'s mirror: the paired difference final − half has a 95 % CI below −MARGIN."""
    final, half = np.asarray(final, dtype=float), np.asarray(half, dtype=float)
    return final.size == half.size and final.size > 1 and compare(final, half).ci[1] < -MARGIN


def extended(final: np.ndarray, half: np.ndarray) -> np.ndarray:
    """The finals rule 1 re-reads a verdict on: each seed's final plus its own second-half gain once more when
    :func:`rising` (another half budget at the last half's pace), the finals themselves otherwise."""
    final, half = np.asarray(final, dtype=float), np.asarray(half, dtype=float)
    return 2 * final - half if rising(final, half) else final


def second_half_gain(s: CurveStats) -> PairedComparison | Untested:
    """Rule 1's budget test of a curve: final minus the final at half the budget, paired over seeds."""
    return compare(s.final, s.half_final)


def still_rising(s: CurveStats) -> bool:
    """:func:`rising` of a curve's finals."""
    return rising(s.final, s.half_final)


def extended_final(s: CurveStats) -> np.ndarray:
    """:func:`extended` of a curve's finals."""
    return extended(s.final, s.half_final)


def settle(judge: Callable[[dict], object], finals: dict, halves: dict, *,
           both_ways: bool = False) -> tuple[object, str]:
    """Rule 1's budget test of any verdict: ``judge`` (finals by key -> its outcome: True, False or None) read on
    the per-seed ``finals`` and again on :func:`extended` finals, every key's finals at half the budget in
    ``halves`` (a key without them is read as settled).

    An outcome may also be a tuple of :func:`word`'s arguments (``(outcome, partly)``, rule 3).
    Returns ``(outcome, note)``: the outcome on the finals, or None (no verdict) when the outcome on the extended
    finals differs from it; ``note`` names the still-rising keys, the word at the budget and what the extension gives ("" when none
    rises).
    The one test of every section's budget (sections 3-6, 8, 9; the grid world's :class:`Settling` reads
    :func:`rising` and :func:`extended` too).

    With ``both_ways`` a key still falling (:func:`falling`) is read again with its second-half change once more
    too: rule 6 reads a ratio whose denominator is a rival's gain, which a fall moves as much as a rise does.
    """
    outcome = judge(finals)
    up = [k for k in finals if k in halves and rising(finals[k], halves[k])]
    down = [k for k in finals if both_ways and k in halves and falling(finals[k], halves[k])]
    if not up and not down:
        return outcome, ""
    moved = {k: 2 * np.asarray(v, dtype=float) - np.asarray(halves[k], dtype=float) if k in down
             else extended(v, halves[k]) if k in halves else v for k, v in finals.items()}
    again = judge(moved)
    names = "; ".join(part for part in (f"{_key_names(up)} still rising" if up else "",
                                        f"{_key_names(down)} still falling" if down else "") if part)
    change = "gain" if not down else "second-half change"
    if again == outcome:
        return outcome, f"rule 1 (budget): {names}, the verdict stands with its {change} once more"
    said, now = (word(*o) if isinstance(o, tuple) else word(o) for o in (again, outcome))
    return None, (f"rule 1 (budget): not settled, {names}: at the budget the rule gives {now.strip('*')}, with its "
                  f"{change} once more {said.strip('*')}")


def _key_names(keys: list) -> str:
    """:func:`settle`'s still-rising keys as its note names them: ``q and dl``, or ``q at 40, 100`` for
    ``("q", 40), ("q", 100)`` (a key ``(learner, size)``)."""
    if not all(isinstance(k, tuple) for k in keys):
        return " and ".join(map(str, keys))
    sizes: dict = {}
    for learner, *rest in keys:
        sizes.setdefault(learner, []).append(" ".join(map(str, rest)))
    return " and ".join(f"{learner} at {', '.join(at)}" for learner, at in sizes.items())


def settled_above(a: CurveStats, b: CurveStats) -> tuple[bool | None, PairedComparison | Untested, str]:
    """Rule 2 with rule 1's budget test (:func:`settle`): ``(holds, comparison, note)``; ``holds`` is None (no
    verdict) when the verdict on :func:`extended_final` differs from the one on the finals, and ``note`` then says
    what it would be."""
    holds, c = above(a.final, b.final)
    settled, note = settle(lambda f: above(f[a.algorithm], f[b.algorithm])[0],
                           {a.algorithm: a.final, b.algorithm: b.final},
                           {x.algorithm: x.half_final for x in (a, b) if x.half_final.size == x.final.size})
    return settled, c, f"; {note}" if note else ""


def budget_line(stats: dict[str, CurveStats], label: str = "") -> str:
    """Rule 1's budget test of a study, one line: every learner's second-half gain, the still-rising ones marked
    (``label`` follows the line's bold name: ``", taught by SUMO"``)."""
    parts = [f"{a} {second_half_gain(s).text()}" + (" **still rising**" if still_rising(s) else "")
             for a, s in stats.items() if s.half_final.size == s.final.size]
    return (f"**Rule 1's budget test{label}** (final minus the final at half the budget, paired over seeds; still rising when "
            f"the CI lies above +{MARGIN}): " + "; ".join(parts) + ".")


def stats_table(stats: dict[str, CurveStats], random_level: float) -> pd.DataFrame:
    """The per-algorithm table of a learning-curve section."""
    rows = []
    for a, s in stats.items():
        rows.append({
            "algorithm": a,
            "episode 0": s.episode0,
            "early (first 5 %)": s.early,
            "peak": s.peak,
            "peak episode": float(s.peak_episode),
            "final": f"{s.final_mean:.3f} ± {s.final_std:.3f}",
            "greedy (ε = 0) at the end": s.greedy_final,
            "normalised gain": normalised_gain(s.final_mean, random_level),
            "episodes to 90 % of G* (median)": speed_text(s.to_level, s.episodes),
        })
    frame = pd.DataFrame(rows)
    if frame["greedy (ε = 0) at the end"].isna().all():
        frame = frame.drop(columns=["greedy (ε = 0) at the end"])
    return frame


# --------------------------------------------------------------------------- baselines and gains


def random_level(drivers: int, utility: np.ndarray, optimum: float) -> float:
    """Exact E[G]/G* when each of ``drivers`` drivers is on an independent uniform road.

    Args:
        drivers: n.
        utility: ``f_j(x)`` for ``x = 0 .. n`` at least, shape ``(m, >= n + 1)``.
        optimum: G*.
    """
    m = utility.shape[0]
    if m == 1:
        return float(utility[0, drivers] / optimum)
    x = np.arange(drivers + 1)
    # Binomial(n, 1/m) probabilities through log-gamma: exact to rounding for every n we run.
    log_choose = np.array([math.lgamma(drivers + 1) - math.lgamma(k + 1) - math.lgamma(drivers - k + 1) for k in x])
    pmf = np.exp(log_choose + x * math.log(1.0 / m) + (drivers - x) * math.log1p(-1.0 / m))
    return float((utility[:, : drivers + 1] @ pmf).sum() / optimum)


def normalised_gain(performance: float | np.ndarray, random: float) -> float | np.ndarray:
    """(G − G_random)/(G* − G_random) in units of G* (G* = 1)."""
    return (np.asarray(performance) - random) / (1.0 - random)


def interval(values: np.ndarray) -> tuple[float, float]:
    """95 % percentile bootstrap CI of the mean over seeds; NaNs for a single seed."""
    values = np.asarray(values, dtype=float)
    return bootstrap_ci(values) if values.size > 1 else (math.nan, math.nan)


def gain_ratio(a: np.ndarray, b: np.ndarray, random: float) -> tuple[float, tuple[float, float]]:
    """Ratio of mean normalised gains a/b over paired seeds, with a 95 % bootstrap CI (seeds resampled in pairs)."""
    ga, gb = normalised_gain(a, random), normalised_gain(b, random)
    index = np.arange(ga.size, dtype=float)

    def ratio(resampled: np.ndarray) -> np.ndarray:
        i = resampled.astype(int)
        return ga[i].mean(axis=1) / gb[i].mean(axis=1)

    return float(ga.mean() / gb.mean()), bootstrap_ci(index, statistic=ratio)


# --------------------------------------------------------------------------- verdicts


@dataclass(frozen=True)
class Untested:
    """A difference over fewer than two seeds: stated, never tested."""

    difference: float
    n: int
    ci: tuple[float, float] = (math.nan, math.nan)
    p_value: float = math.nan

    def text(self, digits: int = 3) -> str:
        return f"{self.difference:+.{digits}f} (n = {self.n}: no test)"


def compare(a: np.ndarray, b: np.ndarray) -> PairedComparison | Untested:
    """:func:`quicr_traffic.stats.paired_comparison`, or an :class:`Untested` difference for a single seed."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.size < 2:
        return Untested(float((a - b).mean()), int(a.size))
    return paired_comparison(a, b)


def enough(seeds: int, episodes: int, budget: int) -> bool:
    """Rule 1: at least MIN_SEEDS seeds and the full episode budget."""
    return seeds >= MIN_SEEDS and episodes >= budget


NO_VERDICT = "**no verdict**"


def word(ok: bool | None, partly: bool = False) -> str:
    """The verdict word of a rule's outcome; ``ok`` None when the data cannot decide it (e.g. rule 5 with both
    learners censored), which is :data:`NO_VERDICT`."""
    if ok is None:
        return NO_VERDICT
    return "**consistent**" if ok else ("**partly consistent**" if partly else "**not consistent**")

#: The verdict words of the rules, as printed without bold: :func:`word`'s three and :data:`NO_VERDICT`.
VERDICT_WORDS = ("consistent", "partly consistent", "not consistent", "no verdict")


def above(a: np.ndarray, b: np.ndarray) -> tuple[bool, PairedComparison | Untested]:
    """Rule 2: a ends above b."""
    c = compare(a, b)
    return c.p_value < ALPHA and c.ci[0] > 0, c


def identical(a: np.ndarray, b: np.ndarray) -> tuple[bool, PairedComparison | Untested]:
    """Rule 3: the paired difference's CI lies inside ±MARGIN."""
    c = compare(a, b)
    return -MARGIN < c.ci[0] and c.ci[1] < MARGIN, c


def nearly_identical(a: np.ndarray, b: np.ndarray) -> tuple[bool | None, bool, PairedComparison | Untested]:
    """Rule 3 in full, as the Scope states it: ``(outcome, partly, comparison)`` for :func:`word`.

    Consistent when the paired difference's 95 % CI lies inside ±MARGIN; when it leaves the margin, the difference
    is *significant* when it passes rule 2 in either direction (sign-flip p < ALPHA and a CI that excludes 0):
    partly consistent when the significant mean difference is within ±2·MARGIN, not consistent when it is beyond;
    a CI that leaves the margin without a significant difference is no verdict (outcome None: not shown either way).
    """
    inside, c = identical(a, b)
    if inside:
        return True, False, c
    if not significant(c):
        return None, False, c
    return False, abs(c.difference) <= 2 * MARGIN, c


def significant(c: PairedComparison | Untested) -> bool:
    """Rule 2 in either direction: sign-flip p < ALPHA and a 95 % CI that excludes 0."""
    return c.p_value < ALPHA and (c.ci[0] > 0 or c.ci[1] < 0)


def rule3_outcome(c: PairedComparison | Untested) -> str:
    """What :func:`nearly_identical` read off a comparison, in words (for the row's evidence)."""
    if -MARGIN < c.ci[0] and c.ci[1] < MARGIN:
        return (f"CI inside ±{MARGIN:g}" + (", a significant difference inside the margin" if significant(c) else ""))
    if not significant(c):
        return f"CI leaves ±{MARGIN:g} with no significant difference: not shown either way"
    return (f"CI leaves ±{MARGIN:g}, a significant difference "
            + (f"within ±{2 * MARGIN:g}" if abs(c.difference) <= 2 * MARGIN else f"beyond ±{2 * MARGIN:g}"))


@dataclass(frozen=True)
class Learned:
    """The *learned* test of a learner (:func:`learned`): its final against the random level."""

    name: str
    vs_random: PairedComparison | Untested
    #: How the random level was read, as the text names it ("the exact random level 0.691", "episode 0").
    random: str

    @property
    def ok(self) -> bool:
        """Rule 2: the final above the random level."""
        return self.vs_random.p_value < ALPHA and self.vs_random.ci[0] > 0

    @property
    def below(self) -> bool:
        """Rule 2 reversed: the final significantly below the random level (the data contradict that it learned)."""
        return against(self.vs_random)

    @property
    def decided(self) -> bool | None:
        """True when it has learned (:attr:`ok`), False when the data say it has not (:attr:`below`), None when
        the test cannot decide (a CI that straddles 0: not shown to have learned, not shown below)."""
        return True if self.ok else (False if self.below else None)

    def status(self) -> str:
        return {True: "learned", False: NOT_LEARNED, None: "cannot decide"}[self.decided]

    def text(self) -> str:
        return f"{self.name} learned? final − {self.random}: {short_text(self.vs_random)} ({self.status()})"


#: :meth:`Learned.status` of a learner significantly below its random level: the words with which a row's evidence
#: says that a test went significantly against the sentence (:mod:`analysis.verdicts` reads them).
NOT_LEARNED = "not learned: below"


def short_text(c: PairedComparison | Untested) -> str:
    """A comparison in short: ``+0.094 [+0.088, +0.100], p = 0.002, n = 10``."""
    if isinstance(c, Untested):
        return c.text()
    return f"{c.difference:+.3f} [{c.ci[0]:+.3f}, {c.ci[1]:+.3f}], p = {c.p_value:.2g}, n = {c.n}"


def learned(name: str, final: np.ndarray, random: float | np.ndarray) -> Learned:
    """Has learner ``name`` learned? The one test of every traffic claim that a learner ends above or outperforms
    another (sections 3-6, 8 and 9): its per-seed ``final`` above the random level by rule 2, paired over seeds.

    ``random`` is the exact random level (a number; the one-sample test against it), or, where there is none (the
    SUMO scores; the robustness grid's cells at T = 4, whose G* varies with each episode's start roads), each seed's
    episode 0, in which every learner plays the same uniformly random episode.

    The test reads no later baseline, such as the learner's mean over its first W episodes: every learner here
    updates from its first episode, so that window can already contain learning, and a learner that reached its
    level within it would fail a test against it whatever its level (the robustness grid's cells at α = 1).
    """
    final = np.asarray(final, dtype=float)
    exact = np.ndim(random) == 0
    level = np.full(final.shape, float(random)) if exact else np.asarray(random, dtype=float)
    return Learned(name, compare(final, level),
                   f"the exact random level {float(random):.3f}" if exact else "its episode 0 (random)")


def learned_of(s: CurveStats, random: float | None = None, name: str | None = None) -> Learned:
    """:func:`learned` of a curve: its finals against ``random`` (the exact level; None: each seed's episode 0)."""
    return learned(name or s.algorithm, s.final, s.first if random is None else random)


def favoured(outcome: bool | None, *learners: Learned, contradicted: bool | None = None) -> bool | None:
    """A claim's outcome with the learners it favours checked, the one rule of every traffic section.

    Not consistent (False) when the data say a favoured learner has not learned (its final significantly below the
    random level, :attr:`Learned.below`). When a favoured learner's test cannot decide (a CI
    straddling 0), the row is *degenerate* (:func:`degenerate_note`) and gets no verdict (None), unless the data
    contradict the sentence anyway: ``contradicted`` (the claim's own comparison significantly against it, e.g. a
    rival significantly above) keeps a False outcome False. Otherwise the outcome itself. ``contradicted`` None (not
    given) keeps every False outcome False.
    """
    return favoured_decision(outcome, [x.decided for x in learners], contradicted)


def favoured_decision(outcome: bool | None, decided: list[bool | None], contradicted: bool | None = None
                      ) -> bool | None:
    """:func:`favoured` on the favoured learners' :attr:`Learned.decided` values alone, for a section that runs
    its own learned tests (section 2): the one place the rule is written."""
    if any(d is False for d in decided):
        return False
    if any(d is None for d in decided):
        return False if outcome is False and contradicted is not False else None
    return outcome


def against(c: PairedComparison | Untested) -> bool:
    """The comparison significantly against the claim (rule 2 reversed: p < ALPHA and a CI below 0)."""
    return c.p_value < ALPHA and c.ci[1] < 0


#: The mark that opens the evidence of a degenerate row, as section 2's rows open theirs.
DEGENERATE = "**degenerate**"
#: The mark that opens the evidence of a row that :func:`favoured` reads as not consistent only because its
#: comparison is significantly against the sentence (a favoured learner's learned test cannot decide): the row's
#: verdict rests on that comparison, printed right after the mark (:mod:`analysis.verdicts` reads its p).
CONTRADICTED = "**against the sentence**"


def degenerate_note(outcome: bool | None, *learners: Learned, contradicted: bool | None = None) -> str:
    """The mark and reason that open a row's evidence when a favoured learner's learned test cannot decide: the
    :data:`DEGENERATE` mark when :func:`favoured` withholds the verdict, the :data:`CONTRADICTED` mark when it gives
    not consistent only because ``contradicted``; "" otherwise."""
    if outcome is None or not any(x.decided is None for x in learners) or any(x.decided is False for x in learners):
        return ""
    open_ = ", ".join(x.name for x in learners if x.decided is None)
    held = favoured(outcome, *learners, contradicted=contradicted)
    if held is None:
        return (f"{DEGENERATE}: the learned test of {open_} cannot decide (its final is neither shown above nor "
                "below its random level: the CI straddles 0), and the comparison does not contradict the sentence, "
                "so no verdict; ")
    if held is False and contradicted:
        return (f"{CONTRADICTED}: the learned test of {open_} cannot decide, but the comparison is significantly "
                "against the sentence, so not consistent (it rests on that comparison); ")
    return ""


def rule3_text(c: PairedComparison | Untested) -> str:
    """A rule-3 comparison as :meth:`~quicr_traffic.stats.PairedComparison.text` prints it, except that a CI bound
    within :data:`NEAR_LINE` of ±MARGIN, and a difference within it of ±2·MARGIN ("partly"), get 4 decimals."""
    if isinstance(c, Untested):
        return c.text()

    def number(value: float, line: float) -> str:
        return f"{value:+.{4 if abs(abs(value) - line) < NEAR_LINE else 3}f}"

    lo, hi = c.ci
    return (f"{number(c.difference, 2 * MARGIN)} (95 % CI [{number(lo, MARGIN)}, {number(hi, MARGIN)}], "
            f"sign-flip p = {c.p_value:.2g}, n = {c.n})")



def _side(c: PairedComparison | Untested) -> str:
    """Where one of rule 4's changes (the rise or the drop) falls against its line :data:`RISE_AND_DROP`: "above"
    (a 95 % CI above the line and a sign-flip p < ALPHA), "below" (a CI wholly below the line: the change is shown
    smaller than the rule asks, or absent), or "straddles" (neither: the test cannot decide which side)."""
    if c.ci[0] > RISE_AND_DROP and c.p_value < ALPHA:
        return "above"
    return "below" if c.ci[1] < RISE_AND_DROP else "straddles"


def _rule4(early: bool, sides: list[str], every: bool, n: int) -> tuple[bool | None, bool]:
    """Rule 4's outcome ``(outcome, partly)`` for :func:`word`: not consistent when the data contradict the shape (the
    peak not in the first half, or a change wholly below the line); otherwise no verdict when a change straddles the
    line or the test seeds are too few for the exact test to reach ALPHA at all; otherwise consistent when every test
    seed falls from the peak window to its final, partly consistent when only their mean does."""
    if not early or "below" in sides:
        return False, False
    if n < MIN_TEST_SEEDS or "straddles" in sides:
        return None, False
    return (True, False) if every else (False, True)


def rule4_reading(s: CurveStats) -> str:
    """What rule 4 read, in words: where each change falls against its line and whether every test seed falls."""
    up, drop = compare(s.held_out_window, s.held_out_start), compare(s.held_out_window, s.held_out_final)
    every = bool(np.all(s.held_out_window > s.held_out_final))
    return (f"against rule 4's line {RISE_AND_DROP}: the rise {_side(up)}, the drop {_side(drop)}; "
            f"{'every' if every else 'not every'} test seed falls")


def rise(s: CurveStats) -> tuple[bool | None, PairedComparison | Untested]:
    """Rule 4's first half: the held-out clear-peak window minus the same seeds' first W episodes: True above the
    line (:func:`_side`), False wholly below it, None when it straddles it or the test seeds are too few."""
    c = compare(s.held_out_window, s.held_out_start)
    side = _side(c)
    return (False if side == "below" else None if side == "straddles" or c.n < MIN_TEST_SEEDS else True), c


def rises_then_falls(s: CurveStats) -> tuple[bool | None, bool, PairedComparison | Untested]:
    """Rule 4: an early clear peak that rises above the start and falls to the end, each by a paired CI above 0.05
    and a sign-flip p < 0.05: ``(outcome, partly, drop)`` for :func:`word` (:func:`_rule4`).

    The peak is located on half the seeds and both changes are tested on the other half
    (:attr:`CurveStats.held_out_window`), so that the window is not chosen by the seeds it is tested on.
    The comparison returned is the drop; :func:`rise` gives the rise.
    """
    c = compare(s.held_out_window, s.held_out_final)
    up = compare(s.held_out_window, s.held_out_start)
    outcome, partly = _rule4(s.held_out_peak_episode < 0.5 * s.episodes, [_side(up), _side(c)],
                             bool(np.all(s.held_out_window > s.held_out_final)), min(c.n, up.n))
    return outcome, partly, c


def room_to_rise(stats: dict[str, CurveStats]) -> bool:
    """Rule 4's room: some learner of the study ends more than :data:`RISE_AND_DROP` above the seeds' episode 0 (the
    same random episode for every learner). Where none does, a rise of the line's size is not shown to be possible
    on that score, and rule 4 is :data:`NOT_TESTABLE` for every learner of the study."""
    start = float(np.mean([s.first.mean() for s in stats.values()]))
    return max(s.final_mean for s in stats.values()) - start > RISE_AND_DROP


def rule4_word(stats: dict[str, CurveStats], algorithm: str, words: Callable[..., str]) -> str:
    """Rule 4's word for one learner of a study: ``words(outcome, partly)`` (:func:`word`, or a section's
    :func:`analysis.text.verdict_words`), or :data:`NOT_TESTABLE` in place of a verdict where the study has no
    :func:`room_to_rise`."""
    # A section's words that judge at all (rule 1 met, no execution check) give word(True) for a holding outcome.
    if words(True, False) == word(True) and not room_to_rise(stats):
        return NOT_TESTABLE
    return words(*rises_then_falls(stats[algorithm])[:2])


def learns_slowly(q: CurveStats, quicr: CurveStats) -> bool | None:
    """Rule 5; None when QUICR's median is censored too (neither reaches the level: nothing to compare)."""
    mq, mquicr = censored_median(q.to_level), censored_median(quicr.to_level)
    if math.isinf(mquicr):
        return None
    return math.isinf(mq) or mq >= 3 * max(mquicr, 1.0)
