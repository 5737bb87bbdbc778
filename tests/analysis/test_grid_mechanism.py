"""Part 2.7's verdict rows on the seed's Sec. 4.2 mechanism, on hand-made per-seed values."""

from __future__ import annotations

import numpy as np
import pytest

from analysis import verdicts
from analysis.grid_mechanism import (
    POLICIES,
    Mechanism,
    aligned_and_sensitive_row,
    claim_rows,
    dl_more_sensitive_row,
    dl_not_aligned_row,
    little_influence_row,
    measure_mechanism,
    summary_table,
)
from analysis.gridworld import COUNTERFACTUAL, EPISODE_COUNTERFACTUAL
from quicr_traffic.gridworld import GridProblem
from quicr_traffic.learners import LearningConfig

SEEDS = 20
SPREAD = np.linspace(-1, 1, SEEDS)


def mechanism(**overrides: float) -> Mechanism:
    """Every (states, scheme, column) at a level plus a small spread over 20 seeds: the defaults are Fig. 3-like
    (global 0.05, QUICR aligned 0.9+ and sensitive 1.3, DL aligned 0.75 and sensitive 1.2); ``overrides`` keys are
    ``scheme_column`` (e.g. ``dl_sensitivity``), the same on every source of states."""
    base = {"global_alignment": 1.0, "global_sensitivity": 0.05, "local_alignment": 0.85, "local_sensitivity": 2.0,
            "quicr_alignment": 0.95, "quicr_sensitivity": 1.3, "quicr_episode_alignment": 1.0,
            "quicr_episode_sensitivity": 1.0, "dl_alignment": 0.75, "dl_sensitivity": 1.2}
    base.update(overrides)
    values = {}
    for states in ("random", *POLICIES):
        for scheme in ("global", "local", "quicr", "quicr_episode", "dl"):
            for column in ("alignment", "sensitivity"):
                level = base[f"{scheme}_{column}"]
                spread = 0.0 if level == 1.0 and column == "alignment" else 0.01
                values[(states, scheme, column)] = level + spread * SPREAD
            values[(states, scheme, "alignment_last_step")] = np.ones(SEEDS)
    return Mechanism(values, {s: np.full(SEEDS, 0.7) for s in ("random", *POLICIES)}, SEEDS, 10_000, 50)


def test_q_has_little_influence_when_the_global_rewards_sensitivity_lies_below_one() -> None:
    claim, text, word = little_influence_row(mechanism(), "random")
    assert word == "**consistent**" and "global reward's sensitivity 0.050 [" in text and "(below 1, p = " in text
    assert claim.startswith("Q: each agent has little influence on its reward (Sec. 4.2) — states of uniformly random")
    assert little_influence_row(mechanism(global_sensitivity=1.5), "q")[2] == "**not consistent**"
    # A sensitivity not told apart from 1: no verdict, the row says which words it leaves open.
    word, text = little_influence_row(mechanism(global_sensitivity=1.0), "q")[2], \
        little_influence_row(mechanism(global_sensitivity=1.0), "q")[1]
    assert word == "**no verdict**" and text.endswith("leaves consistent or not consistent open, so no verdict")


def test_quicr_aligned_and_sensitive_is_partly_consistent_when_one_property_holds() -> None:
    assert aligned_and_sensitive_row(mechanism(), "random", "quicr", COUNTERFACTUAL)[2] == "**consistent**"
    # The seed's definition is aligned by construction (1.000 on every seed); a sensitivity of 1.3 holds too.
    claim, text, word = aligned_and_sensitive_row(mechanism(quicr_episode_sensitivity=1.3), "quicr_episode",
                                                  "quicr_episode", EPISODE_COUNTERFACTUAL)
    assert word == "**consistent**" and text.startswith("alignment 1.000 [1.000, 1.000] (above 0.9")
    # Aligned, but its sensitivity below 1: partly; neither: not consistent.
    assert aligned_and_sensitive_row(mechanism(quicr_sensitivity=0.8), "random", "quicr",
                                     COUNTERFACTUAL)[2] == "**partly consistent**"
    assert aligned_and_sensitive_row(mechanism(quicr_sensitivity=0.8, quicr_alignment=0.8), "random", "quicr",
                                     COUNTERFACTUAL)[2] == "**not consistent**"
    # Aligned, and a sensitivity on its line (1.0 ± 0.01): consistent or partly open, no verdict.
    text, word = aligned_and_sensitive_row(mechanism(), "quicr_episode", "quicr_episode", EPISODE_COUNTERFACTUAL)[1:]
    assert word == "**no verdict**" and text.endswith(
        "sensitive (a CI on its line) leaves consistent or partly consistent open, so no verdict")


def test_dl_more_sensitive_reads_the_paired_difference_by_rule_2() -> None:
    # DL 1.2 against the variant's 1.3: below 0, not consistent; against the seed's definition's 1.0: above, consistent.
    claim, text, word = dl_more_sensitive_row(mechanism(), "dl", "quicr", COUNTERFACTUAL)
    assert word == "**not consistent**" and "DL − QUICR = -0.100 [" in text
    assert dl_more_sensitive_row(mechanism(), "dl", "quicr_episode", EPISODE_COUNTERFACTUAL)[2] == "**consistent**"
    # Equal sensitivities (the same per-seed values): not told apart, no verdict.
    assert dl_more_sensitive_row(mechanism(dl_sensitivity=1.3), "random", "quicr", COUNTERFACTUAL)[2] == "**no verdict**"


