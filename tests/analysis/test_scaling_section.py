"""Section 4 on two road sets: the unweighted study, its variant rows and the computed dependence sentence."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from analysis import robustness, verdicts
from analysis.sections.scaling import UNWEIGHTED, unweighted_intro
from analysis.seed_figures import as_variant, claims_table, road_set_dependence
from analysis.studies import all_specs, unweighted
from analysis.text import Report

TEN = ("QUICR up to ten times better than standard Q-learning (the seed's introduction) — against Q", "ratio", "6")
BELOW = ("Q scales badly — read as: below its own start", "drop", "14")
GAIN = ("Q scales badly — read as: its gain falls", "gain", "12")


@pytest.mark.parametrize("quick", [False, True])
def test_the_unweighted_study_is_the_weighted_one_with_every_weight_one(quick: bool) -> None:
    specs = all_specs(quick)
    weighted, plain = specs["abstract_scaling"], specs["abstract_scaling_unweighted"]
    # Nothing but the weights (and the name) differs: sizes, seeds, episodes, learners, run seed, capacities.
    assert replace(plain, name=weighted.name, roads=weighted.roads) == weighted
    assert plain.roads.capacity == weighted.roads.capacity and set(plain.roads.weight) == {1.0}
    assert set(weighted.roads.weight) != {1.0}
    # ... and it is the robustness grid's `unweighted` road set at every size.
    for n in plain.drivers.count:
        cap, wts = plain.roads.road_set(n).arrays()
        grid_cap, grid_wts = robustness.problem_for(n, "unweighted", 8).roads.arrays()
        assert np.allclose(cap, grid_cap) and np.allclose(wts, grid_wts)


def test_unweighted_drops_only_the_weights() -> None:
    s = all_specs(False)["abstract_50"]
    u = unweighted(s)
    assert u.name == "traffic-50-unweighted" and u.roads.weight == (1.0,) * 9 and u.learning == s.learning


def test_the_intro_names_the_budget_and_the_weights_it_ran() -> None:
    text = unweighted_intro(all_specs(False)["abstract_scaling_unweighted"])
    assert "(40, 100, 200, 300, 400, 500 drivers), 30 seeds × 2000 episodes" in text
    assert "every w_j = 1." in text and UNWEIGHTED in text


def test_variant_rows_are_one_sentence_with_the_original_rows_in_the_verdict_table(tmp_path) -> None:
    weighted = [(*TEN, "**not consistent**"), (*BELOW, "**not consistent**"), (*GAIN, "**consistent**")]
    plain = as_variant([(*TEN, "**consistent**"), (*BELOW, "**not consistent**"), (*GAIN, "**consistent**")],
                       UNWEIGHTED)
    assert plain[0][0] == TEN[0] + " — " + UNWEIGHTED and plain[0][1:] == (*TEN[1:], "**consistent**")
    report = Report(out=tmp_path, quick=True)
    report.add("## 4. Seed Fig. 9", "")
    claims_table(report, weighted)
    claims_table(report, plain)
    found = verdicts.claims(report.text())
    assert len(found) == 6 and {c.number for c in found} == {"4"}
    words = verdicts.sentence_words(found)
    # The ten-times sentence's two rows disagree: mixed; "Q scales badly" agrees over both readings and road sets.
    assert words[("4", "4. Seed Fig. 9", TEN[0].split(" — ")[0])] == verdicts.MIXED
    assert words[("4", "4. Seed Fig. 9", "Q scales badly")] == "mixed"  # consistent and not consistent readings
    # The unweighted road set is a setting of its own, as the grid world's eq. 11 read literally is.
    assert [verdicts.setting(c) for c in found] == [verdicts.ABSTRACT_SETTING] * 3 + [verdicts.UNWEIGHTED_SETTING] * 3
    assert verdicts.UNWEIGHTED_SETTING == "abstract road model, eq. 13 as printed (this project's road set with every weight 1)"


def test_each_rule_6_row_leads_the_dependence_sentence_with_a_sentence_of_its_own() -> None:
    fold = ("QUICR up to a ten fold increase in performance over existing methods (the seed's abstract) — against "
            "Q, local Q and DL", "ratio", "6")
    weighted = [(*TEN, "**not consistent**"), (*fold, "**consistent**"), (*BELOW, "**not consistent**")]
    plain = [(*TEN, "**not consistent**"), (*fold, "**no verdict**"), (*BELOW, "**not consistent**")]
    text = road_set_dependence(weighted, plain)
    assert text.startswith("**Do the ten-fold verdicts depend on the road set?** Rule 6 on \"QUICR up to ten times "
                           "better than standard Q-learning\" (against Q) gives **not consistent** on the weighted road set and "
                           "**not consistent** on the unweighted road set: it does not depend on the road set. Rule 6 "
                           "on \"QUICR up to a ten fold increase in performance over existing methods\" (against "
                           "Q, local Q and DL) gives "
                           "**consistent** on the weighted road set and **no verdict** on the unweighted road set: "
                           "with no verdict on at least one of them")
    assert text.endswith("Of the other 1 Fig. 9 rows, 1 gives the same verdict on both.")


def test_the_dependence_sentence_says_same_differ_or_undecided() -> None:
    weighted = [(*TEN, "**not consistent**"), (*BELOW, "**not consistent**"), (*GAIN, "**consistent**")]
    differ = road_set_dependence(weighted, [(*TEN, "**consistent**"), (*BELOW, "**not consistent**"),
                                            (*GAIN, "**no verdict**")])
    assert differ.startswith("**Does the ten-times verdict depend on the road set?** Rule 6 on \"QUICR up to ten "
                             "times better than standard Q-learning\" (against Q) gives **not consistent** on the weighted road "
                             "set and **consistent** on the unweighted road set: it **depends on the road set**.")
    assert differ.endswith("Of the other 2 Fig. 9 rows, 1 gives the same verdict on both; 1 has no verdict on one of "
                           "them: \"Q scales badly — read as: its gain falls\" (consistent → no verdict).")
    same = road_set_dependence(weighted[:1], weighted[:1])
    assert same.endswith("it does not depend on the road set.") and "Of the other" not in same
    undecided = road_set_dependence(weighted[:1], [(*TEN, "**no verdict**")])
    assert undecided.endswith("with no verdict on at least one of them, these runs do not decide whether it depends "
                               "on the road set.")
    other = road_set_dependence(weighted, [weighted[0], weighted[1], (*GAIN, "**not consistent**")])
    assert "1 differs: \"Q scales badly — read as: its gain falls\" (consistent → not consistent)" in other
    with pytest.raises(ValueError):
        road_set_dependence(weighted, weighted[:2])
