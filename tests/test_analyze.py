"""``quicr-traffic analyze DIR``: occupancy against capacity, each reward game's equilibria, alignment."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from quicr_traffic import scenario as sio
from quicr_traffic.analyze import analyze
from quicr_traffic.equilibrium import equilibria_from_random_starts
from quicr_traffic.errors import ScenarioError
from quicr_traffic.optimum import optimal_allocation
from quicr_traffic.rewards import SCHEMES
from quicr_traffic.study import run_study
from tests.test_cli import assert_ok, assert_user_error, cli


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("analyze") / "traffic"
    s = sio.with_overrides(sio.builtin("traffic_50"), seeds=2, episodes=60, drivers=(20, 30),
                           algorithms=("q", "local", "quicr", "dl"))
    run_study(s, out, workers=1, progress=False, plots=False)
    return out


def test_analysis_tables_match_the_library_and_the_runs(finished: Path) -> None:
    result = analyze(finished, starts=12, alignment_episodes=20, plots=True)
    eq = result.equilibria
    assert sorted(eq["drivers"].unique()) == [20, 30] and set(eq["scheme"]) == set(SCHEMES)
    # The same game, the same starts (a fresh generator of the same seed replays drivers = 20 first).
    s = sio.load(finished / "config.toml")
    capacity, weight = s.problem(20).roads.arrays()
    rng = np.random.default_rng(0)
    expected = equilibria_from_random_starts(20, capacity, weight, rng, starts=12, scheme="global")
    row = eq[(eq["drivers"] == 20) & (eq["scheme"] == "global")].iloc[0]
    assert row["price_of_anarchy"] == pytest.approx(expected.price_of_anarchy, rel=1e-12)
    local = eq[eq["scheme"] == "local"]
    assert (local["price_of_anarchy"] > 1.5).all()  # the Tragedy of the Commons
    for scheme in ("quicr", "global", "dl"):  # aligned games: equilibria are local optima of G
        assert (eq[eq["scheme"] == scheme]["worst_G_over_G_star"] > 0.9).all()
    # Learned performance comes from the folder's summary.
    summary = pd.read_csv(finished / "summary.csv")
    quicr = summary[(summary["algorithm"] == "quicr") & (summary["drivers"] == 30)]["final_performance_mean"].item()
    assert eq[(eq["drivers"] == 30) & (eq["scheme"] == "quicr")]["learned_final_G_over_G_star"].item() == quicr
    # Final occupancy per learner sums to the driver count; the optimum column is the exact optimum.
    occ = result.occupancy
    totals = occ.groupby(["algorithm", "drivers"])["final_k"].sum()
    np.testing.assert_allclose(totals.to_numpy(), [d for _, d in totals.index])
    opt = occ[(occ["algorithm"] == "quicr") & (occ["drivers"] == 20)].sort_values("road")["optimum_k"].to_numpy()
    np.testing.assert_array_equal(opt, optimal_allocation(20, capacity, weight).occupancy)
    # Alignment on random drivers: QUICR and G are aligned by construction, local is not.
    al = result.alignment.set_index(["drivers", "scheme"])
    assert al.loc[(20, "quicr"), "alignment"] == 1.0 and al.loc[(20, "local"), "alignment"] < 1.0
    for name in ("occupancy.csv", "equilibria.csv", "alignment.csv", "occupancy-n20.png", "occupancy-n30.png"):
        assert (finished / "analysis" / name).stat().st_size > 100


def test_analyze_command_prints_the_games_and_refuses_a_non_results_folder(finished: Path, tmp_path: Path) -> None:
    proc = cli("analyze", finished, "--starts", "5", "--alignment-episodes", "10", "--no-plots", cwd=tmp_path)
    assert_ok(proc)
    assert "equilibria of each reward game (5 random starts)" in proc.stdout
    assert proc.stdout.count("local       local") == 2
    assert_user_error(cli("analyze", tmp_path, cwd=tmp_path), "no config.toml here")
    with pytest.raises(ScenarioError, match="no config.toml"):
        analyze(tmp_path)


CALIBRATED = """
name = "calibrated"
[roads]
weight = [1, 5, 10, 1, 5, 10, 1, 5, 10]
utility = "calibrated"
calibration = "package:ring9_n50_calibration.csv"
[drivers]
count = 50
[learning]
algorithms = ["local", "quicr"]
episodes = 20
seeds = 1
"""


def test_a_calibrated_folder_is_analysed_on_its_calibrated_utility(tmp_path: Path) -> None:
    # The ring's calibrated road set: the optimum of its table is 17 / 19 / 14 on the fast
    # lanes; the exponential formula with the (meaningless) default capacities would put
    # 8 / 4 / 38 there, which is what analyze computed before it read the table.
    scenario = tmp_path / "calibrated.toml"
    scenario.write_text(CALIBRATED)
    out = tmp_path / "out"
    run_study(sio.load(scenario), out, workers=1, progress=False, plots=False)
    result = analyze(out, starts=4, alignment_episodes=10, plots=True)
    roads = sio.load(out / "config.toml").problem(50).roads
    capacity, weight = roads.arrays()
    calibrated = optimal_allocation(50, capacity, weight, speed=roads.speed_table).occupancy
    np.testing.assert_array_equal(calibrated, [0, 0, 17, 0, 0, 19, 0, 0, 14])
    shown = result.occupancy[result.occupancy["algorithm"] == "quicr"].sort_values("road")["optimum_k"].to_numpy()
    np.testing.assert_array_equal(shown, calibrated)
    assert result.occupancy["capacity"].isna().all()  # no capacities to divide by on a table
    # The equilibria are of the calibrated game: no allocation beats its optimum.
    assert (result.equilibria["best_G_over_G_star"] <= 1 + 1e-12).all()
    expected = equilibria_from_random_starts(50, capacity, weight, np.random.default_rng(0), starts=4,
                                             scheme="global", speed=roads.speed_table)
    row = result.equilibria[result.equilibria["scheme"] == "global"].iloc[0]
    assert row["price_of_anarchy"] == pytest.approx(expected.price_of_anarchy, rel=1e-12)
    assert (out / "analysis" / "occupancy-n50.png").stat().st_size > 1000


def test_a_folder_on_the_neighbour_model_is_refused_with_where_its_games_are_solved(tmp_path: Path) -> None:
    # sumo_freeway's lanes read their neighbours' counts: no per-lane tables for the games analyze
    # solves. It said "this part of quicr-traffic reads per-lane tables only"; now it says where
    # the neighbour model's optimum and equilibrium are.
    from quicr_traffic.results import CONFIG_HEADER

    s = sio.with_overrides(sio.builtin("sumo_freeway"), rewards="model")
    out = tmp_path / "freeway"
    out.mkdir()
    (out / "config.toml").write_text(CONFIG_HEADER + "\n" + sio.to_toml(s, relative_to=out))
    with pytest.raises(ScenarioError, match='road utility is "neighbours".*calibrate --neighbours.*freeway section'):
        analyze(out, starts=2, alignment_episodes=2, plots=False)