def test_dl_not_aligned_below_the_line_and_its_last_step_printed() -> None:
    claim, text, word = dl_not_aligned_row(mechanism(), "dl")
    assert word == "**consistent**" and "DL's alignment 0.750 [" in text and text.endswith("at the last step 1.000")
    assert dl_not_aligned_row(mechanism(dl_alignment=0.95), "random")[2] == "**not consistent**"


def test_rows_count_in_the_grid_settings_their_counterfactuals_name() -> None:
    rows = claim_rows(mechanism())
    assert len(rows) == 2 + 2 * 2 + 2 * 3 + 2
    found = [verdicts.Claim(heading="2.7 x", anchor="x", claim=c, verdict=w, evidence=e, sentence=c.split(" — ")[0],
                            number="2.7") for c, e, w in rows]
    state = verdicts.GRID_SETTINGS[3]
    settings = [verdicts.setting(c) for c in found]
    variant = [s for c, s in zip(found, settings) if "current step only" in c.claim]
    assert len(variant) == 5 and set(variant) == {state + verdicts.VARIANT_SETTING}
    assert set(settings) - set(variant) == {state + verdicts.WHOLE_EPISODE_SETTING}
    # Each sentence's cases count once: the DL-more-sensitive sentence of the seed's definition is consistent on
    # DL's and QUICR's states and on random ones (1.2 against 1.0 everywhere here).
    words = verdicts.sentence_words([c for c in found if verdicts.setting(c).endswith(verdicts.WHOLE_EPISODE_SETTING)])
    assert words[("2.7", "2.7 x", "DL's reward is even more sensitive to the agent's actions than QUICR's (Sec. 4.2)")] \
        == "consistent"


def test_measured_on_a_small_grid_deterministically_with_every_source_of_states() -> None:
    problem = GridProblem.build("edge", 9, 6, 9)
    config = LearningConfig(epsilon=0.15, alpha=0.5)
    a = measure_mechanism(problem, config, seed=3, seeds=2, episodes=30, samples=4)
    b = measure_mechanism(problem, config, seed=3, seeds=2, episodes=30, samples=4)
    assert a.values.keys() == b.values.keys()
    # NaN where a seed's few deviations at the last step never moved G (alignment there has no sample).
    assert all(np.array_equal(a.values[k], b.values[k], equal_nan=True) for k in a.values)
    table = summary_table(a)
    assert len(table) == 5 * 5 and set(table["states of"]) == {"random", *POLICIES}
    # Identities of the measurement: the global reward and the seed's definition are aligned on every seed.
    for states in ("random", *POLICIES):
        assert np.all(a.of(states, "global", "alignment") == 1.0)
        assert np.all(a.of(states, "quicr_episode", "alignment") == 1.0)
    assert a.performance["random"].shape == (2,) and np.all(a.performance["random"] > 0)


def test_the_sensitivity_figure_has_a_bar_per_scheme_and_source_on_a_log_scale() -> None:
    from analysis.grid_mechanism import SCHEME_TICKS, sensitivity_figure

    fig = sensitivity_figure(mechanism())
    ax = fig.axes[0]
    assert ax.get_yscale() == "log" and len(ax.patches) == len(SCHEME_TICKS) * (1 + len(POLICIES))
    assert [t.get_text() for t in ax.get_xticklabels()] == list(SCHEME_TICKS.values())
    # Global's bars stand at its 0.05 level; the dashed line at 1 marks own and others' deviations weighing the same.
    assert ax.patches[0].get_height() == pytest.approx(0.05, abs=1e-3)
    assert any(line.get_ydata()[0] == 1.0 for line in ax.get_lines())


def test_a_verdict_rests_on_the_p_of_the_tests_that_support_it_or_deny_it() -> None:
    # The fifteenth referee's M2: aligned (p at the floor) but a sensitivity below 1 is partly consistent, and rests
    # on the alignment's p, not on the failed sensitivity test's.
    def as_claim(row: tuple[str, str, str]) -> verdicts.Claim:
        return verdicts.Claim(heading="2.7 x", anchor="x", claim=row[0], verdict=row[2], evidence=row[1],
                              sentence=row[0].split(" — ")[0], number="2.7")

    m = mechanism(quicr_episode_sensitivity=0.97)
    partly = as_claim(aligned_and_sensitive_row(m, "quicr_episode", "quicr_episode", EPISODE_COUNTERFACTUAL))
    assert partly.word == "partly consistent" and "by rule 2: contradicted, not shown above it" in partly.evidence
    alignment_p = float(partly.evidence.split("(above 0.9, p = ")[1].split(",")[0])
    assert partly.rests_on == alignment_p
    # A DL less sensitive than QUICR is not consistent, resting on the test against the sentence.
    denied = as_claim(dl_more_sensitive_row(mechanism(), "dl", "quicr", COUNTERFACTUAL))
    assert denied.word == "not consistent" and denied.rests_on is not None and denied.rests_on < 0.05
    # Neither property: not consistent, resting on the smaller p of the two tests against the sentence.
    neither = as_claim(aligned_and_sensitive_row(mechanism(quicr_sensitivity=0.8, quicr_alignment=0.8), "random",
                                                 "quicr", COUNTERFACTUAL))
    assert neither.word == "not consistent" and neither.rests_on == min(neither.against_p_values)
    assert len(neither.against_p_values) == 2
