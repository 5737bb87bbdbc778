"""The freeway study's tables, on hand-made episodes (SUMO itself runs in the report pipeline's test)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis import curves
from analysis import freeway_study as fs


def episodes(finals: dict[str, list[float]], episodes: int = 20, allocation=(20, 16, 14),
             start: float | None = None) -> pd.DataFrame:
    """Training rows of 50 drivers whose SUMO score is ``finals[algorithm][seed]`` in every episode (with ``start``,
    from the first quarter on: that quarter scores ``start``, a learner that learns and has settled by half)."""
    rows = []
    for algorithm, values in finals.items():
        for seed, value in enumerate(values):
            for e in range(episodes):
                score = start + 0.001 * seed if start is not None and e < episodes // 4 else value
                rows.append({"model": "sumo", "algorithm": algorithm, "drivers": 50, "seed": seed, "episode": e,
                             "performance": 0.9, "measured_utility": score * 900.0, "measured_optimum": 900.0,
                             "throughput": score * 900.0 * 3.6, "mean_speed": 10.0,
                             "k_0": allocation[0], "k_1": allocation[1], "k_2": allocation[2]})
    return pd.DataFrame(rows)


def test_final_allocations_round_the_last_tenth_to_whole_drivers_that_sum_to_the_count():
    frame = episodes({"q": [0.9]}, episodes=20)
    # The last 10 % (episodes 18 and 19): 20/16/14 and 21/16/13, mean 20.5/16/13.5.
    last = frame["episode"] == 19
    frame.loc[last, ["k_0", "k_1", "k_2"]] = [21, 16, 13]
    frame.loc[frame["episode"] < 18, ["k_0", "k_1", "k_2"]] = [0, 25, 25]  # earlier episodes do not count
    got = fs.final_allocations(frame).loc[("q", 0)].tolist()
    assert sum(got) == 50
    assert got == [21, 16, 13]  # equal remainders (0.5, 0, 0.5): the first lane gets the spare driver


def test_per_seed_scores_divide_by_the_normaliser_and_read_each_runs_placed_allocation():
    frame = episodes({"q": [0.8, 0.9], "quicr": [0.95, 0.97]})
    scores = fs.per_seed_scores(frame, {(20, 16, 14): 891.0}, best=900.0)
    assert scores.loc[("q", 1), "sumo"] == pytest.approx(0.9)
    assert scores.loc[("quicr", 0), "placed"] == pytest.approx(0.99)
    assert scores.loc[("q", 0), "throughput"] == pytest.approx(0.8 * 900 * 3.6)
    assert scores.loc[("q", 0), "allocation"] == "20/16/14"


def test_claims_follow_the_rules_and_rule_1_withholds_every_verdict():
    rng = np.random.default_rng(1)
    finals = {"q": list(0.80 + 0.01 * rng.standard_normal(10)), "local": list(0.70 + 0.01 * rng.standard_normal(10)),
              "dl": list(0.93 + 0.01 * rng.standard_normal(10)), "quicr": list(0.93 + 0.01 * rng.standard_normal(10))}
    # Every learner starts at 0.6 and scores its final from the first quarter on: QUICR has learned.
    frame = episodes(finals, episodes=40, start=0.6)
    scores = fs.per_seed_scores(frame, {(20, 16, 14): 900.0}, best=900.0)
    rows = pd.DataFrame(fs.claim_rows(frame, scores, lambda learners: True, "measured")).set_index("seed's claim")
    claims = rows["verdict"]
    # Every rule-2 claim on both scores (the placed allocation here is the run's own, scored 1.0 for every learner).
    for score in (fs.PRIMARY, fs.PLACED):
        assert claims[fs.claim_name("QUICR ends above DL", score)] == "**not consistent**"  # the same level
    assert claims[fs.claim_name("QUICR ends above Q (global reward)", fs.PRIMARY)] == "**consistent**"
    assert claims[fs.claim_name("QUICR ends above Local Q", fs.PRIMARY)] == "**consistent**"
    assert claims[fs.claim_name("QUICR ends above Local Q", fs.PLACED)] == "**not consistent**"
    assert rows.loc[fs.claim_name("QUICR ends above Q (global reward)", fs.PRIMARY), "effect"].endswith("(learned)")
    # Every learner jumps from its start to its final: no early peak that falls after it.
    assert claims[fs.TRAGEDY] == "**not consistent**"
    withheld = fs.claim_rows(frame, scores, lambda learners: False, "measured")
    assert {row["verdict"] for row in withheld} == {"**no verdict**"}
    # Rule 1 per claim: with Local Q's runs short, only the claims naming it are withheld.
    partial = pd.DataFrame(fs.claim_rows(frame, scores, lambda learners: "local" not in learners, "measured"))
    partial = partial.set_index("seed's claim")["verdict"]
    assert partial[fs.claim_name("QUICR ends above Local Q", fs.PRIMARY)] == partial[fs.TRAGEDY] == "**no verdict**"
    assert partial[fs.claim_name("QUICR ends above Q (global reward)", fs.PRIMARY)] == "**consistent**"
    # A QUICR that never leaves its start (flat curves): its learned test cannot decide, so a lead over a rival is
    # no verdict, the row marked degenerate (not consistent only where the data contradict the sentence).
    flat = episodes(finals, episodes=40)
    flat_scores = fs.per_seed_scores(flat, {(20, 16, 14): 900.0}, best=900.0)
    still = pd.DataFrame(fs.claim_rows(flat, flat_scores, lambda learners: True, "measured")).set_index("seed's claim")
    row = still.loc[fs.claim_name("QUICR ends above Local Q", fs.PRIMARY)]
    assert row["verdict"] == "**no verdict**" and row["effect"].endswith("(cannot decide)")
    assert row["effect"].startswith("**degenerate**: the learned test of QUICR cannot decide")
    assert row["rule 2 alone"] and row["QUICR learned"] is None


def test_a_local_q_that_starts_at_its_peak_and_only_falls_does_not_rise_then_fall():
    # The freeway's case: the random start is near the top, and Local Q only falls.
    rows = []
    for seed in range(10):
        for e in range(200):
            value = 0.82 - 0.3 * min(1.0, e / 100) + 0.002 * np.sin(seed + e)
            rows.append({"model": "sumo", "algorithm": "local", "drivers": 50, "seed": seed, "episode": e,
                         "performance": 0.7, "measured_utility": value * 900.0, "measured_optimum": 900.0,
                         "throughput": value * 900.0 * 3.6, "mean_speed": 10.0, "k_0": 0, "k_1": 25, "k_2": 25})
    frame = pd.DataFrame(rows)
    scores = fs.per_seed_scores(frame, {(0, 25, 25): 470.0}, best=900.0)
    claims = pd.DataFrame(fs.claim_rows(frame, scores, lambda learners: True, "model")).set_index("seed's claim")
    # Rule 4 on the sentence whole: no learner ends more than 0.05 above episode 0's 0.82 (the one learner ends at
    # 0.52), so a rise of rule 4's size is not shown to be possible: not testable here, whatever its fall.
    effect = claims.loc[fs.TRAGEDY, "effect"]
    assert claims.loc[fs.TRAGEDY, "verdict"] == "not testable here"
    assert effect.endswith("; no room to rise: the best final, local's 0.520, is -0.300 from episode 0's 0.820, not "
                           "more than rule 4's 0.05")
    # The first 10 episodes (5 %) of 0.82 - 0.003 e average 0.8065, the last 20 sit at 0.52: a fall of 0.2865 (with
    # the seeds' sine noise of amplitude 0.002, +0.287 at 3 decimals), printed beside rule 4 without a p.
    assert "beside rule 4, its fall from its start: first 5 % 0.807, final 0.520, first 5 % − final +0.287 [" in effect
    assert effect.count("p = ") == 2  # rule 4's two tests only
    # The clear peak is the first window clear of the first 5 episodes (episodes 5-9, mean 0.82 - 0.003 * 7), not
    # the partial window of episode 0: so the printed peak is the one rule 4 counts.
    assert effect.startswith("clear peak 0.799 at episode 9 (windows ending at episode 9 or later)")


def test_the_lead_over_local_q_is_printed_with_local_qs_own_fall_and_its_share():
    # Local Q scores 0.8 for its first 100 of 200 episodes and 0.5 after; QUICR 0.6 for 50, then 0.9, on every seed.
    rows = []
    for algorithm in ("local", "quicr"):
        for seed in range(10):
            for e in range(200):
                value = (0.6 if e < 50 else 0.9) if algorithm == "quicr" else (0.8 if e < 100 else 0.5)
                rows.append({"model": "sumo", "algorithm": algorithm, "drivers": 50, "seed": seed, "episode": e,
                             "performance": 0.7, "measured_utility": value * 900.0, "measured_optimum": 900.0,
                             "throughput": value * 900.0 * 3.6, "mean_speed": 10.0, "k_0": 20, "k_1": 16, "k_2": 14})
    frame = pd.DataFrame(rows)
    scores = fs.per_seed_scores(frame, {(20, 16, 14): 900.0}, best=900.0)
    claims = pd.DataFrame(fs.claim_rows(frame, scores, lambda learners: True, "measured")).set_index("seed's claim")
    row = claims.loc[fs.claim_name("QUICR ends above Local Q", fs.PRIMARY)]
    # The verdict is rule 2's on the finals, unchanged: 0.9 − 0.5 = +0.400 on every seed (p = 2/2^10).
    assert row["verdict"] == "**consistent**"
    # Its first 10 episodes (5 %) at 0.8, its last 20 (10 %) at 0.5: a fall of 0.300, 75 % of the 0.400 lead.
    assert row["effect"].startswith("+0.400 [+0.400, +0.400], p = 0.002, n = 10; Local Q's own fall, its first 5 % of "
                                    "episodes − its final: +0.300 [+0.300, +0.300], n = 10 (75% of the lead); QUICR "
                                    "learned? ")
    # The fall prints no p: the verdict table counts every p of a row as a test of its claim (the lead's and the
    # learned test's one).
    assert row["effect"].count("p = ") == 2
    # A Local Q that rises instead (0.7, then 1.0) gives its negative change, and no share of a lead it does not trail.
    rising = frame.assign(measured_utility=np.where(frame["algorithm"] == "local", 1350.0 - frame["measured_utility"],
                                                    frame["measured_utility"]))
    lead = curves.compare(np.full(10, 0.9), np.full(10, 1.0))
    assert fs.local_fall(fs.sumo_curves(rising), lead) == ("Local Q's own fall, its first 5 % of episodes − its final: "
                                                           "-0.300 [-0.300, -0.300], n = 10")


def test_the_answer_is_computed_from_the_verdicts_under_measured_rewards():
    def claims(q: str, dl: str, local: str) -> pd.DataFrame:
        return pd.DataFrame([
            {"rewards": "measured", "seed's claim": fs.claim_name("QUICR ends above Q (global reward)", fs.PRIMARY),
             "verdict": q},
            {"rewards": "measured", "seed's claim": fs.claim_name("QUICR ends above DL", fs.PRIMARY), "verdict": dl},
            {"rewards": "measured", "seed's claim": fs.claim_name("QUICR ends above Local Q", fs.PRIMARY),
             "verdict": local},
            # The answer reads the primary score only: a placed-afresh verdict does not change it.
            {"rewards": "measured", "seed's claim": fs.claim_name("QUICR ends above DL", fs.PLACED),
             "verdict": "**consistent**"},
            {"rewards": "model", "seed's claim": fs.claim_name("QUICR ends above Q (global reward)", fs.PRIMARY),
             "verdict": "**consistent**"},
        ])

    yes, no, none = "**consistent**", "**not consistent**", "**no verdict**"
    assert fs.answer(claims(yes, yes, yes)).startswith("**Yes.**")
    assert fs.answer(claims(no, no, no)).startswith("**No.**")
    partly = fs.answer(claims(yes, no, yes))
    assert partly.startswith("**In part.**") and "not above DL" in partly and "above Q, Local Q" in partly
    assert "how much of the lead over Local Q is Local Q's own fall" in partly
    assert "own fall" not in fs.answer(claims(yes, yes, no))  # no lead over Local Q to qualify
    assert fs.answer(claims(none, none, none)).startswith("**No verdict** (rule 1)")
    undecided = fs.answer(claims(yes, yes, none))
    assert undecided.startswith("**Yes, where judged.**") and "against Local Q the runs that finished are too few" in undecided
    assert fs.answer(claims(no, no, none)).startswith("**No, where judged.**")
    assert "QUICR does not end significantly above Q, DL; against Local Q" in fs.answer(claims(no, no, none))


def test_source_rows_pair_each_learner_taught_by_sumo_with_itself_taught_by_the_model():
    measured = fs.per_seed_scores(episodes({"quicr": [0.90, 0.92, 0.94]}), {(20, 16, 14): 900.0}, 900.0)
    model = fs.per_seed_scores(episodes({"quicr": [0.80, 0.83, 0.86]}), {(20, 16, 14): 900.0}, 900.0)
    (row,) = fs.source_rows({"model": model, "measured": measured})
    assert row["learner"] == "quicr" and row["n"] == 3
    assert row["difference"] == pytest.approx(np.mean([0.10, 0.09, 0.08]))


def test_insert_puts_the_section_after_the_ring_and_replaces_it_the_second_time(tmp_path):
    from analysis.make_report import assemble, split_sections

    report = tmp_path / "REPORT.md"
    report.write_text(assemble("", {"ring": "### 6.5 ring\n", "tragedy": "## 7. seven\n"}))
    fs.insert(report, f"{fs.START}\n### 6.6 first\n{fs.END}\n")
    fs.insert(report, f"{fs.START}\n### 6.6 second\n{fs.END}\n")
    text = report.read_text()
    assert "6.6 first" not in text
    assert text.index("### 6.5 ring") < text.index("### 6.6 second") < text.index("## 7. seven")
    assert "generated by `python -m analysis.freeway_study`" in split_sections(text)["freeway"]


def test_a_study_stopped_before_quicr_ran_gives_no_paired_rows_instead_of_failing():
    scores = fs.per_seed_scores(episodes({"q": [0.8, 0.9], "local": [0.7, 0.75]}), {(20, 16, 14): 900.0}, 900.0)
    assert fs.paired_rows(scores, "model") == []


def test_the_500_driver_refusal_is_the_scenario_checks_own_line_with_a_relative_path():
    refusal = fs.larger_refusal(500)
    assert refusal is not None and "measured for 50 drivers" in refusal
    assert "networks/freeway3_n50_neighbours.csv" in refusal and str(fs.ROOT) not in refusal
    assert fs.larger_refusal(50) is None


def test_the_primary_note_gives_both_scores_of_quicr_against_dl_and_why_rule_5_is_silent():
    # Every episode at its final level, so the first 5 % equals the final; DL scores 0.85 in the episodes and QUICR
    # 0.83, and both runs' allocation 20/16/14 places at 891/900 = 0.99, so the placed-afresh difference is 0.
    frame = episodes({"q": [0.82] * 10, "quicr": [0.83] * 10, "dl": [0.85] * 10}, episodes=40)
    finals = {"model": fs.per_seed_scores(frame, {(20, 16, 14): 891.0}, best=900.0)}
    stats = {"model": {a: curves.curve_stats(fs.sumo_curves(frame), a) for a in ("q", "quicr", "dl")}}
    claims = pd.DataFrame(fs.claim_rows(frame, finals["model"], lambda learners: True, "model"))
    note = fs.primary_note(stats, finals, claims)
    assert "taught by the model, -0.020 in the episodes and +0.000 placed afresh" in note
    assert "taught by the model: quicr 0.830 → 0.830, q 0.820 → 0.820, dl 0.850 → 0.850" in note
    # No seed reaches 0.9, so rule 5 gives no verdict, and the note says why.
    assert claims.set_index("seed's claim").loc[fs.SLOW, "verdict"] == "**no verdict**"
    assert "QUICR's median seed does not reach 90 %" in note


def test_the_answer_says_first_that_quicr_has_not_learned_and_what_rule_2_alone_gives():
    no = "**not consistent**"
    claims = pd.DataFrame([
        {"rewards": "measured", "seed's claim": fs.claim_name(claim, fs.PRIMARY), "verdict": no,
         "rule 2 alone": alone, "QUICR learned": False}
        for claim, alone in (("QUICR ends above Q (global reward)", False), ("QUICR ends above DL", False),
                             ("QUICR ends above Local Q", True))])
    said = fs.answer(claims)
    assert said.startswith("**No.**") and "QUICR has not learned" in said
    # A learned test that cannot decide: the rows are degenerate, and the answer says the test bed cannot separate.
    open_ = claims.assign(**{"QUICR learned": None, "verdict": "**no verdict**", "effect": "**degenerate**: x",
                             "episode 0": 0.816, "QUICR final": 0.821})
    open_.loc[0, "verdict"] = no
    open_.loc[0, "effect"] = "**against the sentence**: x; -0.006 [-0.012, -0.002], p = 0.037, n = 10"
    undecided = fs.answer(open_)
    # The not consistent row's p is said, and that it is borderline, as the verdict table marks it.
    assert "not consistent against Q, which ends significantly above it (each verdict rests on its comparison: " \
           "against Q on p = 0.037, borderline (0.01 ≤ p < 0.05);" in undecided
    assert undecided.startswith("**Not decided: the test bed cannot separate the aligned learners.**")
    assert "already scores 0.816, and QUICR ends at 0.821;" in undecided and "not consistent against Q, which ends" in undecided
    assert "by rule 2 alone it ends above Local Q, and the claims table sets Local Q's own fall" in said
