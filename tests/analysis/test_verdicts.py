"""The verdict table up front: gathered from every claim table of the assembled report."""

from __future__ import annotations

from analysis import curves, verdicts
from analysis.make_report import assemble
from analysis.markers import split_sections

REPORT = """## 1. Seed Fig. 8: abstract model, 50 drivers

| algorithm | final |
|---|---|
| quicr | 0.936 |

| seed's claim | measured here | rule | verdict |
|---|---|---|---|
| QUICR ends highest | QUICR − q: +0.088 (95 % CI [+0.079, +0.097], sign-flip p = 1e-05, n = 30) | 2 | **consistent** |
| DL ends below QUICR | QUICR − DL: +0.010 (95 % CI [+0.001, +0.019], sign-flip p = 0.037, n = 10) | 2 | **consistent** |

### 4.6 SUMO that teaches: the freeway test bed

| rewards | seed's claim | verdict | effect |
|---|---|---|---|
| measured | QUICR ends above Q | **not consistent** | −0.006 (95 % CI [−0.011, −0.001], sign-flip p = 0.037, n = 10) |
| model | QUICR ends above Q | **no verdict** | +0.001 (p = 0.02) |
"""


def test_every_claim_row_is_gathered_with_its_heading_anchor_and_evidence() -> None:
    found = verdicts.claims(REPORT)
    assert [c.claim for c in found] == ["QUICR ends highest", "DL ends below QUICR", "QUICR ends above Q (rewards: measured)",
                                        "QUICR ends above Q (rewards: model)"]
    assert [c.verdict for c in found] == ["**consistent**", "**consistent**", "**not consistent**", "**no verdict**"]
    assert found[0].anchor == "1-seed-fig-8-abstract-model-50-drivers"
    assert found[2].anchor == "46-sumo-that-teaches-the-freeway-test-bed"
    assert found[0].evidence.startswith("QUICR − q: +0.088") and found[2].evidence.startswith("−0.006")
    # Borderline: a verdict resting on 0.01 <= p < 0.05; the resampling floor, "no verdict" and a "not consistent"
    # whose evidence marks no test as against the sentence (it rests on a failed test, no p) are not.
    assert [c.borderline for c in found] == [False, True, False, False]
    assert [c.rests_on for c in found] == [1e-05, 0.037, None, None]


def test_the_table_links_each_claim_and_counts_the_borderline_ones() -> None:
    text = verdicts.rows_appendix(REPORT)
    assert text.startswith(f"## {verdicts.ROWS_HEADING}")
    assert "| QUICR ends highest | **consistent** | QUICR − q: +0.088" in text
    assert "[1. Seed Fig. 8: abstract model, 50 drivers](#1-seed-fig-8-abstract-model-50-drivers)" in text
    assert "| DL ends below QUICR | **consistent** † ‡ |" in text
    assert "Borderline (†): 1 of 4." in text and "2 **consistent**" not in text
    assert "4 of the 4 rows have a verdict word of the rules: 2 consistent, 1 not consistent, 1 no verdict." in text
    # Holm over every printed p (1e-05, 0.037, 0.037, 0.02): 1e-05 <= 0.05/4 is rejected, then 0.02 > 0.05/3
    # stops it; so the verdict on 1e-05 is kept and the one on 0.037 is not.
    assert "Holm's step-down correction** over every distinct test the table prints (4 tests" in text
    assert "rejects those up to p = 1e-05) keeps 1 of those verdicts; the 1 it does not keep are marked ‡" in text
    assert "| DL ends below QUICR | **consistent** † ‡ |" in text
    assert "the *p floor*, is defined in [Definitions and verdict rules]" in text
    assert "1e-05 above 16 seeds (a resampling floor, not a measured probability), 2/2ⁿ up to 16 (0.002" in text


def test_assembly_puts_the_table_after_the_scope_and_rebuilds_it_from_the_sections() -> None:
    fresh = {"scope": "# Title\n\n## Scope\n", "fig8": REPORT.split("### 4.6")[0]}
    report = assemble("", fresh)
    sections = split_sections(report)
    assert list(sections) == ["scope", "verdicts", "fig8", "claim_rows"]
    assert "QUICR ends highest (1)" in sections["verdicts"] and "QUICR ends above Q" not in sections["verdicts"]
    assert "| QUICR ends highest | **consistent** |" in sections["claim_rows"]
    # A stale table in the existing report is not kept: it is rebuilt from the sections as they now stand, and the
    # gathered rows are not gathered again as a claim table of their own.
    again = assemble(report.replace("**consistent** |\n| DL", "**not consistent** |\n| DL"), {})
    assert "| QUICR ends highest | **not consistent** |" in split_sections(again)["claim_rows"]
    assert split_sections(assemble(again, {}))["claim_rows"].count("| QUICR ends highest |") == 1


def test_a_claim_named_in_its_header_reads_with_its_case() -> None:
    table = ("### 6.6 Rules\n\n| drivers | seed's claim: QUICR's advantage holds under the rule | QUICR − DL | verdict |\n"
             "|---|---|---|---|\n| 50 | Sarsa(0) | +0.090 (p = 0.002) | holds |\n")
    (claim,) = verdicts.claims(table)
    assert claim.claim == "QUICR's advantage holds under the rule: Sarsa(0) (drivers: 50)"
    assert claim.evidence == "QUICR − DL: +0.090 (p = 0.002)" and claim.verdict == "holds"


def test_holm_keeps_the_smallest_p_values_while_each_is_below_its_step_threshold() -> None:
    # K = 4: thresholds 0.0125, 0.0167, 0.025, 0.05 for the sorted p 0.001, 0.012, 0.03, 0.04.
    assert verdicts.holm([0.03, 0.001, 0.04, 0.012]) == [False, True, False, True]
    # 0.012 <= 0.0167 and 0.02 <= 0.025 pass; so does 0.04 <= 0.05 once every smaller one passed.
    assert verdicts.holm([0.04, 0.001, 0.02, 0.012]) == [True, True, True, True]
    # The first failure stops the procedure: 0.014 > 0.0125 keeps nothing, however small the rest are later.
    assert verdicts.holm([0.014, 0.015, 0.016, 0.017]) == [False, False, False, False]
    assert verdicts.holm([]) == []


