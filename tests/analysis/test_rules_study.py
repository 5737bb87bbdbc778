"""The rules study: its trend rule by hand, its gated readings, the lambda limits, and the quick section."""

from __future__ import annotations

import ast
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from analysis import rules_study, verdicts
from analysis.rules_study import (
    END,
    LAMBDAS,
    ONE_STEP,
    QUICK,
    RULE_ORDER,
    SCHEMES,
    START,
    SWEEP_RULES,
    Budget,
    insert,
    load,
    problem_for,
    random_level,
    report_section,
    save,
    shown,
    trend,
    write_section,
)
from quicr_traffic.learners import train
from quicr_traffic.stats import PairedComparison

# --------------------------------------------------------------------------- the trend rule, by hand

LAMS = (0.0, 0.5, 1.0)  # centred (-0.5, 0, 0.5): a seed's slope is (v[2] - v[0]) / 1


def test_a_steady_fall_over_six_seeds_shrinks() -> None:
    # Every seed falls by 1 per half unit of lambda: slope -2 each. Six equal slopes: the exact
    # sign-flip p is 2 / 2^6 = 0.03125 (only the all-same sign vectors are as extreme), CI [-2, -2].
    values = np.array([[3.0 + k, 2.0 + k, 1.0 + k] for k in range(6)])
    t = trend(values, LAMS)
    assert t.slope == pytest.approx(-2.0) and t.ci == pytest.approx((-2.0, -2.0))
    assert t.p_value == pytest.approx(2 / 64)
    assert (t.direction, t.monotone, t.largest) == ("shrinks", True, 0.0)
    assert t.means == pytest.approx((5.5, 4.5, 3.5))
    assert t.text().startswith("shrinks (slope -2.000 per unit λ")


def test_the_mirror_grows_and_five_seeds_are_too_few() -> None:
    values = -np.array([[3.0 + k, 2.0 + k, 1.0 + k] for k in range(6)])
    t = trend(values, LAMS)
    assert (t.direction, t.largest) == ("grows", 1.0)
    # Five equal slopes: p = 2 / 32 = 0.0625 >= 0.05, so no trend is shown although the CI is [2, 2].
    five = trend(values[:5], LAMS)
    assert five.p_value == pytest.approx(2 / 32) and five.ci == pytest.approx((2.0, 2.0))
    assert five.direction == "flat" and five.text().startswith("flat (no trend shown)")


def test_opposite_slopes_are_flat_and_a_peak_is_not_monotone() -> None:
    # Seeds alternate slopes +1 and -1: mean 0, p = 1.
    flat = trend(np.array([[0.0, 0.0, s] for s in (1.0, -1.0) * 3]), LAMS)
    assert flat.slope == pytest.approx(0.0) and flat.p_value == 1.0 and flat.direction == "flat"
    # 1, 3, 2 on every seed: slope (2 - 1) / 1 = +1, so it grows, but the means peak at lambda = 0.5.
    peak = trend(np.array([[1.0 + k, 3.0 + k, 2.0 + k] for k in range(6)]), LAMS)
    assert peak.slope == pytest.approx(1.0) and peak.direction == "grows"
    assert (peak.monotone, peak.largest) == (False, 0.5) and "not monotone" in peak.text()


def test_uneven_lambdas_use_least_squares() -> None:
    # lambdas 0, 0.5, 0.9, 1: centred -0.6, -0.1, 0.3, 0.4, sum of squares 0.62. Values 0, 0, 0, 0.62 -> slope 0.4.
    t = trend(np.array([[0.0, 0.0, 0.0, 0.62]] * 2), LAMBDAS)
    assert t.slope == pytest.approx(0.4)
    with pytest.raises(ValueError):
        trend(np.zeros((3, 2)), LAMS)
    with pytest.raises(ValueError):
        trend(np.zeros((3, 3)), (0.0, 1.0, 0.5))


def test_shown_needs_the_ci_and_the_p() -> None:
    def pc(lo: float, hi: float, p: float) -> PairedComparison:
        return PairedComparison(n=10, mean_a=0.0, mean_b=0.0, difference=(lo + hi) / 2, ci=(lo, hi), p_value=p)

    assert shown(pc(0.01, 0.03, 0.002)) == "above"
    assert shown(pc(-0.03, -0.01, 0.002)) == "below"
    assert shown(pc(-0.01, 0.03, 0.002)) == "tie"
    assert shown(pc(0.01, 0.03, 0.5)) == "tie"  # two seeds: CI above 0, yet p = 0.5


