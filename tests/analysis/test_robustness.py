"""The robustness grid (issue 13, Major 7): its quick budget end to end, the shared optimum and the insertion."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis import robustness, rules_study
from analysis.robustness import END, QUICK, START, SharedOptimum, insert, needed_episodes, problem_for


@pytest.fixture(scope="module")
def quick(tmp_path_factory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("robustness")
    return out, robustness.report_section(out, quick=True, workers=None)


def test_quick_section_has_markers_figures_and_every_table(quick) -> None:
    out, section = quick
    assert section.startswith(START) and section.rstrip().endswith(END)
    for name in ("curves", "performance_n50", "performance_n500", "margin"):
        figure = out / "figures" / f"robustness_quick_{name}.png"
        assert f"](figures/{figure.name})" in section
        with open(figure, "rb") as fh:
            png = fh.read()
        # pHYs chunk: pixels per metre, 200 dpi = 7874 px/m.
        ppm = int.from_bytes(png[png.index(b"pHYs") + 4: png.index(b"pHYs") + 8], "big")
        assert ppm == pytest.approx(200 / 0.0254, abs=1)
    for heading in ("Where the defaults come from", "Convergence", "QUICR against the best rival",
                    "The seed's claims", "Scaling claims", "Three fragile points", "Sensitivity of the project's choices",
                    "Where the seed's claims hold"):
        assert heading in section
    assert "/tmp/" not in section and "/work/" not in section


def test_quick_grid_values_are_performances_and_margins_are_paired_differences(quick) -> None:
    out, _ = quick
    grid = robustness.load_grid(QUICK, out / "data" / "robustness-quick")
    # 2 sizes x 2 road sets x 2 T x 2 alpha x 1 epsilon cells, 4 learners, 3 or 2 seeds.
    assert len(grid) == 8 * 4 * 3 + 8 * 4 * 2
    assert grid["final"].between(0.0, 1.0 + 1e-12).all()
    # Episode 0: every Q-table is zero and the draws are common, so all four learners play the same episode.
    starts = grid.groupby(robustness.CELL + ["seed"])["start"].nunique()
    assert (starts == 1).all()
    summary = robustness.cell_summary(grid)
    assert len(summary) == 16
    for _, row in summary.iterrows():
        rivals = {a: row[a] for a in robustness.RIVALS}
        assert row["rival"] == max(rivals, key=rivals.get)
        assert row["margin"] == pytest.approx(row["quicr"] - row[row["rival"]])
        assert row["lo"] <= row["margin"] <= row["hi"]
    # The section's cell table prints every cell's margin with its interval.
    _, section = quick
    assert len(re.findall(r"\| [+-]\d\.\d{3} \[[+-]\d\.\d{3}, [+-]\d\.\d{3}\] \|", section)) == 16


def test_grid_resumes_without_recomputing(quick) -> None:
    out, _ = quick
    data = out / "data" / "robustness-quick"
    files = sorted(data.glob("n*/*.npz"))
    stamps = {f: f.stat().st_mtime_ns for f in files}
    robustness.run_grid(QUICK, data, progress=False)
    assert {f: f.stat().st_mtime_ns for f in files} == stamps


def test_needed_episodes_are_every_kth_and_the_last_tenth() -> None:
    mask = needed_episodes(100, 20)
    assert np.flatnonzero(mask).tolist() == [0, 20, 40, 60, 80, *range(90, 100)]
    assert needed_episodes(30, 1).all()


def test_shared_optimum_matches_the_episode_optimum_and_computes_each_histogram_once(tmp_path: Path) -> None:
    from quicr_traffic.learners import train

    problem = problem_for(30, "default", 4)
    assert not problem.all_reachable
    needed = needed_episodes(40, 5)
    shared = SharedOptimum(problem, needed, tmp_path / "opt.npz")
    first = train(problem, "quicr", 40, trials=2, episode_optimum=shared.for_run())
    computed = shared.computed
    second = train(problem, "local", 40, trials=2, episode_optimum=shared.for_run())
    assert shared.computed == computed  # the second learner found every G* in the cache
    reference = train(problem, "quicr", 40, trials=2)
    np.testing.assert_array_equal(first.optimum[:, needed], reference.optimum[:, needed])
    np.testing.assert_array_equal(second.optimum[:, needed], reference.optimum[:, needed])
    assert np.isnan(first.optimum[:, ~needed]).all()
    shared.save()
    reloaded = SharedOptimum(problem, needed, tmp_path / "opt.npz")
    assert reloaded.cache == shared.cache


def test_unweighted_roads_keep_the_default_capacities_with_unit_weights() -> None:
    default, flat = problem_for(50, "default", 8), problem_for(50, "unweighted", 8)
    assert default.roads.capacity == flat.roads.capacity
    assert flat.roads.weight == (1.0,) * 9 and default.roads.weight != flat.roads.weight


def test_insert_puts_the_section_before_the_learning_rules_then_replaces_it(tmp_path: Path) -> None:
    from analysis.outline import title

    rules = title("rules", "Rules")
    report = tmp_path / "REPORT.md"
    report.write_text(f"# R\n\n## 7. Tragedy\n\ntext\n\n{rules}\n\nfast\n")
    insert(report, f"{START}\n## 8. Robustness\n\nfirst\n{END}\n")
    text = report.read_text()
    assert text.index("## 7. Tragedy") < text.index("first") < text.index(rules)
    insert(report, f"{START}\n## 8. Robustness\n\nsecond\n{END}\n")
    text = report.read_text()
    assert "first" not in text and text.count(START) == 1 and text.index("second") < text.index(rules)
    assert text.endswith(f"{rules}\n\nfast\n")


def test_the_q_row_says_it_reads_learns_slowly_on_final_performance_not_rule_5() -> None:
    # Two cells of one (drivers, roads): Q ends below QUICR in the first only.
    cell = {"drivers": 50, "roads": "default", "horizon": 8, "alpha": 0.5, "epsilon": 0.05, "better": True,
            "worse": False, "q_gain_lo": 0.01, "local_falls": True, "local": 0.8, "random": 0.7, "dl": 0.85,
            "quicr_learned": True, "highest": True, "unsettled": False, "local_rule4": 1.0, "dl_rule4": 0.0}
    summary = pd.DataFrame([{**cell, "q": 0.80, "quicr": 0.90}, {**cell, "alpha": 1.0, "q": 0.95, "quicr": 0.90}])
    rows = robustness.claims(summary)
    q_row = rows[rows["claim"].str.startswith("Q ends below QUICR")]
    assert len(q_row) == 1 and q_row["holds in"].iloc[0] == "1 / 2"
    assert q_row["claim"].iloc[0] == ("Q ends below QUICR (mean final: the seed's \"learns slowly\" read on final "
                                      "performance here, not on rule 5's episodes to 90 %; QUICR has learned)")
    assert q_row["fails at"].iloc[0] == "T 8×1; α 1×1; ε 0.05×1"


def test_a_claim_that_quicr_ends_above_needs_it_to_have_learned_and_rule_1_and_rule_4_may_leave_a_cell_open() -> None:
    cell = {"drivers": 50, "roads": "default", "horizon": 8, "epsilon": 0.05, "better": True, "worse": False,
            "q_gain_lo": 0.01, "local_falls": True, "local": 0.8, "random": 0.7, "dl": 0.85, "q": 0.8, "quicr": 0.9,
            "dl_rule4": 0.0}
    summary = pd.DataFrame([
        {**cell, "alpha": 0.1, "quicr_learned": True, "highest": True, "unsettled": False, "local_rule4": 1.0},
        {**cell, "alpha": 0.5, "quicr_learned": False, "highest": False, "unsettled": False, "local_rule4": 0.0},
        {**cell, "alpha": 1.0, "quicr_learned": True, "highest": False, "unsettled": True,
         "local_rule4": float("nan")}])
    rows = robustness.claims(summary).set_index("claim")
    highest = rows.loc[rows.index.str.startswith("QUICR ends highest (")].iloc[0]
    assert highest["holds in"] == "1 / 3" and highest["undecided (rule 1 or rule 4: no verdict)"] == 1
    assert highest["fails at"] == "T 8×1; α 0.5×1; ε 0.05×1"  # the unlearned cell fails; the unsettled one is open
    dl = rows.loc[rows.index.str.startswith("DL ends below QUICR")].iloc[0]
    assert dl["holds in"] == "2 / 3"
    local = rows.loc[rows.index.str.startswith("Local Q rises, then falls (rule 4")].iloc[0]
    assert local["holds in"] == "1 / 3" and local["undecided (rule 1 or rule 4: no verdict)"] == 1
    assert local["in part (rule 4: only the mean falls)"] == "0" and highest["in part (rule 4: only the mean falls)"] == "—"
    # A cell where only the test seeds' mean falls is counted in part, neither holding nor failing.
    partly = robustness.claims(summary.assign(local_rule4=[1.0, 0.5, float("nan")])).set_index("claim")
    local = partly.loc[partly.index.str.startswith("Local Q rises, then falls (rule 4")].iloc[0]
    assert (local["holds in"], local["in part (rule 4: only the mean falls)"], local["fails at"]) == ("1 / 3", "1", "—")


def test_the_scaling_claims_compare_both_sizes_at_the_grids_smallest_budget() -> None:
    # One cell: at its full budget local Q moves 0.70 -> 0.80 (outside ±0.05), at the equal budget 0.74 -> 0.78.
    key = {"roads": "default", "horizon": 8, "alpha": 0.5, "epsilon": 0.05}
    summary = pd.DataFrame([
        {**key, "drivers": 50, "quicr": 0.93, "q": 0.85, "local": 0.70, "quicr_equal": 0.92, "q_equal": 0.80,
         "local_equal": 0.74},
        {**key, "drivers": 500, "quicr": 0.99, "q": 0.75, "local": 0.80, "quicr_equal": 0.99, "q_equal": 0.75,
         "local_equal": 0.78}])
    rows = robustness.scaling_claims(summary).set_index("claim")["holds in"]
    assert rows["Local Q stays within ±0.05 from 50 to 500 drivers"] == "1 / 1"
    assert rows["Q falls from 50 to 500 drivers"] == "1 / 1" and rows["QUICR improves from 50 to 500 drivers"] == "1 / 1"


def test_the_exact_random_level_of_a_cell_exists_where_every_road_is_reachable() -> None:
    # T = 8 on 9 roads reaches every road (one G*); T = 4 does not (G* per episode).
    assert robustness.random_level(50, "default", 4) is None
    # The default cell is the traffic_50 scenario's problem: the learning rules' exact level, 0.691.
    assert robustness.random_level(50, "default", 8) == pytest.approx(rules_study.random_level(50))
    assert robustness.random_level(50, "default", 8) == pytest.approx(0.691, abs=5e-4)