def test_a_repeated_row_is_gathered_once_and_other_words_are_tallied_apart() -> None:
    table = ("### 3. Fig. 10\n\n| seed's claim | DL − QUICR | verdict (rule 3) |\n|---|---|---|\n"
             f"| DL nearly identical, start road | +0.012 (p = 1e-05) | {verdicts.REPEATED} (**consistent**) |\n"
             "| DL nearly identical, road 0 | -0.040 (p = 1e-05) | **not consistent** |\n\n"
             "### 6.6 Rules\n\n| seed's claim | QUICR − DL | verdict |\n|---|---|---|\n"
             "| holds under Sarsa | +0.090 (p = 0.002) | holds |\n"
             "| holds under MC | +0.010 (p = 0.02) | holds |\n")
    found = verdicts.claims(table)
    assert [c.claim for c in found] == ["DL nearly identical, road 0", "holds under Sarsa", "holds under MC"]
    text = verdicts.rows_appendix(table)
    assert "1 of the 3 rows have a verdict word of the rules: 1 not consistent. The other 2 use the other words" in text
    # Holm over every printed p (1e-05, 1e-05, 0.002, 0.02): all four rejected (0.002 <= 0.025, 0.02 <= 0.05),
    # so both "holds" are kept; the † marks the 0.02.
    rows = [line for line in text.splitlines() if line.startswith("| holds")]
    assert rows[1].startswith("| holds under MC | holds † |") and not any("‡" in row for row in rows)
    assert "Not kept by Holm's correction (‡): 0 of 2." in text


def test_the_tally_per_seed_sentence_counts_variants_once_and_the_projects_readings_apart() -> None:
    v = verdicts.VARIANT
    table = ("### 5. Fig. 10\n\n| seed's claim | effect | verdict |\n|---|---|---|\n"
             f"| DL nearly identical {v} road 0 | -0.040 (p = 1e-05) | **not consistent** |\n"
             f"| DL nearly identical {v} road 4 | -0.017 (p = 1e-05) | **partly consistent** |\n"
             "| Q learns slowly | Q > 2000 | **consistent** |\n\n"
             "### 9. Rules\n\n| seed's claim | effect | verdict |\n|---|---|---|\n"
             f"| {verdicts.PROJECT_READING} of Sec. 3.4) the lead shrinks | +0.01 (p = 0.2) | **consistent** |\n")
    found = verdicts.claims(table)
    assert [c.sentence for c in found[:2]] == ["DL nearly identical", "DL nearly identical"]
    text = verdicts.sentence_tally(found)
    assert text.startswith("Counted per seed sentence")
    assert "2 sentences, 1 consistent, 1 mixed (the verdict depends on the variant: DL nearly identical (section 5))" in text
    assert text.endswith("The 1 rows set apart (below) are not counted.")
    # A sensitivity reading (another reading of the definition, beside the row that gives the verdict) is set
    # apart too: with road 4 read so, the sentence is road 0's alone.
    marked = table.replace("| -0.017 (p = 1e-05) |", f"| {verdicts.SENSITIVITY} -0.017 (p = 1e-05) |")
    found = verdicts.claims(marked)
    assert verdicts.set_apart(found[1]) == "sensitivity" and verdicts.set_apart(found[0]) is None
    assert "2 sentences, 1 consistent, 1 not consistent." in verdicts.sentence_tally(found)


def test_rows_are_counted_by_the_setting_they_test() -> None:
    # Section 2 by the state, discount or pay its claim names (a discounted square-alone row is not the undiscounted
    # seed's state), and by QUICR's counterfactual: a row naming the current-step variant counts in the variant's
    # setting, one that names none (it reads no QUICR) in the seed's definition's; 6.1-6.4 the highway, 6.5/6.6 the
    # project's test beds, the rest the abstract model; a setting with no row is left out.
    def claim(number: str, text: str, verdict: str) -> verdicts.Claim:
        return verdicts.Claim(heading=f"{number} x", anchor="x", claim=text, verdict=verdict, evidence="",
                              sentence=text, number=number)

    found = [
        claim("2.2", "QUICR ends highest — state: the square alone (the seed's)", "**not consistent**"),
        claim("2.2", "QUICR ends highest — state: the square alone (the seed's)", "**consistent**"),
        claim("2.3", "QUICR ends highest — state: the square alone (the seed's), discount γ = 0.9; QUICR's "
              "counterfactual: the agent removed at the current step only", "**consistent**"),
        claim("2.3", "QUICR ends highest — token pay: eq. 11 read literally; state: step and square", "**consistent**"),
        claim("2.5", "QUICR holds up — state: step and square", "**no verdict**"),
        claim("3", "QUICR ends highest", "**consistent**"),
        claim("6.1", "Q learns slowly", "**not judged** (lane-change execution check)"),
        claim("6.5", "QUICR ends above Q", "**consistent**"),
        claim("6.6", "QUICR ends above DL", "**not consistent**"),
    ]
    assert [verdicts.setting(c) for c in found] == [verdicts.SETTINGS[i] for i in (0, 0, 3, 4, 6, 8, 10, 11, 12)]
    assert verdicts.SETTINGS[3] == ("grid world, the seed's state with a discount (γ < 1, the seed's footnote 2), QUICR "
                                    "as this package's current-step variant (a sensitivity reading)")
    table = verdicts.setting_table(found, apart=False)
    assert table[0] == "| setting | rows | consistent | not consistent | no verdict | other words |"
    assert table[2] == f"| {verdicts.SETTINGS[0]} | 2 | 1 | 1 | 0 | 0 |"
    assert table[3] == f"| {verdicts.SETTINGS[3]} | 1 | 1 | 0 | 0 | 0 |"
    assert table[7] == f"| {verdicts.HIGHWAY_SETTING} | 1 | 0 | 0 | 0 | 1 |"
    assert table[8] == f"| {verdicts.RING_SETTING} | 1 | 1 | 0 | 0 | 0 |"
    assert table[9] == f"| {verdicts.FREEWAY_SETTING} | 1 | 0 | 1 | 0 | 0 |"
    found = [c for c in found if verdicts.setting(c) != verdicts.SETTINGS[4]]
    assert not any(verdicts.SETTINGS[4] in line for line in verdicts.setting_table(found))


