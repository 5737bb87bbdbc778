"""The ring study's own plumbing (its SUMO parts are exercised in tests/sumo)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import pandas as pd

from analysis import curves, ring_study, verdicts
from analysis.ring_study import END, START, insert, random_allocations


def test_random_allocations_span_spread_to_concentrated_and_sum_to_the_drivers() -> None:
    allocs = random_allocations(50, 9, 20, np.random.default_rng(3))
    assert allocs.shape == (20, 9) and (allocs.sum(axis=1) == 50).all() and allocs.min() >= 0
    # Concentration 0.1 piles drivers on few lanes; concentration 10 spreads them.
    assert allocs[0::5].max(axis=1).mean() > allocs[4::5].max(axis=1).mean()


def test_insert_puts_the_section_before_the_tragedy_then_replaces_it(tmp_path: Path) -> None:
    from analysis.outline import title

    tragedy = title("tragedy", "Tragedy")
    report = tmp_path / "REPORT.md"
    report.write_text(f"# R\n\n## 6. SUMO\n\ntext\n\n{tragedy}\n\nsad\n")
    insert(report, f"{START}\n### 6.5 Ring\n\nfirst\n{END}\n")
    text = report.read_text()
    assert text.index("## 6. SUMO") < text.index("first") < text.index(tragedy)
    insert(report, f"{START}\n### 6.5 Ring\n\nsecond\n{END}\n")
    text = report.read_text()
    assert "first" not in text and text.count(START) == 1 and text.index("second") < text.index(tragedy)
    assert text.endswith(f"{tragedy}\n\nsad\n")


def test_paired_table_compares_quicr_with_each_rival_seed_by_seed_on_the_final_tenth() -> None:
    import pandas as pd

    from analysis.ring_study import paired_table, per_seed_final

    rows = []
    # 10 episodes: the final 10 % is episode 9 alone; earlier episodes must not count.
    final = {("quicr", 0): 0.9, ("quicr", 1): 0.8, ("q", 0): 0.8, ("q", 1): 0.6}
    for (algorithm, seed), value in final.items():
        for episode in range(10):
            measured = value if episode == 9 else 0.0
            rows.append({"model": "sumo", "algorithm": algorithm, "drivers": 50, "seed": seed, "episode": episode,
                         "performance": measured / 2, "measured_utility": 100.0 * measured,
                         "measured_optimum": 100.0, "mean_speed": 10.0 + episode})
    episodes = pd.DataFrame(rows)
    finals = per_seed_final(episodes)
    assert finals.loc[("quicr", 1), "measured"] == pytest.approx(0.8)
    assert finals.loc[("q", 0), "mean_speed"] == 19.0
    table = paired_table({50: (episodes, None, None)})
    measured = table[table["score"] == "measured / measured*"].iloc[0]
    assert (measured["QUICR vs"], measured["n (seeds)"]) == ("q", 2)
    assert measured["QUICR − rival"] == pytest.approx(0.15)  # differences 0.1 and 0.2
    # Exact sign-flip over the 4 flips of (0.1, 0.2): |mean| >= 0.15 for 2 of them.
    assert measured["p (sign-flip)"] == pytest.approx(0.5)
    model = table[table["score"] == "model G/G*"].iloc[0]
    assert model["QUICR − rival"] == pytest.approx(0.075)


def test_all_drivers_on_one_lane_jam_the_ring_but_not_the_highway() -> None:
    # Real SUMO, one seed: lane 2's speed with every driver on it against its speed with the
    # drivers spread over the nine lanes.
    from analysis.ring_study import free_and_loaded, highway_scenario, scenario_for

    ring = free_and_loaded(scenario_for(50, 1, 1), 50, [7])
    highway = free_and_loaded(highway_scenario(1, 1), 50, [7])
    assert ring["one lane"] < 0.5 * ring["spread"]
    assert highway["one lane"] > 0.8 * highway["spread"]


def _paired_rows() -> pd.DataFrame:
    """The 50- and 500-driver paired table of the report's ring run (2026-12-13), as ``paired_table`` gives it."""
    rows = []
    for drivers, score, rival, diff, ci, p in [
        (50, "measured / measured*", "q", 0.166, "[+0.148, +0.183]", 0.002),
        (50, "measured / measured*", "local", 0.187, "[+0.170, +0.206]", 0.002),
        (50, "measured / measured*", "dl", 0.083, "[+0.070, +0.097]", 0.002),
        (50, "measured / measured*", "per_driver", -0.019, "[-0.031, -0.008]", 0.014),
        (50, "model G/G*", "per_driver", -0.020, "[-0.025, -0.014]", 0.002),
        (500, "measured / measured*", "q", 0.221, "[+0.216, +0.227]", 0.002),
        (500, "measured / measured*", "local", -0.004, "[-0.006, -0.002]", 0.006),
        (500, "measured / measured*", "dl", 0.015, "[+0.010, +0.020]", 0.002),
    ]:
        rows.append({"drivers": drivers, "score": score, "QUICR vs": rival, "n (seeds)": 10, "QUICR": 0.8, "rival": 0.7,
                     "QUICR − rival": diff, "95 % CI": ci, "p (sign-flip)": p})
    return pd.DataFrame(rows)