# --------------------------------------------------------------------------- the lambda limits


def small_run(problem, scheme: str, config):
    """20 episodes of 2 trials on the numpy reference, with greedy evaluations (so that ``_digest`` applies)."""
    return train(problem, scheme, 20, seed=0, trials=2, config=config, engine="numpy", eval_every=10, eval_episodes=2)


@pytest.mark.parametrize("trace_rule", SWEEP_RULES)
def test_lambda_zero_is_the_one_step_rule_bit_for_bit_on_the_study_problem(trace_rule: str) -> None:
    problem, base = problem_for(50)
    runs = [small_run(problem, "dl", replace(base, rule=r, lam=lam))
            for r, lam in ((trace_rule, 0.0), (ONE_STEP[trace_rule], base.lam))]
    assert np.array_equal(runs[0].q, runs[1].q) and np.array_equal(runs[0].occupancy, runs[1].occupancy)
    assert rules_study._digest(runs[0]) == rules_study._digest(runs[1])


def test_lambda_one_sarsa_is_monte_carlo_to_rounding_not_to_the_bit() -> None:
    # The same update in exact arithmetic, summed in other float orders: over 20 episodes the
    # drivers take the same actions, and the tables differ by rounding only (about 1e-16), not 0.
    problem, base = problem_for(50)
    sarsa1, mc = (small_run(problem, "quicr", replace(base, rule=r, lam=1.0))
                  for r in ("td_lambda", "monte_carlo"))
    assert np.array_equal(sarsa1.occupancy, mc.occupancy)
    assert 0.0 < np.abs(sarsa1.q - mc.q).max() < 1e-12


# --------------------------------------------------------------------------- gated readings, on made-up results

# Rule 1 asks for 10 seeds and the full 2000 episodes; made-up curves cost nothing.
SYNTHETIC = Budget(runs={50: (10, 2000)}, eval_points=2, eval_episodes=2, engine="numpy", sweep=(50,))


def synthetic(dl_gap: dict[float, float], mc_gap: float, local_greedy_drop: float) -> dict:
    """Results with QUICR 0.9 everywhere, DL ``0.9 - gap`` (Sarsa(0) at lambda 0's gap, Monte Carlo at ``mc_gap``)."""
    seeds, episodes = SYNTHETIC.runs[50]
    noise = np.linspace(-0.001, 0.001, seeds)
    out: dict = {k: {} for k in ("final", "greedy", "curves", "digests", "sweep_final", "sweep_greedy",
                                 "sweep_curves", "sweep_digests")}
    gaps = {"q": 0.1, "local": 0.2}
    for rule in RULE_ORDER:
        gap = {"sarsa": dl_gap[0.0], "monte_carlo": mc_gap, "q": 0.15}.get(rule, dl_gap[0.9])
        for scheme in SCHEMES:
            v = 0.9 - {"quicr": 0.0, "dl": gap, **gaps}[scheme] + (noise if scheme != "quicr" else 0 * noise)
            out["final"][50, rule, scheme] = v
            out["greedy"][50, rule, scheme] = v - (local_greedy_drop + noise if scheme == "local" else 0.0)
            out["curves"][50, rule, scheme] = np.full(episodes, v.mean())
            out["digests"][50, rule, scheme] = f"{rule}-{scheme}"
    for rule in SWEEP_RULES:
        for lam in LAMBDAS:
            for scheme in SCHEMES:
                v = 0.9 - {"quicr": 0.0, "dl": dl_gap[lam], **gaps}[scheme] + (0 * noise if scheme == "quicr" else noise)
                out["sweep_final"][50, rule, lam, scheme] = v
                out["sweep_greedy"][50, rule, lam, scheme] = v
                out["sweep_curves"][50, rule, lam, scheme] = np.full(episodes, v.mean())
                out["sweep_digests"][50, rule, lam, scheme] = (f"{ONE_STEP[rule]}-{scheme}" if lam == 0.0
                                                               else f"{rule}-{lam}-{scheme}")
    out["seconds"], out["sweep_seconds"] = {50: 1.0}, {50: 1.0}
    return out