def test_rows_with_quicr_removed_for_the_whole_episode_count_beside_their_grid_setting() -> None:
    # The same claim with the other counterfactual counts in its grid setting's whole-episode twin, in every grid
    # setting; with eq. 11 read literally such a row is not "by construction" (its QUICR is not local Q).
    whole = "QUICR's counterfactual: the agent removed for the whole episode (the seed's definition, Sec. 3.3)"
    now = "QUICR's counterfactual: the agent removed at the current step only (this package's variant)"

    def claim(context: str, counterfactual: str) -> verdicts.Claim:
        text = f"QUICR ends highest (rule: better, than the best of the others) — {context}; {counterfactual}"
        return verdicts.Claim(heading="2.2 x", anchor="x", claim=text, verdict="**consistent**",
                              evidence="QUICR − local = +0.1 [+0.09, +0.11] (p = 1e-05, n = 30)",
                              sentence=text.split(" — ")[0], number="2.2")

    contexts = ("state: the square alone (the seed's)", "state: the square alone (the seed's), discount γ = 0.9",
                "token pay: eq. 11 read literally, once per agent on the token; state: step and square",
                "state: step and square")
    for k, context in enumerate(contexts):
        # The seed's definition first, then this package's variant, in every grid setting.
        assert verdicts.setting(claim(context, now)) == verdicts.SETTINGS[2 * k + 1] == (
            verdicts.GRID_SETTINGS[k] + ", QUICR as this package's current-step variant (a sensitivity reading)")
        assert verdicts.setting(claim(context, whole)) == verdicts.SETTINGS[2 * k] == (
            verdicts.GRID_SETTINGS[k] + ", QUICR as the seed defines it (Sec. 3.3: the agent removed for the whole "
            "episode)")
    assert verdicts.set_apart(claim(contexts[2], now)) == "by construction"
    assert verdicts.set_apart(claim(contexts[2], whole)) is None
    table = verdicts.setting_table([claim(contexts[3], now), claim(contexts[3], whole)])
    assert [line.split(" | ")[0] for line in table[2:]] == [f"| {verdicts.SETTINGS[6]}", f"| {verdicts.SETTINGS[7]}"]


def test_sentences_are_counted_and_named_once_per_setting_with_their_sections() -> None:
    # The same sentence in two settings counts once in each (never "mixed" across settings); within a setting,
    # its two sections' rows with one word are named once with both sections, and the rule in brackets goes.
    def claim(number: str, sentence: str, context: str, verdict: str) -> verdicts.Claim:
        return verdicts.Claim(heading=f"{number} x", anchor="x", claim=f"{sentence} — {context}", verdict=verdict,
                              evidence="", sentence=sentence, number=number)

    seed, package = "state: the square alone (the seed's)", "state: step and square"
    found = [
        claim("2.2", "QUICR ends highest (rule: better, at the top, than the best (of the others))", seed,
              "**not consistent**"),
        claim("2.3", "QUICR ends highest (rule: better, at the top, than the best (of the others))", seed,
              "**not consistent**"),
        claim("2.2", "QUICR ends highest (rule: better, at the top, than the best (of the others))", package,
              "**consistent**"),
        claim("2.2", "DL stagnates below QUICR (rule: 11)", package, "**no verdict**"),
        claim("3", "Q learns slowly", "", "**consistent**"),
    ]
    assert verdicts.short_sentence("DL stagnates below QUICR (rule: 11)") == "DL stagnates below QUICR"
    assert verdicts.short_sentence("Q learns slowly (episodes to 90 %)") == "Q learns slowly (episodes to 90 %)"
    grouped = verdicts.sentences_by_setting(found)
    assert grouped == {
        verdicts.SETTINGS[0]: {"not consistent": ["QUICR ends highest (2.2, 2.3)"]},
        verdicts.SETTINGS[6]: {"consistent": ["QUICR ends highest (2.2)"], "no verdict": ["DL stagnates below QUICR (2.2)"]},
        verdicts.SETTINGS[8]: {"consistent": ["Q learns slowly (3)"]},
    }
    # The table counts in the tally's unit: the sentence in 2.2 and in 2.3 is two.
    table = verdicts.sentence_setting_table(found)
    assert table[0] == "| setting | sentences | consistent | not consistent | no verdict |"
    assert table[2:] == [f"| {verdicts.SETTINGS[0]} | 2 | 0 | 2 | 0 |", f"| {verdicts.SETTINGS[6]} | 2 | 1 | 0 | 1 |",
                         f"| {verdicts.SETTINGS[8]} | 1 | 1 | 0 | 0 |"]
    assert verdicts.in_short(found)[1] == (f"- *{verdicts.SETTINGS[6]}*: **consistent**: QUICR ends highest (2.2). "
                                           "**no verdict**: DL stagnates below QUICR (2.2).")
    # Holm's correction is read in: a row it does not keep counts as not judged, and a name whose verdict that
    # changes ends in ‡ (2.2's sentence loses its one row; 2.3's keeps its own).
    lost = frozenset({id(found[0])})
    assert verdicts.sentences_by_setting(found, lost)[verdicts.SETTINGS[0]] == {
        "no verdict": ["QUICR ends highest (2.2) ‡"], "not consistent": ["QUICR ends highest (2.3)"]}
    lost = frozenset({id(found[0]), id(found[1]), id(found[4])})
    grouped = verdicts.sentences_by_setting(found, lost)
    assert grouped[verdicts.SETTINGS[0]] == {"no verdict": ["QUICR ends highest (2.2, 2.3) ‡"]}
    assert grouped[verdicts.SETTINGS[8]] == {"no verdict": ["Q learns slowly (3) ‡"]}
    assert verdicts.setting_changes(found, lost) == ([
        f"QUICR ends highest (2.2; {verdicts.SETTINGS[0]}): not consistent → no verdict",
        f"QUICR ends highest (2.3; {verdicts.SETTINGS[0]}): not consistent → no verdict",
        f"Q learns slowly (3; {verdicts.SETTINGS[8]}): consistent → no verdict"], 5)
    # The sentences the settings together, named under their words.
    assert verdicts.sentence_list(found) == ("**consistent**: Q learns slowly (3). **not consistent**: QUICR ends "
                                             "highest (2.3). **no verdict**: DL stagnates below QUICR (2.2). "
                                             "**mixed**: QUICR ends highest (2.2).")


