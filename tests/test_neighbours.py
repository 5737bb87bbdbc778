"""The neighbour-aware lane model: its fit, its rewards, its exact optimum and its selfish game (no SUMO)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from quicr_traffic.errors import ConfigError
from quicr_traffic.neighbours import (
    PROVENANCE,
    NeighbourSpeeds,
    brute_force_optimum,
    chain_optimum,
    choose_fit,
    compositions,
    load_neighbours,
    neighbour_optimum,
    neighbour_rewards,
    selfish_equilibrium,
)
from quicr_traffic.rewards import SCHEME_CODES

LIMITS = np.array([12.0, 30.0, 30.0])


def coupled_truth(k: np.ndarray) -> np.ndarray:
    """Lane speeds with the rule against overtaking on the right: a lane is held to its left lane's speed."""
    k = np.atleast_2d(k).astype(float)
    own = LIMITS * np.exp(-k / np.array([8.0, 10.0, 10.0]))
    v2 = own[:, 2]
    v1 = np.minimum(own[:, 1], np.maximum(v2, 16.7))
    v0 = np.minimum(own[:, 0], np.maximum(v1, 16.7))
    return np.column_stack([v0, v1, v2])


def samples(n: int, size: int, seed: int, truth=coupled_truth, noise: float = 0.3):
    rng = np.random.default_rng(seed)
    every = compositions(n, 3)
    pick = every[rng.choice(len(every), size, replace=False)]
    removed = np.clip(pick - np.eye(3, dtype=np.int64)[rng.integers(0, 3, size)], 0, None)
    counts = np.concatenate([pick, removed])
    return counts, truth(counts) + rng.normal(0.0, noise, counts.shape)


def test_compositions_are_every_allocation_once():
    every = compositions(5, 3)
    assert len(every) == 21  # C(7, 2)
    assert (every.sum(axis=1) == 5).all() and (every >= 0).all()
    assert len({tuple(r) for r in every.tolist()}) == 21


def test_local_linear_fit_reproduces_a_plane_and_a_constant():
    counts = compositions(12, 3)
    plane = np.column_stack([20.0 - 0.5 * counts[:, 0] - 0.25 * counts[:, 1],
                             np.full(len(counts), 17.0),
                             25.0 - 0.3 * counts[:, 2] + 0.1 * counts[:, 1]])
    model = NeighbourSpeeds(counts, plane, reach=1, bandwidth=2.0)
    query = np.array([[3, 4, 5], [6, 0, 6], [1, 10, 1]])
    expected = np.column_stack([20.0 - 0.5 * query[:, 0] - 0.25 * query[:, 1], np.full(3, 17.0),
                                25.0 - 0.3 * query[:, 2] + 0.1 * query[:, 1]])
    np.testing.assert_allclose(model.speed(query), expected, rtol=2e-3)


def test_speeds_are_clipped_to_the_measured_range():
    counts = np.array([[1, 1], [2, 2], [3, 3]])
    speeds = np.array([[10.0, 20.0], [8.0, 18.0], [6.0, 16.0]])
    model = NeighbourSpeeds(counts, speeds, reach=0, bandwidth=1.0)
    far = model.speed(np.array([[40, 0], [0, 40]]))  # a linear extrapolation would go negative / above
    assert (far >= 0).all() and far[:, 0].max() <= 10.0 and far[:, 1].max() <= 20.0



def test_remembered_speeds_are_the_computed_ones_whatever_was_asked_before():
    counts, speeds = samples(12, 40, seed=3)
    model = NeighbourSpeeds(counts, speeds, reach=1, bandwidth=1.5)
    every = compositions(12, 3)
    direct = np.column_stack([model.lane_speed(j, every[:, slice(*model.window(j))]) for j in range(3)])
    rng = np.random.default_rng(0)
    for _ in range(30):  # small batches, overlapping and repeated, are answered from memory
        pick = rng.choice(len(every), size=int(rng.integers(1, 6)))
        np.testing.assert_allclose(model.speed(every[pick]), direct[pick], rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.speed(every[7]), direct[7], rtol=0, atol=1e-12)
    assert 0 < len(model._memo[1]) <= len(every)
    # A fresh model with the same samples answers the same: the memory is no part of its identity.
    assert NeighbourSpeeds(counts, speeds, reach=1, bandwidth=1.5) == model