def test_a_gap_that_shrinks_with_lambda_reads_as_the_mechanism(tmp_path: Path) -> None:
    results = synthetic({0.0: 0.10, 0.5: 0.08, 0.9: 0.06, 1.0: 0.05}, mc_gap=0.05, local_greedy_drop=0.1)
    section = write_section(results, SYNTHETIC, tmp_path, quick=False)
    assert "over DL, shrinks (slope" in section
    for rule in ("Sarsa(λ)", "Watkins Q(λ)"):
        row = next(line for line in section.splitlines() if line.startswith(f"| 50 | {rule} | {rules_study.MECHANISM}"))
        assert row.endswith("| **consistent** |")
    # The mechanism's rows form a claim table, which the report's verdict table gathers.
    from analysis import verdicts
    gathered = [c for c in verdicts.claims(section) if c.claim.startswith(rules_study.MECHANISM)]
    assert len(gathered) == 2 and {c.verdict for c in gathered} == {"**consistent**"}
    assert "largest at λ = 0, significantly above every other λ" in section
    assert "larger under Sarsa(0) than under Monte Carlo" in section and "The two contrasts agree." in section
    # Ten equal paired differences: p = 2 / 2^10, far from borderline.
    assert "Borderline" not in section
    # lambda = 0 digests equal the one-step runs' here, by construction.
    assert "8 of 8 (rule, scheme) runs reproduce their one-step rule" in section
    # Local's greedy play is below its epsilon-greedy play everywhere: the reading is printed, as a conjecture.
    assert "Conjecture (this report's, not tested here): its selfish policy crowds the drivers" in section
    assert (tmp_path / rules_study.LAMBDA_FIGURE).stat().st_size > 10_000


def test_a_lead_that_peaks_past_lambda_zero_contradicts_the_mechanism(tmp_path: Path) -> None:
    # The ends and the slope favour the mechanism, but lambda = 0.5 beats lambda = 0 significantly (the full study's
    # pattern): one prediction contradicted fails it, whatever the other two show.
    results = synthetic({0.0: 0.10, 0.5: 0.11, 0.9: 0.06, 1.0: 0.06}, mc_gap=0.06, local_greedy_drop=0.0)
    section = write_section(results, SYNTHETIC, tmp_path, quick=False)
    row = next(line for line in section.splitlines() if line.startswith(f"| 50 | Sarsa(λ) | {rules_study.MECHANISM}"))
    assert row.endswith("| **not consistent** |")
    assert "largest at λ = 0.5, not at λ = 0" in section and "significantly larger than at λ = 0 at λ = 0.5" in section
    assert "larger at the sweep's Sarsa(λ = 0) than at its λ = 1" in section and "The two contrasts agree." in section
    # The not consistent word rests on the test against the prediction (λ = 0.5 above λ = 0), so the verdict
    # table's multiplicity count reads its p, as it reads every section's tests against a sentence.
    claim = next(c for c in verdicts.claims("### 9. Rules\n\n" + section) if c.word == "not consistent"
                 and "Sarsa" in c.claim)
    peak = next(part for part in claim.evidence.split(";") if "not at λ = 0" in part)
    assert "by rule 2: contradicted" in peak and claim.against_p_values
    assert claim.rests_on == min(claim.against_p_values) < 0.05


def test_a_gap_that_grows_with_lambda_reads_against_it(tmp_path: Path) -> None:
    results = synthetic({0.0: 0.05, 0.5: 0.06, 0.9: 0.08, 1.0: 0.10}, mc_gap=0.10, local_greedy_drop=0.0)
    section = write_section(results, SYNTHETIC, tmp_path, quick=False)
    assert "over DL, grows (slope" in section
    mechanism = [line for line in section.splitlines() if rules_study.MECHANISM in line]
    assert len(mechanism) == 2 and all(line.endswith("| **not consistent** |") for line in mechanism)
    assert "smaller under Sarsa(0) than under Monte Carlo" in section and "The two contrasts agree." in section
    assert "largest at λ = 1, not at λ = 0" in section
    assert "Conjecture" not in section  # nothing to conjecture about: local's greedy play is not worse