def test_the_header_counts_the_sentence_verdicts_that_holm_would_change_and_leaves_the_verdicts_alone() -> None:
    v = verdicts.VARIANT
    # 300 more printed tests (p = 0.5) put Holm's first step at 0.05/303, below 0.002: no row resting on 0.002 is kept.
    filler = "; ".join(f"test {k}: p = 0.5" for k in range(300))
    table = ("### 3. Fig. 8\n\n| seed's claim | effect | verdict |\n|---|---|---|\n"
             f"| Q learns slowly | {filler} | **consistent** |\n"
             "| QUICR ends highest | +0.1 (p = 0.002) | **consistent** |\n"
             f"| DL ends below {v} at 50 | +0.1 (p = 0.002) | **consistent** |\n"
             f"| DL ends below {v} at 500 | -0.1 (p = 0.002) | **not consistent** |\n")
    text = verdicts.rows_appendix(table)
    # Read as no verdict, "QUICR ends highest" loses its verdict and "DL ends below" is no longer mixed.
    abstract = verdicts.ABSTRACT_SETTING
    assert (f"the ‡ verdicts change 2 of the 3 sentence verdicts by setting: QUICR ends highest (3; {abstract}): "
            f"consistent → no verdict; DL ends below (3; {abstract}): mixed → not consistent.") in text
    assert text.count("| **consistent** ‡ |") == 2


def test_a_verdict_rests_only_on_the_p_of_the_tests_that_support_it() -> None:
    # 2.2's "QUICR learns quickly": partly consistent on QUICR − Q; the failed comparison's p is not read.
    row = verdicts.Claim(heading="2.2 x", anchor="x", claim="QUICR learns quickly", verdict="**partly consistent**",
                         evidence="early QUICR − local = +0.009 [-0.004, +0.015] (p = 0.0623, n = 30) (not shown above 0 "
                                  "by rule 2); early QUICR − Q = +0.293 [+0.288, +0.297] (p = 1e-05, n = 30) (above 0 by "
                                  "rule 2, its CI above +0.02 too)",
                         sentence="QUICR learns quickly", number="2.2")
    assert row.p_values == [0.0623, 1e-05] and row.supporting_p_values == [1e-05] and row.rests_on == 1e-05


def test_a_not_consistent_verdict_rests_on_the_tests_against_the_sentence_it_needs() -> None:
    def row(evidence: str) -> verdicts.Claim:
        return verdicts.Claim(heading="6.6 x", anchor="x", claim="QUICR ends above DL", verdict="**not consistent**",
                              evidence=evidence, sentence="QUICR ends above DL", number="6.6")

    # The freeway's case: QUICR's learned test cannot decide, and only the comparison against the sentence (the first
    # p after the mark) makes the row not consistent rather than no verdict.
    contra = row("**against the sentence**: the learned test of QUICR cannot decide, but ...; -0.006 [-0.011, -0.001], "
                 "p = 0.045, n = 10; QUICR learned? final − its episode 0 (random): +0.004 [-0.025, +0.032], p = 0.8, "
                 "n = 10 (cannot decide)")
    assert contra.rests_on == 0.045 and contra.borderline
    # A learner significantly below its random level, or rule 3's significant difference beyond ±0.04: the smallest.
    below = row("QUICR − DL: +0.01 (p = 0.3); QUICR learned? final − the exact random level 0.691: -0.020 [-0.030, "
                "-0.010], p = 0.004, n = 10 (not learned: below)")
    assert below.rests_on == 0.004 and not below.borderline
    beyond = row("DL − QUICR (paired): -0.0404 (95 % CI [-0.050, -0.031], sign-flip p = 1e-05, n = 30) (CI leaves "
                 "±0.02, a significant difference beyond ±0.04)")
    assert beyond.rests_on == 1e-05
    # Not consistent because a test failed: the significant learned test beside it is no test against the sentence.
    failed = row("+0.003 [-0.004, +0.010], p = 0.4, n = 10; QUICR learned? final − the exact random level 0.691: "
                 "+0.2 [+0.1, +0.3], p = 0.002, n = 10 (learned)")
    assert failed.rests_on is None
    text = verdicts.rows_appendix("### 6.6 x\n\n| seed's claim | effect | verdict |\n|---|---|---|\n"
                            f"| QUICR ends above DL | {contra.evidence} | **not consistent** |\n")
    # Holm over its two printed p (0.045, 0.8): 0.045 > 0.05/2 is not rejected, so the verdict is not kept either.
    assert "| QUICR ends above DL | **not consistent** † ‡ |" in text and "1 verdicts rest on a printed p: 0 of the 0 " \
        "asserting verdicts (the others rest on medians, ratios or CIs alone) and 1 of the 1 not consistent ones" in text


