"""The abstract road model: lane shifts, transition tables, road sets, problem validation."""

from __future__ import annotations

import numpy as np
import pytest

from quicr_traffic.errors import ConfigError
from quicr_traffic.road import (
    DEFAULT_CAPACITY,
    DEFAULT_WEIGHT,
    SHIFT_DOWN,
    SHIFT_UP,
    STAY,
    RoadProblem,
    RoadSet,
    default_roads,
    shift,
    start_roads,
    transition_table,
)

# --------------------------------------------------------------------------- shift


def test_action_codes() -> None:
    assert (STAY, SHIFT_DOWN, SHIFT_UP) == (0, 1, 2)


@pytest.mark.parametrize(
    "road, action, expected",
    [
        (3, STAY, 3),
        (3, SHIFT_DOWN, 2),
        (3, SHIFT_UP, 4),
        (0, STAY, 0),
        (0, SHIFT_DOWN, 0),  # off the bottom end: stay
        (0, SHIFT_UP, 1),
        (6, STAY, 6),
        (6, SHIFT_DOWN, 5),
        (6, SHIFT_UP, 6),  # off the top end: stay
    ],
)
def test_shift_one_driver(road: int, action: int, expected: int) -> None:
    out = shift(road, action, 7)
    assert out.dtype == np.int64
    assert int(out) == expected


def test_shift_broadcasts_over_drivers_and_trials() -> None:
    road = np.array([[0, 1, 2, 3, 4], [4, 4, 0, 0, 2]])
    action = np.array([[1, 2, 0, 1, 2], [2, 1, 1, 2, 0]])
    np.testing.assert_array_equal(shift(road, action, 5), [[0, 2, 2, 2, 4], [4, 3, 0, 1, 2]])
    # A scalar action applies to every driver.
    np.testing.assert_array_equal(shift([0, 2, 4], SHIFT_UP, 5), [1, 3, 4])


def test_shift_on_a_single_road_always_stays() -> None:
    np.testing.assert_array_equal(shift([0, 0, 0], [0, 1, 2], 1), [0, 0, 0])


@pytest.mark.parametrize("action", [-1, 3, 7])
def test_shift_rejects_unknown_actions(action: int) -> None:
    with pytest.raises(ConfigError, match="action"):
        shift([1], [action], 5)


@pytest.mark.parametrize("road", [-1, 5])
def test_shift_rejects_roads_off_the_line(road: int) -> None:
    with pytest.raises(ConfigError, match="road indices"):
        shift([road], [0], 5)


# --------------------------------------------------------------------------- transition tables


def test_multi_step_table() -> None:
    table = transition_table(5, "multi-step")
    assert table.dtype == np.int64
    #                   stay down up
    expected = np.array([[0, 0, 1],
                         [1, 0, 2],
                         [2, 1, 3],
                         [3, 2, 4],
                         [4, 3, 4]])  # fmt: skip
    np.testing.assert_array_equal(table, expected)


def test_multi_step_table_agrees_with_shift() -> None:
    m = 9
    table = transition_table(m, "multi-step")
    for j in range(m):
        for a in range(3):
            assert table[j, a] == shift(j, a, m)


def test_single_step_table_picks_road_a() -> None:
    table = transition_table(4, "single-step")
    assert table.shape == (4, 4)
    for j in range(4):
        np.testing.assert_array_equal(table[j], [0, 1, 2, 3])


def test_transition_table_bad_arguments() -> None:
    with pytest.raises(ConfigError, match="kind"):
        transition_table(3, "two-step")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="roads"):
        transition_table(0, "multi-step")


# --------------------------------------------------------------------------- road sets


def test_default_roads_scale_with_drivers() -> None:
    assert DEFAULT_CAPACITY == (167, 83, 33, 17, 9, 17, 33, 83, 167)
    assert DEFAULT_WEIGHT == (1, 5, 10, 1, 5, 10, 1, 5, 10)
    roads = default_roads(50)
    assert roads.roads == 9
    assert roads.capacity == pytest.approx([16.7, 8.3, 3.3, 1.7, 0.9, 1.7, 3.3, 8.3, 16.7], rel=1e-12)
    assert roads.weight == (1.0, 5.0, 10.0, 1.0, 5.0, 10.0, 1.0, 5.0, 10.0)
    assert default_roads(500).capacity == tuple(float(c) for c in DEFAULT_CAPACITY)
    assert default_roads(1000).capacity == pytest.approx([2 * c for c in DEFAULT_CAPACITY], rel=1e-12)


