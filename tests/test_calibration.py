"""The calibrated road utility without SUMO: the fit, the table file, the reward tables and the DP."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quicr_traffic.calibration import (
    TABLE_COLUMNS, fit_speed, isotonic_decreasing, load_calibration, network_digest, underwood_fit,
)
from quicr_traffic.errors import ConfigError
from quicr_traffic.optimum import optimal_allocation
from quicr_traffic.rewards import SCHEME_CODES, driver_rewards, measured_utility, reward_tables, table_utility
from quicr_traffic.road import RoadProblem, RoadSet


def test_isotonic_pools_a_violating_pair_to_its_weighted_mean() -> None:
    # 3 < 5 violates "non-increasing": pooled with weights 1 and 3 -> (3 + 15) / 4 = 4.5.
    np.testing.assert_allclose(isotonic_decreasing([10, 3, 5, 1], [1, 1, 3, 1]), [10, 4.5, 4.5, 1])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 40), st.integers(1, 5)), min_size=1, max_size=30))
def test_isotonic_is_non_increasing_and_keeps_the_weighted_mean(points) -> None:
    y = np.array([p[0] for p in points])
    w = np.array([p[1] for p in points], dtype=float)
    fit = isotonic_decreasing(y, w)
    assert np.all(np.diff(fit) <= 1e-9)
    assert np.sum(fit * w) == pytest.approx(np.sum(y * w), rel=1e-9, abs=1e-9)


def test_fit_speed_tabulates_means_interpolates_gaps_and_holds_the_ends() -> None:
    # Samples at k = 1 (12, 10 -> mean 11), k = 3 (8), k = 4 (2); k = 2 is interpolated.
    fit = fit_speed([1, 1, 3, 4], [12.0, 10.0, 8.0, 2.0], drivers=4)
    np.testing.assert_allclose(fit.speed, [11.0, 11.0, 9.5, 8.0, 2.0, 2.0])
    np.testing.assert_array_equal(fit.samples, [0, 2, 0, 1, 1, 0])
    # R²: residuals (1, -1, 0, 0); total sum of squares about the mean 8 is 16 + 4 + 0 + 36 = 56.
    assert fit.r2 == pytest.approx(1 - 2 / 56)


def test_underwood_fit_recovers_an_exact_exponential() -> None:
    k = np.arange(1, 30)
    v_f, k_c, r2 = underwood_fit(k, 25.0 * np.exp(-k / 12.0))
    assert (v_f, k_c, r2) == pytest.approx((25.0, 12.0, 1.0))


def test_reward_tables_from_a_speed_table_are_w_x_v() -> None:
    speed = np.array([[9.0, 9.0, 6.0, 2.0, 2.0], [20.0, 20.0, 10.0, 5.0, 5.0]])
    utility, share = reward_tables(3, [1.0, 1.0], [2.0, 1.0], speed=speed)
    np.testing.assert_allclose(utility, [[0, 18, 24, 12, 16], [0, 20, 20, 15, 20]])
    np.testing.assert_allclose(share, [[18, 18, 12, 4, 4], [20, 20, 10, 5, 5]])
    assert table_utility([2, 1], utility) == 24 + 20
    with pytest.raises(ConfigError, match="does not cover"):
        reward_tables(4, [1.0, 1.0], [2.0, 1.0], speed=speed)


def test_measured_utility_weights_each_lanes_speed_sum() -> None:
    assert measured_utility([30.0, 12.5], [1.0, 10.0]) == 30.0 + 125.0


def test_a_calibrated_road_set_drives_rewards_and_the_dp_from_one_table() -> None:
    speed = np.array([[9.0, 9.0, 6.0, 2.0, 2.0], [20.0, 20.0, 10.0, 5.0, 5.0]])
    roads = RoadSet((1.0, 1.0), (2.0, 1.0), speed)
    utility, share = roads.tables(3)
    # Allocations of 3 drivers: (0,3)=15, (1,2)=18+20=38, (2,1)=24+20=44, (3,0)=12 -> optimum (2, 1).
    best = optimal_allocation(3, [1.0, 1.0], [2.0, 1.0], speed=speed)
    assert (best.value, best.occupancy.tolist()) == (44.0, [2, 1])
    road = np.array([0, 0, 1])
    k = np.array([2, 1])
    # QUICR: f_j(k_j) - f_j(k_j - 1): road 0 -> 24 - 18, road 1 -> 20 - 0.
    np.testing.assert_allclose(driver_rewards(SCHEME_CODES["quicr"], road, road, k, utility, share), [6, 6, 20])
    np.testing.assert_allclose(driver_rewards(SCHEME_CODES["per_driver"], road, road, k, utility, share), [12, 12, 20])
    assert roads.utility(np.array([[2, 1], [3, 0]])).tolist() == [44.0, 12.0]
    with pytest.raises(ConfigError, match="covers counts 0..4"):
        RoadProblem(roads, drivers=3 + 1)


def test_road_set_refuses_a_bad_speed_table() -> None:
    with pytest.raises(ConfigError, match="shape"):
        RoadSet((1.0, 1.0), (1.0, 1.0), ((1.0, 2.0),))
    with pytest.raises(ConfigError, match=">= 0"):
        RoadSet((1.0,), (1.0,), ((1.0, -2.0),))


def write_table(path: Path, drivers: int = 3, lanes: int = 2, digest: str = "abc", drop: str | None = None) -> Path:
    rows = [
        {"drivers": drivers, "lane": j, "k": k, "speed": 10.0 - k, "speed_mean": 10.0 - k, "samples": 1, "r2": 0.9,
         "sumo_version": "SUMO 1.28.0", "network": "ring.net.xml", "network_digest": digest, "seeds": "1 2",
         "horizon": 8, "decision_interval": 10.0, "step_length": 1.0, "imperfection": 0.5, "overtake_right": False}
        for j in range(lanes) for k in range(drivers + 2)
    ]
    table = pd.DataFrame(rows, columns=list(TABLE_COLUMNS))
    if drop:
        table = table.drop(columns=[drop])
    table.to_csv(path, index=False)
    return path


def test_a_table_file_round_trips_and_checks_lanes_drivers_and_network(tmp_path: Path) -> None:
    cal = load_calibration(write_table(tmp_path / "cal.csv"))
    assert (cal.lanes, cal.drivers, cal.sumo_version, cal.seeds) == (2, (3,), "SUMO 1.28.0", "1 2")
    np.testing.assert_allclose(cal.speed_table(3), [[10, 9, 8, 7, 6]] * 2)
    cal.check(2, (3,), {3: "abc"})
    with pytest.raises(ConfigError, match="has 2 lanes, the scenario 9 roads"):
        cal.check(9, (3,))
    with pytest.raises(ConfigError, match=r"covers drivers \[3\], not \[50\]"):
        cal.check(2, (3, 50))
    with pytest.raises(ConfigError, match="measured on network 'ring.net.xml'"):
        cal.check(2, (3,), {3: "other"})
    assert cal.timing == (8, 10.0, 1.0)
    cal.check(2, (3,), timing=(8, 10.0, 1.0))
    with pytest.raises(ConfigError, match=r"measured over 8 decision interval\(s\) of 10 s \(step 1 s\), the scenario "
                                          r"runs 1 of 60 s \(step 1 s\); calibrate this scenario"):
        cal.check(2, (3,), timing=(1, 60.0, 1.0))


def test_a_table_records_how_the_vehicles_drove_and_a_scenario_driving_otherwise_is_refused(tmp_path: Path) -> None:
    cal = load_calibration(write_table(tmp_path / "cal.csv"))
    assert cal.driving == (0.5, False)
    cal.check(2, (3,), driving=(0.5, False))
    with pytest.raises(ConfigError, match=r"measured with imperfection 0.5, overtake_right false; the scenario has "
                                          r"0, true; calibrate this scenario"):
        cal.check(2, (3,), driving=(0.0, True))
    # A table written before the columns existed is read, and not checked for them.
    old = load_calibration(write_table(tmp_path / "old.csv", drop="imperfection"))
    assert old.driving is None
    old.check(2, (3,), driving=(0.0, True))


@pytest.mark.parametrize(
    "make, needle",
    [
        (lambda p: p, "not found"),
        (lambda p: (write_table(p), p.write_text(p.read_text().replace(",0.5,False", ",0.5,maybe", 1)), p)[2],
         "columns imperfection and overtake_right must hold one value each"),
        (lambda p: (p.write_text("a,b\n1,2\n"), p)[1], "lacks the column"),
        (lambda p: write_table(p, drop="network_digest"), "lacks the column(s) ['network_digest']"),
        (lambda p: (write_table(p), p.write_text(p.read_text().replace(",8,10.0,1.0", ",8,60.0,1.0", 1)), p)[2],
         "must hold one timing"),
        (lambda p: (write_table(p), p.write_text(p.read_text().replace(",7.0,", ",x,", 1)), p)[2], "finite speeds"),
        (lambda p: (write_table(p), p.write_text("\n".join(p.read_text().splitlines()[:-1]) + "\n"), p)[2], "one row per lane"),
        (lambda p: (write_table(p), p.write_text(p.read_text().replace("3,1,4,", "3,1,9,")), p)[2], "k in 0..drivers + 1"),
    ],
)
def test_bad_table_files_give_one_line_errors(tmp_path: Path, make, needle: str) -> None:
    path = make(tmp_path / "cal.csv")
    with pytest.raises(ConfigError) as info:
        load_calibration(path)
    assert needle in str(info.value)
    assert "\n" not in str(info.value)


def test_network_digest_ignores_netconverts_build_comment(tmp_path: Path) -> None:
    a, b = tmp_path / "a.net.xml", tmp_path / "b.net.xml"
    a.write_text("<!-- generated on 2026-01-01 -->\n<net/>\n")
    b.write_text("<!-- generated on 2027-05-05 -->\n<net/>\n")
    assert network_digest(a) == network_digest(b)
    b.write_text("<!-- generated on 2027-05-05 -->\n<net x='1'/>\n")
    assert network_digest(a) != network_digest(b)


def test_the_abstract_model_runs_on_a_calibrated_table_with_both_engines(tmp_path: Path) -> None:
    from quicr_traffic import scenario as scenario_io
    from quicr_traffic.tasks import Task
    from quicr_traffic.experiment import execute_task

    write_table(tmp_path / "cal.csv")  # v(k) = 10 - k on both lanes, 3 drivers
    text = ('model = "abstract"\n[roads]\nweight = [2, 1]\ncapacity = [1, 1]\nutility = "calibrated"\n'
            'calibration = "cal.csv"\n[drivers]\ncount = 3\n[episode]\nhorizon = 2\n'
            '[learning]\nalgorithms = ["quicr"]\nepisodes = 40\nseeds = 2\nengine = "{engine}"\n')
    frames = []
    for engine in ("numba", "numpy"):
        s = scenario_io.loads(text.replace("{engine}", engine), source=tmp_path / "s.toml")
        frames.append(pd.concat(execute_task(Task(scenario_io.to_toml(s), "quicr", 3, (0, 1))).tables.values()))
    pd.testing.assert_frame_equal(frames[0], frames[1])
    # f = w k (10 - k): (3, 0) -> 2*3*7 = 42 beats (2, 1) -> 32 + 9 = 41, (1, 2) -> 34, (0, 3) -> 21.
    assert (frames[0]["optimum"] == 42.0).all()
    k = frames[0][["k_0", "k_1"]].to_numpy()
    np.testing.assert_array_equal(frames[0]["global_reward"], 2 * k[:, 0] * (10 - k[:, 0]) + k[:, 1] * (10 - k[:, 1]))


def test_a_shipped_table_is_written_package_name_and_a_users_relative_to_the_results_folder(tmp_path: Path) -> None:
    from quicr_traffic import scenario as scenario_io

    ring = scenario_io.builtin("sumo_ring_scaling")
    assert ring.roads.calibration == "package:ring9_calibration.csv"
    assert ring.roads.calibration_path() == scenario_io.packaged_networks() / "ring9_calibration.csv"
    assert 'calibration = "package:ring9_calibration.csv"' in scenario_io.to_toml(ring, relative_to=tmp_path)

    (tmp_path / "tables").mkdir()
    write_table(tmp_path / "tables" / "cal.csv")
    text = ('model = "abstract"\n[roads]\nweight = [2, 1]\ncapacity = [1, 1]\nutility = "calibrated"\n'
            'calibration = "tables/cal.csv"\n[drivers]\ncount = 3\n[episode]\nhorizon = 2\n')
    s = scenario_io.loads(text, source=tmp_path / "s.toml")
    assert s.roads.calibration == str((tmp_path / "tables" / "cal.csv").resolve())
    results = tmp_path / "results"
    results.mkdir()
    config = scenario_io.to_toml(s, relative_to=results)
    assert 'calibration = "../tables/cal.csv"' in config
    # Read back from the results folder, it names the same file, and the digest is the same.
    again = scenario_io.loads(config, source=results / "config.toml")
    assert again.roads.calibration_path() == s.roads.calibration_path()
    assert again.digest() == s.digest()


def test_a_sumo_scenario_refuses_a_table_measured_in_another_timing(tmp_path: Path) -> None:
    from quicr_traffic import scenario as scenario_io
    from quicr_traffic.errors import ScenarioError

    # The multi-step ring's table (8 intervals of 10 s) for the single-step timing (one of 60 s).
    (path,) = [p for p in scenario_io.builtin_paths() if p.stem == "sumo_ring_single"]
    text = path.read_text().replace("ring9_single_calibration.csv", "ring9_n50_calibration.csv")
    with pytest.raises(ScenarioError, match=r"measured over 8 decision interval\(s\) of 10 s \(step 1 s\), the "
                                            r"scenario runs 1 of 60 s"):
        scenario_io.loads(text, source=path)


def test_the_shipped_50_driver_table_holds_the_scaling_tables_50_driver_rows() -> None:
    # Both are quicr-traffic calibrate runs (sumo_ring, sumo_ring_scaling) with the same seeds and
    # timing; a driver count's episodes depend only on the run seed and that count.
    from quicr_traffic import scenario as scenario_io

    folder = scenario_io.packaged_networks()
    n50, every = load_calibration(folder / "ring9_n50_calibration.csv"), load_calibration(folder / "ring9_calibration.csv")
    assert n50.drivers == (50,) and 50 in every.drivers
    np.testing.assert_array_equal(n50.speed_table(50), every.speed_table(50))
    assert n50.digests[50] == every.digests[50] and n50.timing == (8, 10.0, 1.0)


def test_a_table_without_timing_columns_is_read_and_not_checked_for_timing(tmp_path: Path) -> None:
    path = write_table(tmp_path / "cal.csv")
    pd.read_csv(path).drop(columns=["horizon", "decision_interval", "step_length"]).to_csv(path, index=False)
    cal = load_calibration(path)
    assert cal.timing is None
    cal.check(2, (3,), {3: "abc"}, timing=(1, 60.0, 1.0))
    np.testing.assert_allclose(cal.speed_table(3), [[10, 9, 8, 7, 6]] * 2)


def test_the_fit_is_scipys_isotonic_regression_and_moves_no_optimum_of_the_shipped_tables() -> None:
    from scipy.optimize import isotonic_regression

    from quicr_traffic import scenario as scenario_io

    rng = np.random.default_rng(3)
    for _ in range(50):
        y, w = -rng.normal(size=20).cumsum(), rng.integers(1, 5, 20).astype(float)
        np.testing.assert_array_equal(isotonic_decreasing(y, w), isotonic_regression(y, weights=w, increasing=False).x)
    # Refit every shipped table from its per-k means and sample counts: the speeds agree to rounding
    # (the tables were fitted by a hand-written pool-adjacent-violators), and every optimum stays.
    checked = 0
    for path in sorted(scenario_io.packaged_networks().glob("*_calibration.csv")):
        table = pd.read_csv(path)
        for n, rows in table.groupby("drivers"):
            shipped, refit = [], []
            for _, lane in rows.groupby("lane"):
                measured = lane[lane["samples"] > 0]
                fitted = isotonic_decreasing(measured["speed_mean"], measured["samples"])
                refit.append(np.interp(lane["k"], measured["k"], fitted))
                shipped.append(lane["speed"].to_numpy())
            np.testing.assert_allclose(refit, shipped, rtol=0, atol=1e-13)
            m = len(shipped)
            a = optimal_allocation(int(n), np.ones(m), np.ones(m), speed=np.array(shipped))
            b = optimal_allocation(int(n), np.ones(m), np.ones(m), speed=np.array(refit))
            assert a.occupancy.tolist() == b.occupancy.tolist()
            checked += 1
    assert checked >= 9