def test_degenerate_by_construction_signature_and_own_reading_rows_are_counted_apart() -> None:
    def claim(number: str, text: str, verdict: str, evidence: str = "") -> verdicts.Claim:
        return verdicts.Claim(heading=f"{number} x", anchor="x", claim=text, verdict=verdict, evidence=evidence,
                              sentence=text.split(" — ")[0], number=number)

    found = [
        claim("2.2", "Q beats local — state: the square alone (the seed's)", "**not consistent**",
              "**degenerate**: no learner it compares has learned"),
        claim("2.2", "Local Q performs poorly — token pay: eq. 11 read literally; state: step and square; QUICR's "
                     "counterfactual: the agent removed at the current step only",
              "**not consistent**", "quicr − local = +0.000 [+0.000, +0.000] (p = 1, n = 30)"),
        claim("2.2", "QUICR ends highest (rule: better than the best of the others) — token pay: eq. 11 read "
                     "literally; QUICR's counterfactual: the agent removed at the current step only", "**not consistent**", "QUICR − dl = -0.007"),
        claim("2.2", "Q does worse than local Q — token pay: eq. 11 read literally", "**consistent**", "local − Q"),
        claim("2.2", "… tokens (a signature only) — state: step and square", "**consistent**",
              "local − QUICR = +0.04; a signature of the seed's cause, not a test of it"),
        claim("3", "(this project's reading) DL rises", "**consistent**"),
        claim("3", "QUICR ends highest", "**consistent**"),
    ]
    assert [verdicts.set_apart(c) for c in found] == ["degenerate", "by construction", "by construction", None,
                                                     "signature", "own reading", None]
    tally = verdicts.apart_tally(found)
    assert "1 degenerate (" in tally and "2 by construction (" in tally and ": 2 not consistent)" in tally
    assert tally.endswith("The other 2 rows are the substantive ones: 2 consistent.")
    table = verdicts.setting_table(found)
    # The eq.-11 rows without QUICR count with the seed's definition; the two by construction with the variant.
    assert table[3].endswith("| none |") and table[4].endswith("| 2 by construction |")
    assert "set apart" not in verdicts.setting_table(found, apart=False)[0]


def test_a_degenerate_row_is_set_apart_and_named_but_one_against_the_sentence_counts() -> None:
    # The freeway's case: QUICR's learned test cannot decide in both rows; one comparison does not contradict the
    # sentence (degenerate: no verdict, set apart but named), the other does (not consistent, counted as rule 2
    # says; with Holm's correction read in, a p it does not keep makes it no verdict).
    def row(sentence: str, verdict: str, mark: str) -> verdicts.Claim:
        return verdicts.Claim(heading="6.6 Freeway", anchor="x", claim=f"{sentence} — score in the episodes",
                              verdict=verdict, evidence=f"{mark}: the learned test of QUICR cannot decide; -0.006 "
                              "[-0.012, -0.002], p = 0.037, n = 10", sentence=sentence, number="6.6")

    found = [row("QUICR ends above Local Q", "**no verdict**", curves.DEGENERATE),
             row("QUICR ends above Q", "**not consistent**", curves.CONTRADICTED),
             verdicts.Claim(heading="6.5 Ring", anchor="y", claim="QUICR ends above DL", verdict="**consistent**",
                            evidence="+0.08 (p = 0.00012, n = 14)", sentence="QUICR ends above DL", number="6.5")]
    assert [verdicts.set_apart(c) for c in found] == ["degenerate", None, None]
    assert verdicts.sentence_words(found) == {("6.6", "6.6 Freeway", "QUICR ends above Q"): "not consistent",
                                              ("6.5", "6.5 Ring", "QUICR ends above DL"): "consistent"}
    assert verdicts.in_short(found, frozenset({id(found[1])})) == [
        f"- *{verdicts.RING_SETTING}*: **consistent**: QUICR ends above DL (6.5).",
        f"- *{verdicts.FREEWAY_SETTING}*: **no verdict**: QUICR ends above Q (6.6) ‡. **set apart (degenerate)**: "
        "QUICR ends above Local Q (6.6)."]


def test_only_rows_rule_1_withholds_leave_a_sentence_to_the_rows_that_were_judged() -> None:
    v = verdicts.VARIANT
    table = ("### 3. Fig. 8\n\n| seed's claim | effect | verdict |\n|---|---|---|\n"
             f"| DL has similar problems {v} rises, then falls | against rule 4's line: the rise straddles | **no verdict** |\n"
             f"| DL has similar problems {v} ends below QUICR | +0.01 (p = 0.001) | **consistent** |\n"
             f"| QUICR ends above Q {v} at 50 | +0.1 (p = 0.001) | **consistent** |\n"
             f"| QUICR ends above Q {v} at 500 | no verdict by rule 1: 150 < 2000 episodes | **no verdict** |\n"
             f"| Q is poor {v} at 40 | rule 1 (budget): still rising: q at 40 …, so withheld | **no verdict** |\n"
             f"| Q is poor {v} at 500 | rule 1 (budget): not settled, local at 500 still falling: … | **no verdict** |\n")
    found = verdicts.claims(table)
    assert [verdicts.withheld(c) for c in found] == [False, False, False, True, True, True]
    words = {key[2]: word for key, word in verdicts.sentence_words(found).items()}
    # A straddle of rule 4 was judged and could not decide: beside a consistent row, the sentence is mixed.
    assert words == {"DL has similar problems": "mixed", "QUICR ends above Q": "consistent", "Q is poor": "no verdict"}
    # A row not testable in its setting (a lone learner fails there) was not judged either: beside a judged row it
    # leaves the sentence to it, and alone it gives the sentence its word.
    table = ("### 2.2 Fig. 3\n\n| seed's claim | effect | verdict |\n|---|---|---|\n"
             + f"| QUICR ends highest {v} γ = 0.95 | the lone learner ends below one walker | **not testable here** |\n"
             f"| QUICR ends highest {v} γ = 0.9 | +0.05 (p = 0.001) | **consistent** |\n"
             f"| DL stagnates {v} γ = 0.95 | the lone learner ends below one walker | **not testable here** |\n")
    words = {key[2]: word for key, word in verdicts.sentence_words(verdicts.claims(table)).items()}
    assert words == {"QUICR ends highest": "consistent", "DL stagnates": "not testable here"}