def test_the_ring_states_the_seeds_claims_as_verdicts_with_rule_1_and_per_driver_apart() -> None:
    budget = ring_study.FULL
    judged = {n: curves.enough(seeds, episodes, ring_study.ASKED[1]) for n, (seeds, episodes) in budget.runs.items()}
    assert judged == {50: True, 500: False}  # 10 x 150 at 500 drivers is below the 2,000 episodes of rule 1
    text = "\n".join(ring_study.claim_rows(_paired_rows(), judged, budget))
    seeds = budget.runs[50][0]
    assert f"| 50 | QUICR ends above Q (global reward) | {seeds} seeds × 2000 episodes | QUICR − q = +0.166" in text
    assert text.count("**consistent**") == 3 and text.count("**no verdict**") == 3
    assert "wins" not in text and "does not win" not in text
    # per_driver is the project's extension: reported with its effect, outside the claim table, without a verdict.
    extension = text.split("this project's extension", 1)[1]
    assert "QUICR against per_driver | QUICR − per_driver = -0.019" in extension and "verdict" not in extension.split("\n", 1)[1]
    assert "on the model's G/G*: -0.020" in extension
    assert "per_driver ends significantly above QUICR (at 50 drivers)" in text and "that lead does not need lane coupling" in text
    claims = verdicts.claims(text)
    assert len(claims) == 6 and claims[0].claim == f"QUICR ends above Q (global reward) (drivers: 50; budget: {seeds} seeds × 2000 episodes)"


def test_beside_the_verdicts_the_ring_says_per_driver_leads_and_the_normaliser_is_below_sumos_optimum() -> None:
    judged = {50: True, 500: False}
    # The 50-driver ring's equilibrium: the placed DP optimum measures 0.980 of it, so it measures 1/0.980 = 1.020.
    tragedy = pd.DataFrame([{"drivers": 50, "allocation": "DP optimum", "measured PoA": 1.0},
                            {"drivers": 50, "allocation": "selfish equilibrium", "measured PoA": 0.98},
                            {"drivers": 500, "allocation": "selfish equilibrium", "measured PoA": 0.971}])
    text = ring_study.beside_verdicts(_paired_rows(), judged, tragedy)
    assert text == ("**Beside the verdicts.** At 50 drivers, the selfish per_driver (compared below, not judged) ends "
                    "above QUICR (QUICR − per_driver = -0.019, 95 % CI [-0.031, -0.008], sign-flip p = 0.014, n = 10); "
                    "and the normaliser, the placed DP optimum, lies below SUMO's optimum: a selfish equilibrium "
                    "measures 1.020 of it, so measured / measured* overstates every learner's score against SUMO's "
                    "best by a factor of at least 1.020.")
    # Nothing judged (rule 1), nothing said; an optimum that measures highest gives no overstatement.
    assert ring_study.beside_verdicts(_paired_rows(), {50: False, 500: False}, tragedy) == ""
    assert "overstates" not in ring_study.beside_verdicts(
        _paired_rows(), judged, tragedy.assign(**{"measured PoA": 1.0}))


def _ring_episodes(quicr_start: float, first: float | None = 0.6) -> pd.DataFrame:
    """Measured ring scores per episode: QUICR at ``quicr_start`` for its first 20 of 100 episodes, 0.8 after; Q at
    0.7 throughout; episode 0 of every learner on a seed is the same random episode (``first``; None: no such
    episode, QUICR's first is like its others)."""
    rows = []
    for algorithm in ("q", "quicr"):
        for seed in range(10):
            for e in range(100):
                level = (0.7 if algorithm == "q" else quicr_start if e < 20 else 0.8)
                value = (first if e == 0 and first is not None else level) + 0.001 * seed
                rows.append({"model": "sumo", "algorithm": algorithm, "drivers": 50, "seed": seed, "episode": e,
                             "performance": 0.8, "measured_utility": value * 1000.0, "measured_optimum": 1000.0})
    return pd.DataFrame(rows)


def test_a_ring_claim_carries_quicrs_learned_test_and_rule_1s_budget_test() -> None:
    budget = ring_study.Budget(runs={50: (10, 100)}, random_allocations={50: 1})
    paired = _paired_rows()[lambda t: t["drivers"] == 50]
    learned = {50: (_ring_episodes(0.5), None, None)}
    text = "\n".join(ring_study.claim_rows(paired, {50: True}, budget, learning=learned))
    row = next(line for line in text.splitlines() if "QUICR ends above Q (global reward)" in line)
    assert row.endswith("(learned) | 2 | **consistent** |")
    assert "**Rule 1's budget test, SUMO's measured score, 50 drivers**" in text
    # A QUICR that scores 0.8 from its first episode on does not end above its start: not learned.
    flat = {50: (_ring_episodes(0.8, first=None), None, None)}
    row = next(line for line in "\n".join(ring_study.claim_rows(paired, {50: True}, budget, learning=flat)).splitlines()
               if "QUICR ends above Q (global reward)" in line)
    # Its learned test cannot decide (a zero difference): no verdict, the row marked degenerate.
    assert row.endswith("(cannot decide) | 2 | **no verdict** |") and "| **degenerate**: the learned test of QUICR" in row
