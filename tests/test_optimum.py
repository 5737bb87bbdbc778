"""The exact optimum against brute force, a case where greedy fails, and the reach-limited optimum."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quicr_traffic.errors import ConfigError
from quicr_traffic.optimum import allocation_reachable, optimal_allocation, optimal_allocation_reachable
from quicr_traffic.rewards import occupancy, system_utility
from quicr_traffic.road import default_roads


def f(k: float, c: float, w: float) -> float:
    return w * k * math.exp(-k / c)


def g_of(k, capacity, weight) -> float:
    return sum(f(kj, c, w) for kj, c, w in zip(k, capacity, weight))


def compositions(n: int, m: int):
    """Every ``(k_0, ..., k_{m-1})`` of non-negative integers summing to ``n`` (stars and bars)."""
    for bars in itertools.combinations(range(n + m - 1), m - 1):
        edges = (-1, *bars, n + m - 1)
        yield tuple(edges[i + 1] - edges[i] - 1 for i in range(m))


def test_compositions_helper() -> None:
    assert sorted(compositions(2, 2)) == [(0, 2), (1, 1), (2, 0)]
    assert len(list(compositions(7, 4))) == math.comb(10, 3)
    assert all(sum(k) == 5 for k in compositions(5, 3))


@st.composite
def road_sets(draw, max_roads: int = 4):
    m = draw(st.integers(1, max_roads))
    capacity = draw(st.lists(st.floats(0.2, 5.0), min_size=m, max_size=m))
    weight = draw(st.lists(st.floats(0.0, 10.0), min_size=m, max_size=m))
    return capacity, weight


# --------------------------------------------------------------------------- unconstrained


@settings(deadline=None, max_examples=150)
@given(st.integers(1, 7), road_sets())
def test_optimal_allocation_matches_brute_force(n: int, roads) -> None:
    cap, wts = roads
    best = max(g_of(k, cap, wts) for k in compositions(n, len(cap)))
    opt = optimal_allocation(n, cap, wts)
    assert opt.value == pytest.approx(best, rel=1e-12, abs=1e-12)
    assert opt.occupancy.dtype == np.int64
    assert opt.occupancy.shape == (len(cap),)
    assert opt.occupancy.sum() == n and np.all(opt.occupancy >= 0)
    assert opt.value == pytest.approx(g_of(opt.occupancy, cap, wts), rel=1e-12, abs=1e-12)


def greedy_allocation(n: int, capacity, weight) -> list[int]:
    """Add drivers one at a time to the road of largest marginal gain (ties: lowest index)."""
    k = [0] * len(capacity)
    for _ in range(n):
        gains = [f(kj + 1, c, w) - f(kj, c, w) for kj, c, w in zip(k, capacity, weight)]
        k[gains.index(max(gains))] += 1
    return k


def test_greedy_fails_where_f_is_convex_and_the_dp_does_not() -> None:
    # Two equal roads, c = 1, w = 1, ten drivers; f(k) = k e^-k is convex beyond k = 2c.
    # Greedy fills (1, 1), then puts the third driver on road 0 (tie) and the fourth on
    # road 1, because f(2) - f(1) = -0.097 beats f(3) - f(2) = -0.122. Now both roads hold
    # two, and from there the losses shrink on the fuller road (convexity), so the rest pile
    # onto road 0: (8, 2). It never returns to the better (1, 9).
    cap, wts, n = [1.0, 1.0], [1.0, 1.0], 10
    greedy = greedy_allocation(n, cap, wts)
    assert greedy == [8, 2]
    greedy_value = 8 * math.exp(-8) + 2 * math.exp(-2)  # 0.2734
    assert g_of(greedy, cap, wts) == pytest.approx(greedy_value, rel=1e-12)
    opt = optimal_allocation(n, cap, wts)
    # The optimum leaves one driver alone: f(1) + f(9) = e^-1 + 9 e^-9 = 0.3690.
    assert sorted(opt.occupancy.tolist()) == [1, 9]
    assert opt.value == pytest.approx(math.exp(-1) + 9 * math.exp(-9), rel=1e-12)
    assert opt.value > greedy_value + 0.09
    assert opt.value == pytest.approx(max(g_of(k, cap, wts) for k in compositions(n, 2)), rel=1e-12)


def test_default_roads_optimum_is_a_true_maximum() -> None:
    # 9 roads, 12 drivers: brute force over C(20, 8) = 125970 compositions.
    cap, wts = default_roads(12).arrays()
    ks = np.array(list(compositions(12, 9)))
    best = system_utility(ks, cap, wts).max()
    assert optimal_allocation(12, cap, wts).value == pytest.approx(best, rel=1e-12)


def test_a_zero_weight_road_takes_no_one_unless_it_must() -> None:
    opt = optimal_allocation(2, [1.0, 1.0], [0.0, 4.0])
    # k = (0, 2): 4 * 2 e^-2 = 1.083; (1, 1): 4 e^-1 = 1.472. One driver parks on the useless road.
    assert opt.occupancy.tolist() == [1, 1]
    assert opt.value == pytest.approx(4 * math.exp(-1), rel=1e-12)


@pytest.mark.parametrize("drivers", [0, -1, 2.0, True])
def test_optimal_allocation_rejects_bad_driver_counts(drivers) -> None:
    with pytest.raises(ConfigError, match="drivers"):
        optimal_allocation(drivers, [1.0], [1.0])


def test_optimal_allocation_rejects_bad_road_sets() -> None:
    with pytest.raises(ConfigError, match="capacity"):
        optimal_allocation(3, [0.0, 1.0], [1.0, 1.0])
    with pytest.raises(ConfigError, match="weight"):
        optimal_allocation(3, [1.0, 1.0], [1.0, -1.0])


# --------------------------------------------------------------------------- reach-limited


def brute_force_reachable(starts, horizon: int, capacity, weight) -> float:
    """Best ``G`` over every assignment of each driver to a road within ``horizon`` of its start."""
    m = len(capacity)
    options = [range(max(0, s - horizon), min(m - 1, s + horizon) + 1) for s in starts]
    return max(g_of(occupancy(list(choice), m), capacity, weight) for choice in itertools.product(*options))


@settings(deadline=None, max_examples=150)
@given(
    st.lists(st.integers(0, 4), min_size=1, max_size=5),
    st.sampled_from([1, 2]),
    st.lists(st.floats(0.2, 5.0), min_size=5, max_size=5),
    st.lists(st.floats(0.0, 10.0), min_size=5, max_size=5),
)
def test_reachable_optimum_matches_brute_force(starts, horizon, cap, wts) -> None:
    opt = optimal_allocation_reachable(starts, horizon, cap, wts)
    assert opt.value == pytest.approx(brute_force_reachable(starts, horizon, cap, wts), rel=1e-12, abs=1e-12)
    assert opt.occupancy.sum() == len(starts)
    assert allocation_reachable(opt.occupancy, starts, horizon)
    assert opt.value == pytest.approx(g_of(opt.occupancy, cap, wts), rel=1e-12, abs=1e-12)


def test_reachable_optimum_where_the_reach_binds() -> None:
    # Five roads; only road 4 is worth anything. Drivers starting on road 0 cannot get there in one step.
    cap, wts = [1.0] * 5, [0.0, 0.0, 0.0, 0.0, 10.0]
    unconstrained = optimal_allocation(2, cap, wts)
    assert unconstrained.value == pytest.approx(10 * 1 * math.exp(-1), rel=1e-12)  # (.., 1, 1) beats (.., 0, 2)
    assert optimal_allocation_reachable([0, 0], 1, cap, wts).value == 0.0
    assert optimal_allocation_reachable([0, 3], 1, cap, wts).value == pytest.approx(10 * math.exp(-1), rel=1e-12)
    assert optimal_allocation_reachable([0, 0], 4, cap, wts).value == pytest.approx(unconstrained.value, rel=1e-12)


def test_reachable_optimum_equals_unconstrained_when_the_horizon_spans_the_line() -> None:
    rng = np.random.default_rng(5)
    cap, wts = rng.uniform(0.5, 4.0, 5), rng.uniform(0.0, 10.0, 5)
    starts = rng.integers(0, 5, 6)
    for horizon in (4, 5, 10):
        assert optimal_allocation_reachable(starts, horizon, cap, wts).value == pytest.approx(
            optimal_allocation(6, cap, wts).value, rel=1e-12
        )


def test_allocation_reachable() -> None:
    # Sorted starts [0, 0, 3] against targets [1, 2, 4]: distances 1, 2, 1.
    assert allocation_reachable([0, 1, 1, 0, 1], [3, 0, 0], 2)
    assert not allocation_reachable([0, 1, 1, 0, 1], [3, 0, 0], 1)
    assert not allocation_reachable([0, 1, 1, 0, 0], [3, 0, 0], 5)  # two targets for three drivers


@pytest.mark.parametrize(
    "starts, horizon, match",
    [
        ([0, 5], 1, "start_road"),
        ([-1], 1, "start_road"),
        ([], 1, "start_road"),
        ([0, 1], 0, "horizon"),
    ],
)
def test_reachable_rejects_bad_arguments(starts, horizon: int, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        optimal_allocation_reachable(starts, horizon, [1.0] * 5, [1.0] * 5)


# --------------------------------------------------------------------------- memory: the DP builds its table in blocks


@pytest.mark.faults
@settings(deadline=None, max_examples=60)
@given(
    st.lists(st.integers(0, 4), min_size=1, max_size=5),
    st.sampled_from([1, 2]),
    st.lists(st.floats(0.2, 5.0), min_size=5, max_size=5),
    st.lists(st.floats(0.0, 10.0), min_size=5, max_size=5),
)
def test_the_dp_in_blocks_of_one_row_matches_brute_force(starts, horizon, cap, wts) -> None:
    from quicr_traffic import optimum

    saved = optimum._BLOCK_CELLS
    optimum._BLOCK_CELLS = 1  # one row of the candidate table at a time: every block boundary is exercised
    try:
        reach = optimal_allocation_reachable(starts, horizon, cap, wts)
        free = optimal_allocation(len(starts), cap, wts)
    finally:
        optimum._BLOCK_CELLS = saved
    assert reach.value == pytest.approx(brute_force_reachable(starts, horizon, cap, wts), rel=1e-12, abs=1e-12)
    assert allocation_reachable(reach.occupancy, starts, horizon)
    best = max(g_of(k, cap, wts) for k in compositions(len(starts), 5))
    assert free.value == pytest.approx(best, rel=1e-12, abs=1e-12)


@pytest.mark.faults
def test_the_optimum_of_many_drivers_does_not_hold_a_drivers_squared_table() -> None:
    import tracemalloc

    n = 3000  # a whole (n+1)^2 float64 table would be 72 MB; numpy reports its buffers to tracemalloc
    roads = default_roads(n)
    cap, wts = roads.arrays()
    tracemalloc.start()
    try:
        opt = optimal_allocation(n, cap, wts)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert opt.occupancy.sum() == n
    assert peak < 40e6, f"peak {peak / 1e6:.0f} MB"
    starts = np.repeat(np.arange(9), [n // 9 + (i < n % 9) for i in range(9)])
    tracemalloc.start()
    try:
        reach = optimal_allocation_reachable(starts, 1, cap, wts)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert reach.value <= opt.value + 1e-9 and allocation_reachable(reach.occupancy, starts, 1)
    assert peak < 40e6, f"peak {peak / 1e6:.0f} MB"