def test_the_glance_gives_the_answer_by_setting_where_it_turns_and_the_rows_in_an_appendix() -> None:
    robustness = ("## 8. Robustness\n\n| claim | drivers | roads | holds in | undecided | fails at |\n|---|---|---|---|---|---|\n"
                  "| Local Q rises, then falls (rule 4: a held-out peak) | 50 | default | 20 / 45 | 6 | T 4×11 |\n"
                  "| Local Q rises, then falls (a looser test: no CI) | 50 | default | 34 / 45 | 0 | T 4×5 |\n"
                  "| Local Q rises, then falls (rule 4: a held-out peak) | 500 | default | 0 / 45 | 45 | — |\n\n"
                  "### 6.5 Ring\n\n| drivers | comparison (this project's extension) | measured here |\n|---|---|---|\n"
                  "| 50 | QUICR against per_driver | QUICR − per_driver = -0.023 (p = 0.00085, n = 14); on the model: x |\n")
    text = verdicts.section(REPORT + "\n" + robustness)
    assert text.index("**The answer, by setting.**") < text.index("**Where the answer turns.**") \
        < text.index("**Per sentence, the settings together**") < text.index("**Per setting.**")
    # Holm's correction is read in: the sentence resting on the p it does not keep has no verdict, marked, and the
    # collapsed list names every sentence under its word.
    assert "**consistent**: QUICR ends highest (1). **no verdict**: DL ends below QUICR (1) ‡." in text
    assert "**consistent**: QUICR ends highest (1). **no verdict**: DL ends below QUICR (1). **mixed**" in text
    assert "they change 1 of the 3 sentence verdicts by setting (uncorrected → corrected): DL ends below QUICR (1; " in text
    # The robustness grid at the size rule 1 accepts, each reading of a claim apart; the extension, not judged.
    assert "  - Local Q rises, then falls (rule 4): 20 / 45 (default roads)\n" in text
    assert "  - Local Q rises, then falls (a looser test): 34 / 45 (default roads)\n" in text and ": 0 / 45" not in text
    assert ("*Beside the seed's learners* (this project's extension, compared, not judged; drivers 50): QUICR against "
            "per_driver: QUICR − per_driver = -0.023 (p = 0.00085, n = 14)") in text
    # Rows and their evidence are in the appendix, not here.
    assert "| seed's claim | verdict |" not in text and f"#{verdicts.anchor(verdicts.ROWS_HEADING)}" in text


def test_a_test_printed_in_several_rows_of_a_section_is_one_test_of_holms_family() -> None:
    same = "QUICR − random agents = +0.590 [+0.589, +0.592] (p = 1e-05, n = 30)"
    table = ("### 2.2 Fig. 3\n\n| seed's claim | measured here | verdict |\n|---|---|---|\n"
             f"| QUICR learns quickly | early: +0.1 (p = 0.001); {same} | **consistent** |\n"
             f"| QUICR ends highest | final: +0.2 (p = 0.003); {same} | **consistent** |\n\n"
             "### 2.3 Fig. 6\n\n| seed's claim | measured here | verdict |\n|---|---|---|\n"
             f"| QUICR ends highest | {same} | **consistent** |\n")
    # The same comparison twice in 2.2 is one test; in 2.3 it is another section's test.
    assert sorted(verdicts.test_family(verdicts.claims(table))) == [1e-05, 1e-05, 0.001, 0.003]


def test_a_setting_rule_1_withholds_in_full_leaves_the_word_to_the_others_and_is_named() -> None:
    def claim(text: str, verdict: str, evidence: str = "") -> verdicts.Claim:
        return verdicts.Claim(heading="4. Fig. 9", anchor="x", claim=text, verdict=verdict, evidence=evidence,
                              sentence="QUICR ten times better", number="4")

    withheld = claim("QUICR ten times better", "**no verdict**", "rule 1 (budget): not settled, local still falling")
    judged = claim(f"QUICR ten times better — {verdicts.UNWEIGHTED_ROADS}", "**not consistent**")
    key = ("4", "4. Fig. 9", "QUICR ten times better")
    # Each setting alone: the withheld one has no verdict, the judged one its word.
    assert verdicts.sentence_words([withheld])[key] == "no verdict"
    assert verdicts.sentence_words([judged])[key] == "not consistent"
    # Together: the judged setting's word (withheld is not judged, as everywhere in the glance; the fifteenth
    # referee's M3), and the withheld setting named beside it (the fourteenth's M1).
    assert verdicts.sentence_words([withheld, judged])[key] == "not consistent"
    assert verdicts.withheld_settings([withheld, judged]) == {key: [verdicts.ABSTRACT_SETTING]}
    assert verdicts.sentence_list([withheld, judged]) == (
        f"**not consistent**: QUICR ten times better (4, with 1 setting withheld: {verdicts.ABSTRACT_SETTING}).")
    # Within one setting, a withheld row leaves the word to the row that was judged (another size, say).
    same = claim("QUICR ten times better", "**not consistent**")
    assert verdicts.sentence_words([withheld, same])[key] == "not consistent" and not verdicts.withheld_settings(
        [withheld, same])
    # A setting where the test cannot be made leaves the word to the others, and is not named as withheld.
    untestable = claim(f"QUICR ten times better — {verdicts.UNWEIGHTED_ROADS}", "**not testable here**")
    assert verdicts.sentence_words([same, untestable])[key] == "not consistent"
    assert not verdicts.withheld_settings([same, untestable])


def test_the_one_screen_matrix_gives_each_sentence_its_word_in_each_setting() -> None:
    def claim(number: str, text: str, verdict: str, evidence: str = "") -> verdicts.Claim:
        return verdicts.Claim(heading=f"{number} x", anchor="x", claim=text, verdict=verdict, evidence=evidence,
                              sentence=text.split(" — ")[0], number=number)

    found = [claim("2.2", "QUICR ends highest (rule: better, at the top) — state: step and square", "**consistent**"),
             claim("2.2", "QUICR ends highest (rule: better, at the top) — state: the square alone (the seed's)",
                   "**not testable here**"),
             claim("3", "Q learns slowly", "**consistent**", "p = 0.04"),
             claim("3", "Q learns slowly — case two", "**no verdict**"),
             claim("10", "Late sentence", "**not consistent**")]
    lost = frozenset({id(found[2])})
    lines = verdicts.sentence_matrix(found, lost)
    step, seed_state = (verdicts.GRID_SETTINGS[3] + verdicts.WHOLE_EPISODE_SETTING,
                        verdicts.GRID_SETTINGS[0] + verdicts.WHOLE_EPISODE_SETTING)
    assert lines[0] == "| seed sentence (section) | S1 | S2 | S3 |"
    # Sections in their numeric order (10 after 3); Holm's lost row leaves "no verdict", marked; the rule naming goes.
    assert lines[2:] [:3] == ["| QUICR ends highest (2.2) | NT | C |  |", "| Q learns slowly (3) |  |  | NV ‡ |",
                              "| Late sentence (10) |  |  | NC |"]
    assert lines[-1].startswith(f"Columns: S1: {seed_state}; S2: {step}; S3: {verdicts.ABSTRACT_SETTING}. Words: C "
                                "consistent, P partly consistent")