def test_cross_validation_finds_the_coupling_and_no_coupling_where_there_is_none():
    counts, speeds = samples(20, 120, seed=0)
    assert choose_fit(counts, speeds).reach >= 1

    def separable(k):
        return LIMITS * np.exp(-np.atleast_2d(k) / np.array([8.0, 10.0, 10.0]))

    counts, speeds = samples(20, 120, seed=1, truth=separable)
    assert choose_fit(counts, speeds).reach == 0


def test_rewards_are_the_model_differences_by_hand():
    counts, speeds = samples(5, 20, seed=2)
    model = NeighbourSpeeds(counts, speeds, reach=1, bandwidth=1.5)
    w = np.array([1.0, 2.0, 1.0])
    road = np.array([0, 1, 1, 2, 2])
    prev = np.array([0, 0, 1, 2, 1])
    k = np.array([1, 2, 2])

    def g(x):
        return float((w * np.array(x) * model.speed(np.array(x))).sum())

    v = model.speed(k)
    assert np.allclose(neighbour_rewards(SCHEME_CODES["global"], road, prev, k, model, w), g(k))
    assert np.allclose(neighbour_rewards(SCHEME_CODES["local"], road, prev, k, model, w), (w * k * v)[road])
    assert np.allclose(neighbour_rewards(SCHEME_CODES["per_driver"], road, prev, k, model, w), (w * v)[road])
    quicr = [g(k) - g([0, 2, 2]), g(k) - g([1, 1, 2]), g(k) - g([1, 1, 2]), g(k) - g([1, 2, 1]), g(k) - g([1, 2, 1])]
    assert np.allclose(neighbour_rewards(SCHEME_CODES["quicr"], road, prev, k, model, w), quicr)
    # DL: driver 1 came from lane 0, driver 4 from lane 1; the others stayed (reward 0).
    dl = [0.0, g(k) - g([2, 1, 2]), 0.0, 0.0, g(k) - g([1, 3, 1])]
    assert np.allclose(neighbour_rewards(SCHEME_CODES["dl"], road, prev, k, model, w), dl)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("reach", [0, 1])
def test_the_chain_programme_finds_the_brute_force_optimum(seed, reach):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 12))
    counts, speeds = samples(n, min(30, len(compositions(n, 3))), seed=seed)
    model = NeighbourSpeeds(counts, speeds, reach=reach, bandwidth=float(rng.choice([1.0, 2.0])))
    w = rng.uniform(0.5, 2.0, 3)
    dp, brute = chain_optimum(model, n, w), brute_force_optimum(model, n, w)
    assert dp.value == pytest.approx(brute.value, rel=1e-12)
    assert dp.occupancy.sum() == n
    assert model.utility(dp.occupancy, w) == pytest.approx(brute.value, rel=1e-12)


def test_the_chain_programme_on_four_and_two_lanes():
    rng = np.random.default_rng(5)
    for lanes, n in ((4, 7), (2, 9)):
        every = compositions(n, lanes)
        counts = np.concatenate([every, np.clip(every - 1, 0, None)])
        speeds = 20.0 * np.exp(-counts / rng.uniform(3, 8, lanes)) + rng.normal(0, 0.2, counts.shape)
        model = NeighbourSpeeds(counts, speeds, reach=1, bandwidth=1.5)
        w = np.ones(lanes)
        assert chain_optimum(model, n, w).value == pytest.approx(brute_force_optimum(model, n, w).value, rel=1e-12)


def test_a_reach_beyond_one_needs_brute_force():
    counts, speeds = samples(6, 20, seed=3)
    model = NeighbourSpeeds(counts, speeds, reach=2, bandwidth=2.0)
    with pytest.raises(ConfigError, match="reach <= 1"):
        chain_optimum(model, 6, np.ones(3))
    assert neighbour_optimum(model, 6, np.ones(3)).value == brute_force_optimum(model, 6, np.ones(3)).value


