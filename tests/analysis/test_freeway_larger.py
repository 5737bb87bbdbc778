"""The freeway study's 500-driver part: its scenario, its calibration and its text, on hand-made runs."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis import freeway_larger as fl
from analysis.freeway_runs import Budget


def test_the_500_driver_scenario_is_the_shipped_file_on_its_own_calibration_and_the_measured_model_optimum():
    s = fl.scenario_for("measured", Budget(seeds=2, episodes=150))
    assert s.drivers.count == (500,)
    assert s.roads.calibration == "package:freeway3_n500_neighbours.csv"
    assert (s.options.normaliser, s.options.rewards) == ("model-optimum", "measured")
    assert s.learning.algorithms == ("quicr", "q") and (s.learning.seeds, s.learning.episodes) == (2, 150)
    # Its network is the 500-driver loop, and the model reads the 500-driver table.
    assert s.options.config(500).network.name == "freeway3_n500.net.xml"
    assert s.problem(500).roads.neighbours is not None


def test_the_shipped_calibration_records_the_fit_its_cross_validation_chose():
    summary = fl.calibration_summary()
    from quicr_traffic.paths import resolve

    fit = pd.read_csv(resolve(fl.CALIBRATION).with_name("freeway3_n500_neighbours-fit.csv"))
    chosen = fit[fit["chosen"]].iloc[0]
    assert (summary["reach"], summary["bandwidth"]) == (int(chosen["reach"]), float(chosen["bandwidth"]))
    # The chosen reach has the smallest error of its row, and the errors quoted are each reach's best.
    assert summary["errors"][summary["reach"]] == (float(chosen["bandwidth"]), float(chosen["cv_rmse"]))
    assert all(rmse == fit.loc[fit["reach"] == r, "cv_rmse"].min() for r, (_, rmse) in summary["errors"].items())


class _Optimum:
    occupancy = np.array([199, 162, 139])
    value = 9000.0


def _learning(values: dict[str, float], allocation=(199, 162, 139)) -> dict:
    rows = [{"model": "sumo", "algorithm": a, "drivers": 500, "seed": seed, "episode": e, "performance": 0.9,
             "measured_utility": v * 8000.0, "measured_optimum": 8800.0, "throughput": v * 8000.0 * 3.6,
             "mean_speed": 10.0, "k_0": allocation[0], "k_1": allocation[1], "k_2": allocation[2]}
            for a, v in values.items() for seed in (0, 1) for e in range(10)]
    return {"model": (pd.DataFrame(rows), None, {"learning_s": 600.0})}


def test_scores_are_divided_by_the_optimum_measured_here_and_nothing_is_a_verdict():
    judged = {"optimum_measured": 8000.0, "model_optimum": _Optimum(), "selfish": np.array([0, 250, 250]),
              "selfish_measured": 5600.0, "selfish_model": 6300.0, "seeds": 12, "seconds_per_allocation": 14.0,
              "placed": {(199, 162, 139): 8400.0, (37, 224, 239): 6000.0, (0, 250, 250): 5600.0},
              "modelled": {(199, 162, 139): 8600.0, (37, 224, 239): 6300.0, (0, 250, 250): 5500.0}}
    learning = _learning({"quicr": 0.95, "q": 0.9})
    finals = fl.final_rows(learning, judged).set_index(["algorithm", "seed"])
    # 0.95 x 8000 / 8000 in the episodes (the runs' own 4-seed normaliser, 8800, is not used);
    # placed afresh 8400 / 8000.
    assert np.isclose(finals.loc[("quicr", 0), "sumo"], 0.95)
    assert np.isclose(finals.loc[("q", 1), "placed"], 1.05)
    text = "\n".join(fl.section_lines(learning, judged, Budget(2, 10), fl.calibration_summary(), {"model": {"learning_s": 600.0}}))
    assert "**nothing here is a verdict**" in text
    assert "**0.700** of the measured model optimum" in text  # 5600 / 8000
    assert "(the model says 0.700)" in text  # 6300 / 9000
    assert "| the model | quicr | 2 | 0.950 ± 0.000 | 1.050 ± 0.000 | 0.900 | 27360 | 199/162/139, 199/162/139 |" in text
    assert "10 min of wall time" in text and "took 14 s here" in text


def test_the_models_agreement_with_sumo_is_computed_from_the_placed_allocations():
    from analysis.freeway_runs import model_agreement

    judged = {"placed": {(1, 2): 100.0, (2, 1): 200.0, (0, 3): 400.0},
              "modelled": {(1, 2): 110.0, (2, 1): 190.0, (0, 3): 400.0}}
    got = model_agreement(judged)
    assert got["n"] == 3
    assert got["mae"] == pytest.approx((0.1 + 0.05 + 0.0) / 3)
    assert got["r"] == pytest.approx(np.corrcoef([110, 190, 400], [100, 200, 400])[0, 1])