def test_the_control_margin_bullet_names_the_verdicts_a_strict_guard_would_turn() -> None:
    def claim(text: str, verdict: str, evidence: str) -> verdicts.Claim:
        return verdicts.Claim(heading="2.2 x", anchor="x", claim=text, verdict=verdict, evidence=evidence,
                              sentence=text.split(" — ")[0], number="2.2")

    edge = f"+0.1 (p = 0.001); {verdicts.SHORT_CONTROL} (lone Q − random walker = -0.019 [-0.022, -0.016])"
    gamma = "state: the square alone (the seed's), discount γ = "
    found = [claim(f"QUICR ends highest — {gamma}0.9", "**consistent**", "+0.1 (p = 0.001)"),
             claim(f"QUICR ends highest — {gamma}0.95", "**not consistent**", edge)]
    text = verdicts.control_margin_turns(found)
    assert text.startswith("*The control's margin* (a sensitivity reading, not the sentences' verdicts): 1 claim rows")
    assert text.endswith(f"would change 1 sentence verdicts: QUICR ends highest (2.2; {verdicts.SETTINGS[2]}): mixed → "
                         "consistent.")
    assert verdicts.control_margin_turns(found[:1]) == ""


def test_holms_family_can_be_recounted_from_the_appendix_table_alone() -> None:
    same = "QUICR − random agents = +0.590 [+0.589, +0.592] (p = 1e-05, n = 30)"
    table = ("### 2.2 Fig. 3\n\n| seed's claim | measured here | verdict |\n|---|---|---|\n"
             f"| QUICR learns quickly | early: +0.1 (p = 0.001); {same} | **consistent** |\n"
             f"| QUICR ends highest | final: +0.2 (p = 0.003), start: +0.3 (p = 0.004); {same} | **consistent** |\n\n"
             "### 2.3 Fig. 6\n\n| seed's claim | measured here | verdict |\n|---|---|---|\n"
             f"| QUICR ends highest | {same} | **consistent** |\n")
    appendix = verdicts.rows_appendix(table)
    # A reader's count: per section (the last column), each distinct clause between semicolons, each p in it.
    clauses = set()
    for line in appendix.splitlines():
        cells = [c.strip() for c in line.strip("|").split(" | ")]
        if line.startswith("| ") and len(cells) == 4 and "p = " in cells[2]:
            clauses |= {(cells[3], part.strip()) for part in cells[2].split(";") if "p = " in part}
    recounted = sum(part.count("p = ") for _, part in clauses)
    assert recounted == 5 == len(verdicts.test_family(verdicts.claims(table)))
    assert "(5 tests: every p the evidence column below prints, where an evidence clause (the text between two " \
           "semicolons) printed in several rows of one section counts once;" in appendix
    # The smaller family, the p each verdict rests on (its largest supporting one: 0.001, 0.004, 1e-05), all kept.
    assert ("Read over the verdict-bearing tests alone (the p each of the 3 verdicts rests on, a smaller family), "
            "Holm's correction keeps 3 of them.") in appendix


def test_the_grid_turns_count_leaves_out_verdicts_a_setting_could_not_give() -> None:
    def claim(sentence: str, context: str, verdict: str) -> verdicts.Claim:
        return verdicts.Claim(heading="2.2 x", anchor="x", claim=f"{sentence} — {context}", verdict=verdict,
                              evidence="", sentence=sentence, number="2.2")

    seed, discount, package = ("state: the square alone (the seed's)", "state: the square alone (the seed's), "
                               "discount γ = 0.9", "state: step and square")
    found = [claim("QUICR ends highest", seed, "**not testable here**"),
             claim("DL stagnates", seed, "**not testable here**"),
             claim("QUICR ends highest", discount, "**consistent**"),
             claim("QUICR ends highest", package, "**consistent**"),
             claim("DL stagnates", discount, "**not testable here**"),
             claim("DL stagnates", package, "**not consistent**")]
    text = verdicts.grid_turns(found)
    # The seed's setting is not testable throughout and DL's discounted row could not be judged: of the one sentence
    # judged in two settings, none differs. Without the guard the count would be 2 of 2.
    assert text.startswith("*The grid world's answer depends on its setting*: 0 of the 1 seed sentences")
    assert text.endswith(f"Left out of the count, as every sentence there is not testable here: "
                         f"*{verdicts.SETTINGS[0]}*.")


def test_a_sentence_whose_sensitivity_readings_differ_from_its_verdict_is_named_with_them() -> None:
    v, sense = verdicts.VARIANT, verdicts.SENSITIVITY
    table = ("### 5. Fig. 10\n\n| seed's claim | effect | verdict |\n|---|---|---|\n"
             f"| DL nearly identical to QUICR {v} with DL's counterfactual at the start road | +0.012 | **consistent** |\n"
             f"| DL nearly identical to QUICR {v} with DL's counterfactual at road 0 | {sense} -0.040 | **not consistent** |\n"
             f"| DL nearly identical to QUICR {v} with DL's counterfactual at road 4 | {sense} -0.017 | **partly consistent** |\n"
             f"| Q learns slowly {v} at 50 | 3× | **consistent** |\n"
             f"| Q learns slowly {v} on the other roads | {sense} 4× | **consistent** |\n")
    assert verdicts.sensitivity_turns(verdicts.claims(table)) == [
        f"*It turns on a reading*: DL nearly identical to QUICR (5; {verdicts.ABSTRACT_SETTING}) is consistent; read "
        "otherwise (a sensitivity reading, not the sentence's verdict): with DL's counterfactual at road 0: not "
        "consistent; with DL's counterfactual at road 4: partly consistent."]