def test_the_module_draws_through_the_canvas() -> None:
    tree = ast.parse(Path(rules_study.__file__).read_text(encoding="utf-8"))
    imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
    imported |= {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.module}
    assert "matplotlib.pyplot" not in imported and "analysis.canvas" in imported


# --------------------------------------------------------------------------- the quick section


def test_quick_section_runs_and_reports_every_rule_scheme_and_lambda(tmp_path: Path) -> None:
    section = report_section(tmp_path, quick=True, workers=None)
    assert section.startswith(START) and section.rstrip().endswith(END)
    assert "Quick budget" in section and "sign-flip p" in section and "n = 2" in section
    for label in ("TD(0) Q", "Sarsa(0)", "Watkins Q(λ)", "Sarsa(λ)", "Monte Carlo", "QUICR", "DL", "local",
                  "λ = 0.5", "trend in λ", "Sarsa(0) − Monte Carlo"):
        assert label in section
    # Two seeds cannot reach p < 0.05, so no trend or contrast is shown, and the section says so.
    assert "shrinks (slope" not in section and "grows (slope" not in section
    assert "QUICR − DL under one-step bootstrapping against none: not distinguishable under Sarsa(0)" in section
    assert "**no verdict** (rule 1: 2 seeds × 60 episodes)" in section
    for name in (rules_study.FIGURE, rules_study.LAMBDA_FIGURE):
        assert (tmp_path / "figures" / name).stat().st_size > 10_000
    # The per-seed values are kept and reload as they were written.
    results = load(tmp_path / "data" / "rules" / "quick.npz")
    assert len(results["final"]) == len(QUICK.runs) * len(RULE_ORDER) * len(SCHEMES)
    for (n, rule, scheme), v in results["final"].items():
        seeds, _ = QUICK.runs[n]
        assert v.shape == (seeds,) and np.all((v > 0) & (v <= 1.0 + 1e-12))
        assert results["greedy"][n, rule, scheme].shape == (seeds,)
    _, base = problem_for(50)
    assert len(results["sweep_final"]) == len(QUICK.sweep) * len(SWEEP_RULES) * len(LAMBDAS) * len(SCHEMES)
    for rule in SWEEP_RULES:
        for scheme in SCHEMES:
            # The main study's lambda is reused; lambda = 0 reproduces the one-step rule's run bit for bit.
            assert np.array_equal(results["sweep_final"][50, rule, base.lam, scheme], results["final"][50, rule, scheme])
            assert results["sweep_digests"][50, rule, 0.0, scheme] == results["digests"][50, ONE_STEP[rule], scheme]
            assert np.array_equal(results["sweep_curves"][50, rule, 0.0, scheme],
                                  results["curves"][50, ONE_STEP[rule], scheme])
    assert "8 of 8 (rule, scheme) runs reproduce their one-step rule" in section


def test_save_and_load_round_trip(tmp_path: Path) -> None:
    results = {"final": {(50, "q", "quicr"): np.array([0.9, 0.8])}, "greedy": {(50, "q", "quicr"): np.array([1.0, 0.7])},
               "curves": {(50, "q", "quicr"): np.arange(4.0)}, "digests": {(50, "q", "quicr"): "ab12"},
               "seconds": {50: 1.5}, "sweep_final": {(50, "td_lambda", 0.5, "dl"): np.array([0.1, 0.2])},
               "sweep_digests": {(50, "td_lambda", 0.5, "dl"): "cd34"}, "sweep_seconds": {50: 2.5}}
    save(results, tmp_path / "r.npz")
    back = load(tmp_path / "r.npz")
    assert back["seconds"] == {50: 1.5} and back["sweep_seconds"] == {50: 2.5}
    for kind in ("final", "greedy", "curves"):
        assert np.array_equal(back[kind][50, "q", "quicr"], results[kind][50, "q", "quicr"])
    assert back["digests"] == {(50, "q", "quicr"): "ab12"}
    assert np.array_equal(back["sweep_final"][50, "td_lambda", 0.5, "dl"], [0.1, 0.2])
    assert back["sweep_digests"] == {(50, "td_lambda", 0.5, "dl"): "cd34"}