def test_the_selfish_equilibrium_has_no_profitable_move_and_the_optimum_beats_it():
    counts, speeds = samples(20, 150, seed=4, noise=0.05)
    model = NeighbourSpeeds(counts, speeds, reach=1, bandwidth=1.5)
    eq = selfish_equilibrium(model, [7, 7, 6])
    assert eq.sum() == 20
    v = model.speed(eq)
    for j in range(3):
        for p in range(3):
            if j != p and eq[j] > 0:
                after = model.speed(eq - np.eye(3, dtype=np.int64)[j] + np.eye(3, dtype=np.int64)[p])
                assert after[p] <= v[j] + 1e-9
    best = neighbour_optimum(model, 20, np.ones(3))
    assert best.value >= model.utility(eq, np.ones(3))


def test_bad_samples_are_refused():
    with pytest.raises(ConfigError, match="shape"):
        NeighbourSpeeds(np.zeros((3, 2), dtype=np.int64), np.zeros((3, 3)), 0, 1.0)
    with pytest.raises(ConfigError, match="lane 1 has no sample"):
        NeighbourSpeeds(np.array([[2, 0]]), np.array([[5.0, np.nan]]), 0, 1.0)
    with pytest.raises(ConfigError, match="bandwidth"):
        NeighbourSpeeds(np.array([[1, 1]]), np.array([[5.0, 5.0]]), 0, 0.0)
    with pytest.raises(ConfigError, match="finite"):
        NeighbourSpeeds(np.array([[1, 1]]), np.array([[5.0, np.inf]]), 0, 1.0)


def _write_table(path: Path, counts: np.ndarray, speeds: np.ndarray, **changes) -> Path:
    provenance = {"drivers": int(counts[0].sum()), "reach": 1, "bandwidth": 1.5, "sumo_version": "SUMO 1.28.0",
                  "network": "x.net.xml", "network_digest": "abc", "seeds": "1 2", "horizon": 8,
                  "decision_interval": 10.0, "step_length": 1.0, "imperfection": 0.0, "overtake_right": False}
    provenance.update(changes)
    table = pd.DataFrame({**{f"count_{j}": counts[:, j] for j in range(3)},
                          **{f"speed_{j}": speeds[:, j] for j in range(3)}}).assign(**provenance)
    table.to_csv(path, index=False)
    return path


def test_the_file_round_trips_to_the_same_model(tmp_path):
    counts, speeds = samples(10, 30, seed=6)
    path = _write_table(tmp_path / "n.csv", counts, speeds)
    table = load_neighbours(path)
    direct = NeighbourSpeeds(counts, speeds, reach=1, bandwidth=1.5)
    assert table.model == direct
    np.testing.assert_array_equal(table.model.speed(compositions(10, 3)), direct.speed(compositions(10, 3)))
    assert set(PROVENANCE) <= set(table.provenance)
    table.check(3, (10,), "abc", (8, 10.0, 1.0), 0.0, False)
    with pytest.raises(ConfigError, match="overtake_right"):
        table.check(3, (10,), "abc", (8, 10.0, 1.0), 0.0, True)
    with pytest.raises(ConfigError, match="digest"):
        table.check(3, (10,), "other", (8, 10.0, 1.0), 0.0, False)
    with pytest.raises(ConfigError, match="interval"):
        table.check(3, (10,), "abc", (6, 10.0, 1.0), 0.0, False)


def test_a_per_lane_table_is_refused_as_made_without_neighbour_terms():
    packaged = Path(__file__).resolve().parents[1] / "networks" / "freeway3_n50_calibration.csv"
    with pytest.raises(ConfigError, match="without neighbour terms"):
        load_neighbours(packaged)
    with pytest.raises(ConfigError, match="not found"):
        load_neighbours(packaged.with_name("nothing-here.csv"))


def test_the_candidate_bandwidths_widen_with_the_drivers_past_fifty():
    from quicr_traffic.neighbours import BANDWIDTHS, bandwidths_for

    assert bandwidths_for(50) == BANDWIDTHS
    assert bandwidths_for(12) == BANDWIDTHS
    # 500 drivers: ten times the count, ten times the spacing of a few hundred samples.
    assert bandwidths_for(500) == (5.0, 7.5, 10.0, 15.0, 20.0, 30.0, 40.0, 60.0)
