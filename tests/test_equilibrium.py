"""Best-response dynamics of the selfish congestion game: brute-force equilibria, potential, price of anarchy.

The brute-force references check equilibria on explicit road arrays with the
reward layer's ``per_driver`` scheme (``agent_rewards``), so they share no code
with :mod:`quicr_traffic.equilibrium` beyond the reward layer itself.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quicr_traffic.equilibrium import (
    Equilibrium,
    NoEquilibriumError,
    best_response_dynamics,
    deviation_gains,
    equilibria_from_random_starts,
    is_nash,
    payoff_table,
    price_of_anarchy,
    random_occupancy,
    rosenthal_potential,
)
from quicr_traffic.errors import ConfigError, QuicrError
from quicr_traffic.optimum import optimal_allocation
from quicr_traffic.rewards import agent_rewards, reward_tables, system_utility
from quicr_traffic.road import default_roads

TINY_CAPACITY = [1.0, 2.0, 0.5]
TINY_WEIGHT = [1.0, 2.0, 3.0]
TINY_DRIVERS = 5

# --------------------------------------------------------------------------- references


def roads_of(k) -> np.ndarray:
    """One explicit road per driver for occupancy ``k``."""
    return np.repeat(np.arange(len(k)), np.asarray(k, dtype=np.int64))


def best_gain_brute(k, capacity, weight, scheme: str = "per_driver") -> float:
    """Largest payoff gain of any single driver moving, from the scheme's rewards on road arrays.

    A driver that stays is its own previous road (``dl`` pays it 0); one that moves came from
    its old road, which is what ``dl``'s counterfactual puts back.
    """
    road = roads_of(k)
    before = agent_rewards(scheme, road, road, capacity, weight)
    best = -np.inf
    for i in range(road.size):
        for b in range(len(k)):
            if b == road[i]:
                continue
            moved = road.copy()
            moved[i] = b
            best = max(best, agent_rewards(scheme, moved, road, capacity, weight)[i] - before[i])
    return best


def all_occupancies(drivers: int, roads: int):
    """Every occupancy vector of ``drivers`` on ``roads`` roads."""
    for cut in itertools.combinations(range(drivers + roads - 1), roads - 1):
        edges = (-1,) + cut + (drivers + roads - 1,)
        yield np.array([edges[j + 1] - edges[j] - 1 for j in range(roads)], dtype=np.int64)


def brute_equilibria(drivers, capacity, weight, scheme: str = "per_driver") -> set[tuple[int, ...]]:
    return {tuple(k) for k in all_occupancies(drivers, len(capacity))
            if best_gain_brute(k, capacity, weight, scheme) <= 1e-12}


# --------------------------------------------------------------------------- the game on a tiny instance


def test_equilibrium_from_every_start_is_a_brute_force_equilibrium() -> None:
    equilibria = brute_equilibria(TINY_DRIVERS, TINY_CAPACITY, TINY_WEIGHT)
    assert equilibria  # a finite potential game has a pure equilibrium
    _, share = reward_tables(TINY_DRIVERS, TINY_CAPACITY, TINY_WEIGHT)
    for start in all_occupancies(TINY_DRIVERS, 3):
        result = best_response_dynamics(start, TINY_CAPACITY, TINY_WEIGHT)
        assert tuple(result.occupancy) in equilibria
        assert result.occupancy.sum() == TINY_DRIVERS
        assert is_nash(start, share) == (tuple(start) in equilibria)


def test_deviation_gains_match_per_driver_rewards_on_road_arrays() -> None:
    _, share = reward_tables(TINY_DRIVERS, TINY_CAPACITY, TINY_WEIGHT)
    for k in all_occupancies(TINY_DRIVERS, 3):
        expected = best_gain_brute(k, TINY_CAPACITY, TINY_WEIGHT)
        assert deviation_gains(k, share).max() == pytest.approx(expected, abs=1e-12)


def test_potential_rises_by_the_movers_gain_at_every_move() -> None:
    start = np.array([5, 0, 0])
    result = best_response_dynamics(start, TINY_CAPACITY, TINY_WEIGHT)
    assert result.iterations >= 2
    assert np.all(np.diff(result.potential_trace) > 0)
    k = start.copy()
    for step, (a, b) in enumerate(result.moves):
        road = roads_of(k)
        mover = int(np.flatnonzero(road == a)[0])
        moved = road.copy()
        moved[mover] = b
        gain = (agent_rewards("per_driver", moved, None, TINY_CAPACITY, TINY_WEIGHT)[mover]
                - agent_rewards("per_driver", road, None, TINY_CAPACITY, TINY_WEIGHT)[mover])
        assert result.potential_trace[step + 1] - result.potential_trace[step] == pytest.approx(gain, rel=1e-9)
        k[a] -= 1
        k[b] += 1
        assert result.utility_trace[step + 1] == pytest.approx(float(system_utility(k, TINY_CAPACITY, TINY_WEIGHT)))
    assert np.array_equal(k, result.occupancy)


def test_result_shapes_and_value() -> None:
    result = best_response_dynamics(np.array([0, 0, 5]), TINY_CAPACITY, TINY_WEIGHT)
    assert isinstance(result, Equilibrium)
    assert result.utility_trace.shape == result.potential_trace.shape == (result.iterations + 1,)
    assert result.moves.shape == (result.iterations, 2)
    assert result.value == result.utility_trace[-1] == pytest.approx(
        float(system_utility(result.occupancy, TINY_CAPACITY, TINY_WEIGHT))
    )
    assert result.occupancy.dtype == np.int64


def test_deviation_gains_need_a_table_covering_the_counts() -> None:
    _, share = reward_tables(3, TINY_CAPACITY, TINY_WEIGHT)
    with pytest.raises(ConfigError, match="k must be counts"):
        deviation_gains([4, 0, 0], share)
    with pytest.raises(ConfigError, match="k must be counts"):
        deviation_gains([1, 1], share)


def test_rosenthal_potential_hand_computed() -> None:
    # Phi([2, 0, 1]) = share_0(1) + share_0(2) + share_2(1) = e^-1 + e^-2 + 3 e^-2.
    _, share = reward_tables(3, TINY_CAPACITY, TINY_WEIGHT)
    expected = np.exp(-1.0) + np.exp(-2.0) + 3 * np.exp(-2.0)
    assert rosenthal_potential([2, 0, 1], share) == pytest.approx(expected, rel=1e-12)
    assert rosenthal_potential([0, 0, 0], share) == 0.0


def test_ties_go_to_the_lowest_roads() -> None:
    # Three identical roads, all drivers on road 0: moving to 1 or 2 gains the same; 1 wins.
    # Then from [2, 1, 0] only 0 -> 2 is strictly profitable (1 -> 2 gains exactly 0).
    result = best_response_dynamics(np.array([3, 0, 0]), [1.0] * 3, [1.0] * 3)
    assert result.moves.tolist() == [[0, 1], [0, 2]]
    assert result.occupancy.tolist() == [1, 1, 1]


def test_an_equilibrium_start_makes_no_move() -> None:
    result = best_response_dynamics(np.array([1, 1, 1]), [1.0] * 3, [1.0] * 3)
    assert result.iterations == 0
    assert result.potential_trace.shape == (1,)
    assert result.moves.shape == (0, 2)


def test_one_road_is_trivially_an_equilibrium() -> None:
    result = best_response_dynamics(np.array([4]), [2.0], [1.0])
    assert result.iterations == 0 and result.occupancy.tolist() == [4]


def test_iteration_cap_raises_a_clear_error() -> None:
    with pytest.raises(NoEquilibriumError, match="max_iterations=1"):
        best_response_dynamics(np.array([5, 0, 0]), TINY_CAPACITY, TINY_WEIGHT, max_iterations=1)
    assert issubclass(NoEquilibriumError, QuicrError)


@pytest.mark.parametrize(
    "start, match",
    [([1, 2], "start"), ([0, 0, 0], "start"), ([1, -1, 2], "start"), ([1.0, 2.0, 0.0], "start")],
)
def test_bad_start_raises(start, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        best_response_dynamics(np.array(start), TINY_CAPACITY, TINY_WEIGHT)


def test_bad_tol_and_cap_raise() -> None:
    with pytest.raises(ConfigError, match="tol"):
        best_response_dynamics(np.array([1, 1, 1]), TINY_CAPACITY, TINY_WEIGHT, tol=-1.0)
    with pytest.raises(ConfigError, match="max_iterations"):
        best_response_dynamics(np.array([1, 1, 1]), TINY_CAPACITY, TINY_WEIGHT, max_iterations=-1)


@settings(max_examples=40, deadline=None)
@given(
    data=st.data(),
    m=st.integers(1, 4),
    n=st.integers(1, 7),
)
def test_dynamics_end_at_a_brute_force_equilibrium(data, m: int, n: int) -> None:
    capacity = data.draw(st.lists(st.floats(0.25, 10.0), min_size=m, max_size=m))
    weight = data.draw(st.lists(st.floats(0.0, 10.0), min_size=m, max_size=m))
    seed = data.draw(st.integers(0, 2**32 - 1))
    start = random_occupancy(n, m, np.random.default_rng(seed))
    result = best_response_dynamics(start, capacity, weight)
    assert best_gain_brute(result.occupancy, capacity, weight) <= 0
    assert np.all(np.diff(result.potential_trace) > 0)


# --------------------------------------------------------------------------- price of anarchy


def test_price_of_anarchy_hand_values() -> None:
    assert price_of_anarchy(2.0, 1.0) == 2.0
    assert price_of_anarchy(3.0, 3.0) == 1.0


@pytest.mark.parametrize("optimum, equilibrium", [(1.0, 0.0), (1.0, -1.0), (1.0, 2.0), (np.nan, 1.0), (1.0, np.inf)])
def test_price_of_anarchy_bad_values_raise(optimum: float, equilibrium: float) -> None:
    with pytest.raises(ConfigError):
        price_of_anarchy(optimum, equilibrium)


def test_tiny_game_price_of_anarchy_brute_force() -> None:
    # With every equilibrium known, the spread's worst and best lie among them.
    equilibria = brute_equilibria(TINY_DRIVERS, TINY_CAPACITY, TINY_WEIGHT)
    values = [float(system_utility(np.array(k), TINY_CAPACITY, TINY_WEIGHT)) for k in equilibria]
    spread = equilibria_from_random_starts(TINY_DRIVERS, TINY_CAPACITY, TINY_WEIGHT, np.random.default_rng(3), starts=16)
    optimum = optimal_allocation(TINY_DRIVERS, TINY_CAPACITY, TINY_WEIGHT).value
    assert spread.optimum == optimum
    assert min(values) <= spread.worst <= spread.best <= max(values) <= optimum
    assert spread.price_of_anarchy <= optimum / min(values) + 1e-12


def test_default_road_set_equilibria() -> None:
    drivers = 50
    capacity, weight = default_roads(drivers).arrays()
    spread = equilibria_from_random_starts(drivers, capacity, weight, np.random.default_rng(0), starts=8)
    assert spread.values.shape == spread.iterations.shape == (8,)
    assert len(spread.trajectories) == 8
    assert all(g.shape == (i + 1,) for g, i in zip(spread.trajectories, spread.iterations))
    assert spread.price_of_anarchy >= spread.price_of_stability >= 1.0
    assert spread.worst <= spread.best <= spread.optimum
    assert spread.price_of_anarchy == pytest.approx(spread.optimum / spread.worst)
    assert spread.worst_equilibrium.value == spread.worst and spread.best_equilibrium.value == spread.best
    for eq in (spread.worst_equilibrium, spread.best_equilibrium):
        assert eq.occupancy.sum() == drivers
        assert best_gain_brute(eq.occupancy, capacity, weight) <= 0
        assert np.all(np.diff(eq.potential_trace) > 0)
    # Selfish drivers overuse the heavy-weight roads: the equilibrium is strictly worse than G*.
    assert spread.price_of_anarchy > 1.0


def test_spread_is_deterministic_given_the_generator() -> None:
    capacity, weight = default_roads(20).arrays()
    a = equilibria_from_random_starts(20, capacity, weight, np.random.default_rng(7), starts=4)
    b = equilibria_from_random_starts(20, capacity, weight, np.random.default_rng(7), starts=4)
    assert np.array_equal(a.values, b.values)
    assert all(np.array_equal(x.moves, y.moves) for x, y in zip(a.equilibria, b.equilibria))


def test_random_occupancy() -> None:
    k = random_occupancy(50, 9, np.random.default_rng(0))
    assert k.shape == (9,) and k.sum() == 50 and k.dtype == np.int64
    with pytest.raises(ConfigError, match="drivers"):
        random_occupancy(0, 9, np.random.default_rng(0))


# --------------------------------------------------------------------------- every reward game


@pytest.mark.parametrize("scheme", ["per_driver", "local", "quicr", "global", "dl"])
def test_every_reward_game_ends_at_a_brute_force_equilibrium_of_that_scheme(scheme: str) -> None:
    # The brute force pays drivers through agent_rewards(scheme) on explicit road arrays,
    # so it checks payoff_table against the reward layer itself.
    equilibria = brute_equilibria(TINY_DRIVERS, TINY_CAPACITY, TINY_WEIGHT, scheme)
    assert equilibria
    for start in all_occupancies(TINY_DRIVERS, 3):
        result = best_response_dynamics(start, TINY_CAPACITY, TINY_WEIGHT, scheme=scheme)
        assert tuple(result.occupancy) in equilibria
        assert np.all(np.diff(result.potential_trace) > 0)


def test_the_aligned_games_have_g_as_potential_and_share_their_equilibria() -> None:
    utility, share = reward_tables(TINY_DRIVERS, TINY_CAPACITY, TINY_WEIGHT)
    for k in all_occupancies(TINY_DRIVERS, 3):
        g = float(system_utility(k, TINY_CAPACITY, TINY_WEIGHT))
        for scheme in ("quicr", "global", "dl"):
            assert rosenthal_potential(k, payoff_table(scheme, utility, share)) == pytest.approx(g, abs=1e-12)
    found = {scheme: brute_equilibria(TINY_DRIVERS, TINY_CAPACITY, TINY_WEIGHT, scheme) for scheme in ("quicr", "global", "dl")}
    assert found["quicr"] == found["global"] == found["dl"]


def test_local_game_on_the_default_roads_is_the_tragedy_of_the_commons() -> None:
    # Paid its whole road's utility, every driver crowds the heaviest, widest road:
    # all 50 on road 8 from every start, at 0.211 of the optimum (hand-checked below).
    capacity, weight = default_roads(50).arrays()
    spread = equilibria_from_random_starts(50, capacity, weight, np.random.default_rng(0), starts=20, scheme="local")
    assert {tuple(eq.occupancy) for eq in spread.equilibria} == {(0,) * 8 + (50,)}
    c8 = 167 * 50 / 500
    assert spread.worst == pytest.approx(10 * 50 * np.exp(-50 / c8), rel=1e-12)
    assert spread.worst / spread.optimum == pytest.approx(0.211, abs=5e-4)
    aligned = equilibria_from_random_starts(50, capacity, weight, np.random.default_rng(0), starts=20, scheme="quicr")
    assert aligned.price_of_anarchy == pytest.approx(1.0, abs=1e-9)


def test_payoff_table_rejects_an_unknown_scheme() -> None:
    with pytest.raises(ConfigError, match="scheme must be one of"):
        payoff_table("selfish", *reward_tables(3, [1.0], [1.0]))