def test_road_set_arrays_and_scaling() -> None:
    roads = RoadSet((2, 4), (1, 0))
    assert roads.capacity == (2.0, 4.0) and roads.weight == (1.0, 0.0)
    cap, wts = roads.arrays()
    assert cap.dtype == wts.dtype == np.float64
    np.testing.assert_array_equal(cap, [2.0, 4.0])
    assert roads.scaled(30, reference=10).capacity == (6.0, 12.0)
    assert roads.scaled(30, reference=10).weight == (1.0, 0.0)


@pytest.mark.parametrize(
    "capacity, weight, match",
    [
        ((0, 1), (1, 1), "capacity"),
        ((-3, 1), (1, 1), "capacity"),
        ((1, 1), (1, -1), "weight"),
        ((1, 1, 1), (1, 1), "same length"),
        ((), (), "capacity"),
    ],
)
def test_road_set_rejects_bad_values(capacity, weight, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        RoadSet(capacity, weight)


@pytest.mark.parametrize("drivers", [0, -5, 2.5, True])
def test_scaled_rejects_bad_driver_counts(drivers) -> None:
    with pytest.raises(ConfigError, match="drivers"):
        default_roads(drivers)


# --------------------------------------------------------------------------- problems


def test_multi_step_problem_shape() -> None:
    problem = RoadProblem(default_roads(50), 50, "multi-step", 8)
    assert (problem.m, problem.actions, problem.states) == (9, 3, 9)
    assert problem.observes_road
    assert problem.all_reachable  # T = 8 = m - 1 reaches end to end
    np.testing.assert_array_equal(problem.next_road, transition_table(9, "multi-step"))
    assert not RoadProblem(default_roads(50), 50, "multi-step", 7).all_reachable
    assert not RoadProblem(default_roads(50), 50, "multi-step", 3).all_reachable


def test_single_step_problem_shape() -> None:
    problem = RoadProblem(default_roads(20), 20, "single-step", 1)
    assert (problem.m, problem.actions, problem.states) == (9, 9, 1)
    assert not problem.observes_road
    assert problem.all_reachable
    np.testing.assert_array_equal(problem.next_road, transition_table(9, "single-step"))


def test_transition_table_of_a_problem_is_read_only() -> None:
    problem = RoadProblem(default_roads(10), 10)
    with pytest.raises(ValueError):
        problem.next_road[0, 0] = 5
    assert problem.next_road[0, 0] == 0


def test_problem_defaults_and_equality() -> None:
    problem = RoadProblem(default_roads(10), 10)
    assert (problem.kind, problem.horizon) == ("multi-step", 8)
    assert problem == RoadProblem(default_roads(10), 10, "multi-step", 8)
    assert problem != RoadProblem(default_roads(10), 10, "multi-step", 3)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"drivers": 0}, "drivers"),
        ({"drivers": -1}, "drivers"),
        ({"drivers": 3.0}, "drivers"),
        ({"horizon": 0}, "horizon"),
        ({"horizon": -2}, "horizon"),
        ({"kind": "single-step", "horizon": 8}, "horizon must be 1"),
        ({"kind": "multistep"}, "kind"),
        ({"roads": ((1, 2), (1, 1))}, "roads must be a RoadSet"),
    ],
)
def test_problem_rejects_bad_values(kwargs: dict, match: str) -> None:
    args = {"roads": default_roads(10), "drivers": 10, "kind": "multi-step", "horizon": 8} | kwargs
    with pytest.raises(ConfigError, match=match):
        RoadProblem(**args)


# --------------------------------------------------------------------------- start roads


def test_start_roads_floor_u_times_m() -> None:
    u = np.array([0.0, 0.199, 0.2, 0.5, 0.999999, np.nextafter(1.0, 0.0)])
    np.testing.assert_array_equal(start_roads(u, 5), [0, 0, 1, 2, 4, 4])


def test_start_roads_are_uniform() -> None:
    u = np.random.default_rng(0).random(90_000)
    counts = np.bincount(start_roads(u, 9), minlength=9)
    assert counts.sum() == 90_000
    np.testing.assert_allclose(counts / 90_000, 1 / 9, atol=0.006)
