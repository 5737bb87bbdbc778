"""The neighbour-aware calibration on real SUMO: whole allocations measured with their replays,
a model file the scenario loads, runs it teaches, and the best measured allocation."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from quicr_traffic import scenario as sio
from quicr_traffic.errors import ScenarioError
from quicr_traffic.neighbours import load_neighbours
from quicr_traffic.sumo.measure import best_measured_allocation, measure_allocation
from quicr_traffic.sumo.neighbours import calibrate_neighbours, measure_allocations
from quicr_traffic.sumo.ring import SumoRing
from quicr_traffic.sumo.training import run_sumo

SMALL = """
name = "small-freeway"
model = "sumo"
[roads]
capacity = [1, 1, 1]
weight = [1, 1, 1]
[drivers]
count = 6
[episode]
horizon = 3
[learning]
algorithms = ["quicr", "local"]
episodes = 3
seeds = 1
[sumo]
network = "{network}"
route = ["ab", "ba"]
decision_interval = 5.0
settle = true
imperfection = 0.0
objective = "throughput"
"""


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    """A 3-lane, 120 m ring (12/30/30 m/s) with 6 drivers, calibrated with neighbour terms."""
    from tests.sumo.conftest import ring_network

    folder = tmp_path_factory.mktemp("neighbours")
    network = ring_network(folder, length=120.0, lanes=3, speeds=[12.0, 30.0, 30.0])
    s = sio.loads(SMALL.format(network=network), source=folder / "s.toml")
    result = calibrate_neighbours(s, folder / "cal", drivers=6, uniform=10, near=4, seeds=1)
    return folder, network, s, result


def test_allocations_are_measured_settled_and_replayed_once_per_occupied_lane(calibrated):
    _, _, s, _ = calibrated
    config = s.sumo.config(6)
    rows = measure_allocations(config, np.array([[2, 2, 2], [0, 3, 3]]), [5], horizon=3, replays=True)
    kinds = [(r["kind"], r["count_0"], r["count_1"], r["count_2"]) for r in rows]
    assert kinds == [("factual", 2, 2, 2), ("removed", 1, 2, 2), ("removed", 2, 1, 2), ("removed", 2, 2, 1),
                     ("factual", 0, 3, 3), ("removed", 0, 2, 3), ("removed", 0, 3, 2)]
    assert np.isnan(rows[4]["speed_0"]) and all(r["speed_1"] > 0 for r in rows)
    # The factual row is the settled interval measure_allocation measures, and it repeats exactly.
    with SumoRing(config, roads=3, drivers=6, seed=5) as ring:
        g, _ = measure_allocation(ring, [2, 2, 2], horizon=3, weight=np.ones(3), seeds=[5], settle=True)
    assert g == pytest.approx(2 * (rows[0]["speed_0"] + rows[0]["speed_1"] + rows[0]["speed_2"]), rel=1e-9)
    again = measure_allocations(config, np.array([[2, 2, 2], [0, 3, 3]]), np.array([[5], [5]]), horizon=3)
    assert pd.DataFrame(again).equals(pd.DataFrame(rows)[lambda d: d["kind"] == "factual"].reset_index(drop=True))


def test_the_calibration_file_rebuilds_its_model_and_records_its_conditions(calibrated):
    _, network, _, result = calibrated
    table = load_neighbours(result.files[0])
    assert table.model == result.model and table.drivers == 6
    p = table.provenance
    assert (p["imperfection"], bool(p["overtake_right"]), int(p["horizon"]), float(p["decision_interval"])) == (
        0.0, False, 3, 5.0)
    samples = result.samples
    assert set(samples["round"]) == {"uniform", "near"} and set(samples["kind"]) == {"factual"}
    totals = samples[["count_0", "count_1", "count_2"]].sum(axis=1)
    # 10 + 4 allocations of 6 drivers and 5 + 2 of 5 (QUICR's counterfactual counts), 1 seed each,
    # every allocation with a seed of its own.
    assert (totals == 6).sum() == 14 and (totals == 5).sum() == 7
    assert samples["seed"].nunique() == len(samples)
    fit = pd.read_csv(result.files[1])
    assert fit["chosen"].sum() == 1 and (fit["cv_rmse"] > 0).all()


def test_a_run_on_the_neighbour_model_is_taught_by_it_and_repeats(calibrated):
    folder, network, _, result = calibrated
    text = SMALL.format(network=network).replace(
        "weight = [1, 1, 1]", f'weight = [1, 1, 1]\nutility = "neighbours"\ncalibration = "{result.files[0]}"')
    s = sio.loads(text, source=folder / "n.toml")
    assert s.problem(6).roads.neighbours == result.model
    # Neither the exponential-ring warning nor the capacity-scaling note: no capacity is read.
    assert not [note for note in s.plugin.notices(s) if "exponential" in note or "scale_capacity" in note]
    first, _ = run_sumo(s, "quicr", 6, 0)
    second, _ = run_sumo(s, "quicr", 6, 0)
    pd.testing.assert_frame_equal(first, second)
    model = result.model
    counts = first[["k_0", "k_1", "k_2"]].to_numpy()
    np.testing.assert_allclose(first["global_reward"], model.utility(counts, np.ones(3)))
    best = s.problem(6).roads.utility(np.array([[6, 0, 0]]))
    assert np.isfinite(best).all()


def test_neighbour_scenarios_refuse_what_they_cannot_do(calibrated):
    folder, network, _, result = calibrated
    base = SMALL.format(network=network)
    with_model = base.replace("weight = [1, 1, 1]",
                              f'weight = [1, 1, 1]\nutility = "neighbours"\ncalibration = "{result.files[0]}"')
    with pytest.raises(ScenarioError, match="settle = true"):
        sio.loads(with_model.replace("settle = true\n", ""), source=folder / "x.toml")
    with pytest.raises(ScenarioError, match="overtake_right"):
        sio.loads(with_model.replace("settle = true", "settle = true\novertake_right = true"), source=folder / "x.toml")
    per_lane = Path(__file__).resolve().parents[2] / "networks" / "freeway3_n50_calibration.csv"
    with pytest.raises(ScenarioError, match="without neighbour terms"):
        sio.loads(with_model.replace(str(result.files[0]), str(per_lane)), source=folder / "x.toml")
    with pytest.raises(ScenarioError, match="needs a neighbour calibration"):
        sio.loads(base.replace("weight = [1, 1, 1]", 'weight = [1, 1, 1]\nutility = "neighbours"'),
                  source=folder / "x.toml")


def test_neighbours_on_the_abstract_model_is_one_line_and_exit_2(tmp_path, calibrated):
    _, _, _, result = calibrated
    path = tmp_path / "abstract.toml"
    path.write_text(f'name = "a"\n[roads]\ncapacity = [1, 1, 1]\nweight = [1, 1, 1]\nutility = "neighbours"\n'
                    f'calibration = "{result.files[0]}"\n[drivers]\ncount = 6\n')
    done = subprocess.run([sys.executable, "-m", "quicr_traffic.cli", "run", str(path), "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1
    assert 'model = "sumo"' in done.stderr and not (tmp_path / "o").exists()


def test_the_best_measured_allocation_is_never_worse_than_its_start(calibrated):
    _, _, s, _ = calibrated
    with SumoRing(s.sumo.config(6), roads=3, drivers=6, seed=1) as ring:
        found = best_measured_allocation(ring, [6, 0, 0], horizon=3, weight=np.ones(3), seeds=[1, 2], settle=True,
                                         max_steps=3)
        start, _ = measure_allocation(ring, [6, 0, 0], horizon=3, weight=np.ones(3), seeds=[1, 2], settle=True)
    assert found.start_value == pytest.approx(start)
    assert found.value > found.start_value  # all six on the 12 m/s lane is far from the best
    assert found.occupancy.sum() == 6 and 1 <= found.steps <= 3
    assert found.measured <= 1 + 3 * 6 + 6


def test_the_normaliser_key_is_checked():
    text = SMALL.format(network="package:highway3.net.xml").replace('route = ["ab", "ba"]\n', 'route = ["highway"]\n')
    text = text.replace('objective = "throughput"\n', "")
    with pytest.raises(ScenarioError, match=r"\[sumo\]\.normaliser: expected one of"):
        sio.loads(text.replace("settle = true", 'settle = true\nnormaliser = "best"'))
    with pytest.raises(ScenarioError, match=r"\[sumo\]\.normaliser: the best measured allocation is searched on a ring"):
        sio.loads(text.replace("settle = true", 'settle = true\nnormaliser = "best-measured"'))


def test_the_env_rewards_a_neighbour_scenario_with_the_models_differences(calibrated):
    from quicr_traffic.envs import parallel_env
    from quicr_traffic.neighbours import neighbour_rewards
    from quicr_traffic.rewards import SCHEME_CODES

    folder, network, _, result = calibrated
    text = SMALL.format(network=network).replace(
        "weight = [1, 1, 1]", f'weight = [1, 1, 1]\nutility = "neighbours"\ncalibration = "{result.files[0]}"')
    path = folder / "env.toml"
    path.write_text(text)
    env = parallel_env(path, reward="quicr", backend="libsumo")
    try:
        env.reset(seed=3)
        while env.agents:
            observations, rewards, *_ = env.step({a: 0 for a in env.agents})  # everyone stays
        agents = sorted(rewards, key=lambda a: int(a.split("_")[1]))
        lanes = np.array([observations[a][1] for a in agents])  # position observation: (t, own lane)
        k = env.unwrapped.occupancy()
        assert (np.bincount(lanes, minlength=3) == k).all()
        expected = neighbour_rewards(SCHEME_CODES["quicr"], lanes, lanes, k, result.model, np.ones(3))
        np.testing.assert_allclose([rewards[a] for a in agents], expected)
        assert env.unwrapped.global_reward() == pytest.approx(float(result.model.utility(k, np.ones(3))))
    finally:
        env.close()


def test_the_command_prints_the_key_relative_to_the_scenario_file(calibrated, tmp_path):
    _, network, _, _ = calibrated
    (tmp_path / "my_nets").mkdir()
    (tmp_path / "my_nets" / "s.toml").write_text(SMALL.format(network=network))
    proc = subprocess.run([sys.executable, "-m", "quicr_traffic.cli", "calibrate", "my_nets/s.toml", "--neighbours",
                           "--uniform", "4", "--near", "2", "--seeds", "1", "--out", "cal"], cwd=tmp_path,
                          env={"PYTHONPATH": str(Path(__file__).resolve().parents[2]), "PATH": "/usr/bin:/bin"},
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1].endswith(
        'use it with [roads] utility = "neighbours", calibration = "../cal/neighbours.csv"')
    assert (tmp_path / "cal" / "neighbours.csv").is_file()