def test_insert_goes_before_appendix_a_then_replaces(tmp_path: Path) -> None:
    from analysis.outline import title

    appendix = title("benchmarks", "Performance")
    report = tmp_path / "REPORT.md"
    report.write_text(f"# R\n\n## 8. Robustness\n\ntext\n\n{appendix}\n\nfast\n")
    insert(report, f"{START}\n## 9. Rules\n\nfirst\n{END}\n")
    text = report.read_text()
    assert text.index("## 8. Robustness") < text.index("first") < text.index(appendix)
    insert(report, f"{START}\n## 9. Rules\n\nsecond\n{END}\n")
    text = report.read_text()
    assert "first" not in text and text.count(START) == 1 and text.index("second") < text.index(appendix)
    assert text.endswith(f"{appendix}\n\nfast\n")


def test_the_advantage_needs_quicr_to_have_learned_and_rule_1_withholds_an_unsettled_one(tmp_path: Path) -> None:
    results = synthetic({0.0: 0.10, 0.5: 0.08, 0.9: 0.06, 1.0: 0.05}, mc_gap=0.05, local_greedy_drop=0.1)
    # Every run settled at its final by half the budget.
    results["half"] = dict(results["final"])
    results["sweep_half"] = dict(results["sweep_final"])
    section = write_section(results, SYNTHETIC, tmp_path, quick=False)
    row = next(line for line in section.splitlines() if line.startswith("| 50 | TD(0) Q | +0.100"))
    assert row.endswith("final − the exact random level 0.691: +0.209 [+0.209, +0.209], p = 0.002, n = 10 (learned) "
                        "| holds |")
    assert "**Rule 1's budget test**" in section and "0 of 20 (rule, scheme) pairs still rising" in section

    def shifted(to: float) -> dict:
        """The results with every scheme's finals under TD(0) Q at 50 drivers moved so that QUICR's mean is ``to``
        (the mean differences kept), QUICR's seeds spread by ±0.01 around it."""
        by = to - results["final"][50, "q", "quicr"].mean()
        spread = 0.01 * (-1.0) ** np.arange(10)
        final = {k: v + by + (spread if k == (50, "q", "quicr") else 0) if k[:2] == (50, "q") else v
                 for k, v in results["final"].items()}
        return {**results, "final": final, "half": dict(final)}

    # QUICR that ends at the random level: its learned test cannot decide.
    row = next(line for line in write_section(shifted(random_level(50)), SYNTHETIC, tmp_path, quick=False).splitlines()
               if line.startswith("| 50 | TD(0) Q | +0.100"))
    assert row.endswith("(cannot decide) | **no verdict** (degenerate: QUICR's learned test cannot decide) |")
    # QUICR that ends 0.05 below it has not learned: the advantage is not shown, whatever the differences.
    row = next(line for line in write_section(shifted(random_level(50) - 0.05), SYNTHETIC, tmp_path,
                                              quick=False).splitlines()
               if line.startswith("| 50 | TD(0) Q | +0.100"))
    assert row.endswith("(not learned: below) | not shown: QUICR has not learned |")
    # Global Q still rising by +0.2 under TD(0): with that gain once more it would end above QUICR (0.8 + 0.2).
    results["half"] = {**results["half"], (50, "q", "q"): results["final"][50, "q", "q"] - 0.2}
    section = write_section(results, SYNTHETIC, tmp_path, quick=False)
    row = next(line for line in section.splitlines() if line.startswith("| 50 | TD(0) Q | +0.100"))
    assert "rule 1 (budget): not settled, q still rising" in row and row.endswith("| **no verdict** |")
    assert "1 of 20 (rule, scheme) pairs still rising: global Q under TD(0) Q" in section


def test_a_lead_that_is_shown_in_part_and_contradicted_nowhere_is_partly_consistent(tmp_path: Path) -> None:
    # The ends and the slope favour the mechanism; lambda = 0 ties lambda = 0.5, so "largest at 0" is not shown, and
    # no lambda > 0 is significantly above it: nothing contradicts it.
    results = synthetic({0.0: 0.10, 0.5: 0.10, 0.9: 0.07, 1.0: 0.06}, mc_gap=0.06, local_greedy_drop=0.0)
    section = write_section(results, SYNTHETIC, tmp_path, quick=False)
    row = next(line for line in section.splitlines() if line.startswith(f"| 50 | Sarsa(λ) | {rules_study.MECHANISM}"))
    assert row.endswith("| **partly consistent** |")
    assert "significantly larger than at λ = 0" not in row
