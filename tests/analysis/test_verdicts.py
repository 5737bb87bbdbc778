"""The verdict table up front: gathered from every claim table of the assembled report."""

from __future__ import annotations

from analysis import verdicts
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
    # Borderline: a verdict word resting on 0.01 <= p < 0.05; the resampling floor and "no verdict" are not.
    assert [c.borderline for c in found] == [False, True, True, False]


def test_the_table_links_each_claim_and_counts_the_borderline_ones() -> None:
    text = verdicts.section(REPORT)
    assert text.startswith("## Verdicts at a glance")
    assert "| QUICR ends highest | **consistent** | QUICR − q: +0.088" in text
    assert "[1. Seed Fig. 8: abstract model, 50 drivers](#1-seed-fig-8-abstract-model-50-drivers)" in text
    assert "| DL ends below QUICR | **consistent** † |" in text
    assert "Borderline (†): 2 of 4." in text and "4 claims: 2 **consistent**" not in text
    assert "4 claims: 2 consistent, 1 not consistent, 1 no verdict." in text
    assert "1e-05 is the floor of the random sign-flip test" in text and "its floor is 2/2ⁿ" in text


def test_assembly_puts_the_table_after_the_scope_and_rebuilds_it_from_the_sections() -> None:
    fresh = {"scope": "# Title\n\n## Scope\n", "fig8": REPORT.split("### 4.6")[0]}
    report = assemble("", fresh)
    sections = split_sections(report)
    assert list(sections) == ["scope", "verdicts", "fig8"]
    assert "QUICR ends highest" in sections["verdicts"] and "QUICR ends above Q" not in sections["verdicts"]
    # A stale table in the existing report is not kept: it is rebuilt from the sections as they now stand.
    again = assemble(report.replace("**consistent** |\n| DL", "**not consistent** |\n| DL"), {})
    assert "| QUICR ends highest | **not consistent** |" in split_sections(again)["verdicts"]


def test_a_claim_named_in_its_header_reads_with_its_case() -> None:
    table = ("### 6.6 Rules\n\n| drivers | seed's claim: QUICR's advantage holds under the rule | QUICR − DL | verdict |\n"
             "|---|---|---|---|\n| 50 | Sarsa(0) | +0.090 (p = 0.002) | holds |\n")
    (claim,) = verdicts.claims(table)
    assert claim.claim == "QUICR's advantage holds under the rule: Sarsa(0) (drivers: 50)"
    assert claim.evidence == "QUICR − DL: +0.090 (p = 0.002)" and claim.verdict == "holds"