def test_the_current_step_variant_is_a_sensitivity_reading_beside_the_seeds_definition() -> None:
    # One grid setting: QUICR's rows under both counterfactuals, and a row that reads no QUICR. The variant's rows
    # count in their own setting and in the counterfactual bullet, never in the verdict pooled over settings; the row
    # on Q alone counts with the seed's definition.
    now = "QUICR's counterfactual: the agent removed at the current step only (this package's variant)"
    whole = "QUICR's counterfactual: the agent removed for the whole episode (the seed's definition, Sec. 3.3)"

    def claim(sentence: str, context: str, verdict: str) -> verdicts.Claim:
        return verdicts.Claim(heading="2.2 x", anchor="x", claim=f"{sentence} — state: step and square{context}",
                              verdict=verdict, evidence="+0.1 (p = 1e-05, n = 30)", sentence=sentence, number="2.2")

    found = [claim("QUICR ends highest", f"; {now}", "**consistent**"),
             claim("QUICR ends highest", f"; {whole}", "**not consistent**"),
             claim("DL stagnates", f"; {now}", "**consistent**"),
             claim("DL stagnates", f"; {whole}", "**consistent**"),
             claim("Q outperforms local Q", "", "**not consistent**")]
    seed, variant = (verdicts.GRID_SETTINGS[3] + verdicts.WHOLE_EPISODE_SETTING,
                     verdicts.GRID_SETTINGS[3] + verdicts.VARIANT_SETTING)
    assert [verdicts.setting(c) for c in found] == [variant, seed, variant, seed, seed]
    assert verdicts.verdict_rows(found) == [found[1], found[3], found[4]]
    # Of the two sentences judged both ways, one changes; the bullet names it, the seed's definition first.
    assert verdicts.counterfactual_turns(found) == (
        "*QUICR's counterfactual* (a sensitivity reading, not the sentences' verdicts): of the 2 grid-world sentence "
        "verdicts that a setting judges with both counterfactuals (rows judged under both, as above), this package's "
        "current-step variant gives another word than the seed's definition in 1 (the seed's definition → the variant): QUICR ends highest (2.2; "
        f"{verdicts.GRID_SETTINGS[3]}): not consistent → consistent.")
    text = verdicts.section("### 2.2 Fig. 3\n\n| seed's claim | measured here | verdict |\n|---|---|---|\n"
                            + "".join(f"| {c.claim} | {c.evidence} | {c.verdict} |\n" for c in found))
    pooled = text.split("**Per sentence, the settings together**")[1].split("**Per setting.**")[0]
    # Pooled, QUICR ends highest is the seed's definition's not consistent, not mixed with the variant's consistent.
    assert "3 sentences, 1 consistent, 2 not consistent." in pooled
    assert "**not consistent**: QUICR ends highest (2.2); Q outperforms local Q (2.2)." in pooled
    assert f"- *{variant}*: **consistent**: QUICR ends highest (2.2); DL stagnates (2.2)." in text
    # In brief: the seed's definition's setting counted, and where QUICR ends; the variant is not a line of its own.
    brief = text.split("**In brief.**")[1].split("**One screen:")[0]
    assert (f"- *{seed}*: 3 sentence verdicts, 1 consistent, 2 not consistent. Where QUICR ends: QUICR ends highest: "
            "not consistent (2.2) (with this package's current-step variant, a sensitivity reading: QUICR ends "
            "highest: consistent (2.2)).") in brief
    assert variant not in brief


def test_in_brief_says_why_a_setting_tests_nothing() -> None:
    evidence = ("**not testable here**: the single-agent control of this setting fails (2.1: a lone Q-learner ends "
                "at 0.307 against one random walker's 0.396)")
    found = [verdicts.Claim(heading="2.2 x", anchor="x", claim=f"{s} — state: the square alone (the seed's)",
                            verdict="**not testable here**", evidence=evidence, sentence=s, number="2.2")
             for s in ("QUICR ends highest", "DL stagnates")]
    assert verdicts.in_brief(found) == [
        f"- *{verdicts.SETTINGS[0]}*: 2 sentence verdicts, every one not testable here (the single-agent control of "
        "this setting fails; a finding on this reading of the seed's setting (these learners, their α and ε, the "
        "square as the state), not a test of its sentences: Q-learning with no other agent ends below uniformly "
        "random moves there)."]
    # In another setting the same guard is named without the finding, which is about the seed's own setting.
    discounted = [verdicts.Claim(heading=c.heading, anchor="x", claim=c.claim + ", discount γ = 0.99",
                                 verdict=c.verdict, evidence=c.evidence, sentence=c.sentence, number="2.2")
                  for c in found]
    assert verdicts.in_brief(discounted)[0].endswith("every one not testable here (the single-agent control of this "
                                                     "setting fails).")


def test_the_grid_turns_count_only_settings_that_judged_the_sentence() -> None:
    # A row rule 1 withholds, and one whose p Holm's correction does not keep, leave their setting out of the count:
    # as the glance reads them, neither was judged there.
    def claim(sentence: str, context: str, verdict: str, evidence: str = "+0.1 (p = 1e-05, n = 30)") -> verdicts.Claim:
        return verdicts.Claim(heading="2.2 x", anchor="x", claim=f"{sentence} — {context}", verdict=verdict,
                              evidence=evidence, sentence=sentence, number="2.2")

    discount, package = "state: the square alone (the seed's), discount γ = 0.9", "state: step and square"
    held = "**unconverged**: rule 1 (budget): still rising"
    found = [claim("QUICR ends highest", discount, "**consistent**"),
             claim("QUICR ends highest", package, "**no verdict**", held),
             claim("DL stagnates", discount, "**consistent**"),
             claim("DL stagnates", package, "**not consistent**"),
             claim("Q is poor", discount, "**consistent**"),
             claim("Q is poor", package, "**not consistent**", "+0.1 (p = 0.02, n = 10)")]
    assert verdicts.judged_sentences(found) == {("2.2", "2.2 x", s) for s in ("QUICR ends highest", "DL stagnates",
                                                                            "Q is poor")}
    text = verdicts.grid_turns(found)
    assert text.startswith("*The grid world's answer depends on its setting*: 2 of the 2 seed sentences")
    lost = frozenset({id(found[5])})
    text = verdicts.grid_turns(found, verdicts.corrected(lost))
    assert text.startswith("*The grid world's answer depends on its setting*: 1 of the 1 seed sentences")
