"""The grid-world model: moves, token distributions, the normaliser against brute force, episode values."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quicr_traffic.errors import ConfigError
from quicr_traffic.gridworld import (
    DOWN,
    LEFT,
    RIGHT,
    UP,
    GridProblem,
    brute_force_optimum,
    edge_tokens,
    episode_value,
    random_tokens,
    scaled_size,
    step_outcome,
    transition_table,
    upper_bound,
)

#: 3 x 3 values: square s (= 3 y + x) holds (s + 1) / 10.
VALUES_3X3 = tuple((s + 1) / 10 for s in range(9))


def problem_3x3(agents: int, horizon: int, values=VALUES_3X3) -> GridProblem:
    return GridProblem(3, agents, horizon, tuple(values))


def test_moves_and_walls_on_3x3() -> None:
    table = transition_table(3)
    # The centre, square 4 = (1, 1): right 5, up 7, left 3, down 1.
    assert table[4].tolist() == [5, 7, 3, 1]
    assert (RIGHT, UP, LEFT, DOWN) == (0, 1, 2, 3)
    # A move off the grid stays put: the corner (0, 0) goes nowhere left or down.
    assert table[0].tolist() == [1, 3, 0, 0]
    assert table[8].tolist() == [8, 8, 7, 5]


def test_start_is_the_centre_and_distances_are_manhattan() -> None:
    p = problem_3x3(1, 1)
    assert p.start == 4
    assert p.distance().tolist() == [2, 1, 2, 1, 0, 1, 2, 1, 2]
    big = GridProblem.build("edge", 20, 40, 20)
    assert big.start == 10 * 20 + 10
    assert big.distance().max() == 20  # the furthest square is T = 20 moves away


def test_edge_tokens_peak_in_the_centre_fall_and_rise_at_the_edge() -> None:
    v = edge_tokens(20).reshape(20, 20)
    assert v.min() >= 0 and v.max() <= 1
    row = v[10, 10:]  # from the centre to the right edge
    assert row[0] == pytest.approx(v.max())
    trough = int(np.argmin(row))
    assert 0 < trough < row.size - 1
    assert np.all(np.diff(row[: trough + 1]) < 0) and np.all(np.diff(row[trough:]) > 0)
    assert row[-1] == pytest.approx(0.5, abs=1e-3) and row[0] > row[-1]  # centre most valuable


def test_random_tokens_have_n_over_3_attractors_and_depend_on_the_token_seed_only() -> None:
    a = GridProblem.build("random", 20, 40, 20, token_seed=3)
    b = GridProblem.build("random", 20, 40, 20, token_seed=3)
    c = GridProblem.build("random", 20, 40, 20, token_seed=4)
    assert a == b and a != c
    rng = np.random.Generator(np.random.SFC64(np.random.SeedSequence(3)))
    assert np.array_equal(a.token_values, random_tokens(20, 13, 1.5, rng))  # round(40 / 3) = 13 attractors


def test_one_random_attractor_by_hand() -> None:
    rng = np.random.Generator(np.random.SFC64(7))
    cx, cy = np.random.Generator(np.random.SFC64(7)).random(2) * 4  # centre in [0, side - 1]
    v = random_tokens(5, 1, 2.0, rng).reshape(5, 5)
    assert v[0, 0] == pytest.approx(np.exp(-(cx**2 + cy**2) / 8.0))
    assert v[4, 2] == pytest.approx(np.exp(-((2 - cx) ** 2 + (4 - cy) ** 2) / 8.0))


def test_scaled_size_keeps_the_seeds_ratios() -> None:
    assert scaled_size(40, 40, 20, 20) == (20, 20)
    assert scaled_size(400, 40, 20, 20) == (63, 63)  # the seed's pair
    side, horizon = scaled_size(100, 40, 20, 20)
    assert (side, horizon) == (32, 32) and 100 / side**2 == pytest.approx(40 / 400, rel=0.03)


@pytest.mark.parametrize("kwargs, match", [
    ({"side": 1}, "side"), ({"agents": 0}, "agents"), ({"horizon": 0}, "horizon"),
    ({"values": (0.5,) * 8}, "values"), ({"values": (1.5,) + (0.0,) * 8}, r"\[0, 1\]"),
    ({"token_pay": "twice"}, "token_pay"),
])
def test_problem_rejects_bad_arguments(kwargs, match) -> None:
    args = {"side": 3, "agents": 2, "horizon": 2, "values": VALUES_3X3} | kwargs
    with pytest.raises(ConfigError, match=match):
        GridProblem(**args)


def test_build_rejects_an_unknown_distribution() -> None:
    with pytest.raises(ConfigError, match="distribution"):
        GridProblem.build("cross", 10, 4, 5)


def test_step_outcome_counts_and_orders_by_first_agent() -> None:
    count, occupied = step_outcome(np.array([5, 2, 5, 7, 2]), 9)
    assert count.tolist() == [0, 0, 2, 0, 0, 2, 0, 1, 0]
    assert occupied.tolist() == [5, 2, 7]


def test_episode_value_pays_each_token_once() -> None:
    p = problem_3x3(2, 3)
    # Both agents go right (square 5, 0.6) then up (8, 0.9) then down (5 again: observed, pays 0).
    actions = np.array([[RIGHT, UP, DOWN], [RIGHT, UP, DOWN]])
    assert episode_value(p, actions) == pytest.approx(0.6 + 0.9)
    # Agent 1 instead goes left (3, 0.4), down (0, 0.1), right (1, 0.2).
    actions[1] = [LEFT, DOWN, RIGHT]
    assert episode_value(p, actions) == pytest.approx(0.6 + 0.9 + 0.4 + 0.1 + 0.2)
    # Walking back onto the start square observes its token (0.5).
    assert episode_value(problem_3x3(1, 2), np.array([[RIGHT, LEFT]])) == pytest.approx(0.6 + 0.5)


def test_per_agent_pay_is_eq_11_read_literally() -> None:
    p = GridProblem(3, 2, 3, VALUES_3X3, token_pay="per_agent")
    # Both agents right (5, 0.6) then up (8, 0.9) together: each token pays once per agent on it, 2 × 1.5;
    # then down onto 5 again, observed: nothing.
    together = np.array([[RIGHT, UP, DOWN], [RIGHT, UP, DOWN]])
    assert episode_value(p, together) == pytest.approx(2 * (0.6 + 0.9))
    # Apart (agent 1 left 0.4, down 0.1, right 0.2), no token is shared: the same value as paying once.
    apart = np.array([[RIGHT, UP, DOWN], [LEFT, DOWN, RIGHT]])
    assert episode_value(p, apart) == pytest.approx(episode_value(problem_3x3(2, 3), apart))
    # An agent arriving after the first observation gets nothing: at step 3 each steps onto a square the other
    # observed at step 1 (agent 0: 5, 4, 7; agent 1: 7, 8, 5).
    late = np.array([[RIGHT, LEFT, UP], [UP, RIGHT, DOWN]])
    assert episode_value(p, late) == pytest.approx(0.6 + 0.5 + 0.8 + 0.9)


def test_per_agent_bound_is_n_times_the_one_agent_bound_and_the_pack_reaches_it() -> None:
    one = problem_3x3(1, 2).upper_bound()  # 0.9 + 0.8
    p = GridProblem(3, 3, 2, VALUES_3X3, token_pay="per_agent")
    assert p.upper_bound() == pytest.approx(3 * one)
    # Every agent up (7, 0.8) then right (8, 0.9), together: 3 × 1.7, the bound; brute force agrees.
    assert episode_value(p, np.array([[UP, RIGHT]] * 3)) == pytest.approx(p.upper_bound())
    assert brute_force_optimum(GridProblem(3, 2, 2, VALUES_3X3, token_pay="per_agent")) == pytest.approx(2 * one)
    assert GridProblem.build("edge", 5, 2, 3, token_pay="per_agent").per_agent
    assert not GridProblem.build("edge", 5, 2, 3).per_agent


def test_upper_bound_by_hand() -> None:
    # One agent, one step: the best square at distance <= 1 (the bound may count the start).
    assert problem_3x3(1, 1).upper_bound() == pytest.approx(0.8)
    # One agent, two steps: at most one token at distance 1 in step 1, and the best two overall.
    assert problem_3x3(1, 2).upper_bound() == pytest.approx(0.9 + 0.8)
    # Enough slots for every token within reach: everything.
    assert problem_3x3(5, 2).upper_bound() == pytest.approx(sum(VALUES_3X3))
    # Hall's condition binds: distance >= 2 tokens need step 2, one slot per agent there.
    v = np.zeros(9)
    v[[0, 2, 6, 8]] = 1.0
    assert upper_bound(v, problem_3x3(1, 1).distance(), agents=2, horizon=2) == pytest.approx(2.0)


@pytest.mark.parametrize("agents, horizon", [(1, 1), (1, 2), (1, 4), (2, 2), (2, 3), (3, 2)])
def test_upper_bound_is_never_below_brute_force_on_3x3(agents, horizon) -> None:
    p = problem_3x3(agents, horizon)
    best = brute_force_optimum(p)
    bound = p.upper_bound()
    assert bound >= best - 1e-12
    if horizon == 1:
        assert bound == pytest.approx(best)  # one step: the relaxation is exact


@pytest.mark.parametrize("token_pay", ["once", "per_agent"])
@settings(max_examples=12, deadline=None)
@given(
    values=st.lists(st.floats(0.0, 1.0), min_size=16, max_size=16),
    agents=st.integers(1, 2),
    horizon=st.integers(1, 3),
)
def test_upper_bound_dominates_brute_force_on_random_4x4(token_pay, values, agents, horizon) -> None:
    # Under either pay: eq. 11 read literally pays each agent on a token, and its bound is n times one agent's.
    p = GridProblem(4, agents, horizon, tuple(values), token_pay=token_pay)
    assert p.upper_bound() >= brute_force_optimum(p) - 1e-12


def test_bound_is_the_total_value_in_the_seeds_setting() -> None:
    for distribution in ("edge", "random"):
        p = GridProblem.build(distribution, 20, 40, 20)
        assert p.upper_bound() == pytest.approx(sum(p.values))


def test_brute_force_refuses_large_problems() -> None:
    with pytest.raises(ConfigError, match="brute force"):
        brute_force_optimum(problem_3x3(3, 3))
