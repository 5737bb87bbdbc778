"""The reward layer: hand-computed values, brute-force counterfactuals, alignment, shapes, errors.

Notation as in :mod:`quicr_traffic.rewards`: ``f_j(k) = w_j k exp(-k / c_j)`` and
``G(k) = sum_j f_j(k_j)``. The brute-force references below recount occupancy
from road lists in plain Python, so they share no code with the layer under test
except where a test says so (``system_utility`` as the definition of ``G``).
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quicr_traffic.errors import ConfigError, QuicrError
from quicr_traffic.rewards import (
    SCHEME_CODES,
    SCHEMES,
    agent_rewards,
    counterfactual_rewards,
    dl_counterfactual,
    occupancy,
    reward_tables,
    step_rewards,
    system_utility,
    utility_terms,
)

# --------------------------------------------------------------------------- references


def f(k: float, c: float, w: float) -> float:
    """``f_j(k)`` written out with math.exp."""
    return w * k * math.exp(-k / c)


def brute_g(roads: list[int], capacity: list[float], weight: list[float]) -> float:
    """``G`` of a list of driver roads, counted in plain Python."""
    counts = Counter(roads)
    return sum(f(counts.get(j, 0), c, w) for j, (c, w) in enumerate(zip(capacity, weight)))


@st.composite
def road_states(draw, min_drivers: int = 1, max_drivers: int = 12, max_roads: int = 6):
    """A road set and one road per driver: ``(road, capacity, weight)``."""
    m = draw(st.integers(1, max_roads))
    n = draw(st.integers(min_drivers, max_drivers))
    capacity = draw(st.lists(st.floats(0.25, 20.0), min_size=m, max_size=m))
    weight = draw(st.lists(st.floats(0.0, 10.0), min_size=m, max_size=m))
    road = draw(st.lists(st.integers(0, m - 1), min_size=n, max_size=n))
    return road, capacity, weight


# --------------------------------------------------------------------------- hand-computed values
#
# Two roads, c = [2, 1], w = [1, 3], drivers on roads [0, 0, 1], so k = [2, 1]:
#   f_0(2) = 1 * 2 * e^(-2/2) = 2 e^-1        f_0(1) = 1 * 1 * e^(-1/2) = e^-0.5
#   f_1(1) = 3 * 1 * e^(-1/1) = 3 e^-1        f_1(0) = 0
#   G(k)   = 2 e^-1 + 3 e^-1 = 5 e^-1

CAP = [2.0, 1.0]
WTS = [1.0, 3.0]
ROAD = [0, 0, 1]
E = math.exp


def test_global_hand_computed() -> None:
    g = 2 * E(-1) + 3 * E(-1)
    assert agent_rewards("global", ROAD, None, CAP, WTS) == pytest.approx([g, g, g], rel=1e-12)
    assert float(system_utility([2, 1], CAP, WTS)) == pytest.approx(g, rel=1e-12)


def test_local_hand_computed() -> None:
    # Each driver gets its own road's term f_j(k_j).
    expected = [2 * E(-1), 2 * E(-1), 3 * E(-1)]
    assert agent_rewards("local", ROAD, None, CAP, WTS) == pytest.approx(expected, rel=1e-12)


def test_quicr_hand_computed() -> None:
    # f_j(k_j) - f_j(k_j - 1): road 0 goes 2 -> 1, road 1 goes 1 -> 0.
    on_road0 = 2 * E(-1) - 1 * E(-0.5)
    on_road1 = 3 * E(-1) - 0.0
    assert agent_rewards("quicr", ROAD, None, CAP, WTS) == pytest.approx([on_road0, on_road0, on_road1], rel=1e-12)
    assert on_road0 == pytest.approx(0.129228, abs=1e-6)


def test_dl_hand_computed() -> None:
    # prev_road [0, 1, 0]: driver 0 stayed; driver 1 came 1 -> 0; driver 2 came 0 -> 1.
    g = 5 * E(-1)
    # driver 1 back on road 1: k = [1, 2]; f_0(1) = e^-0.5, f_1(2) = 3 * 2 * e^-2.
    driver1 = g - (1 * E(-0.5) + 6 * E(-2))
    # driver 2 back on road 0: k = [3, 0]; f_0(3) = 3 e^-1.5.
    driver2 = g - (3 * E(-1.5) + 0.0)
    out = agent_rewards("dl", ROAD, [0, 1, 0], CAP, WTS)
    assert out[0] == 0.0
    assert out[1:] == pytest.approx([driver1, driver2], rel=1e-12)


def test_per_driver_hand_computed() -> None:
    # w_j exp(-k_j / c_j): road 0: e^(-2/2); road 1: 3 e^(-1/1).
    expected = [E(-1), E(-1), 3 * E(-1)]
    assert agent_rewards("per_driver", ROAD, None, CAP, WTS) == pytest.approx(expected, rel=1e-12)


def test_utility_terms_and_occupancy_hand_computed() -> None:
    assert occupancy(ROAD, 2).tolist() == [2, 1]
    assert occupancy([[0, 0, 1], [1, 1, 1]], 3).tolist() == [[2, 1, 0], [0, 3, 0]]
    assert utility_terms([2, 1], CAP, WTS) == pytest.approx([2 * E(-1), 3 * E(-1)], rel=1e-12)
    # Real-valued counts are allowed here (the k - 1 counterfactual of a formula).
    assert utility_terms([0.5, 0.0], CAP, WTS) == pytest.approx([0.5 * E(-0.25), 0.0], rel=1e-12)


def test_reward_tables_hold_f_and_share() -> None:
    utility, share = reward_tables(3, CAP, WTS)
    assert utility.shape == share.shape == (2, 5)  # counts 0..4: one past n for dl's join
    for j in range(2):
        for x in range(5):
            assert utility[j, x] == pytest.approx(f(x, CAP[j], WTS[j]), rel=1e-12)
            assert share[j, x] == pytest.approx(WTS[j] * E(-x / CAP[j]), rel=1e-12)


# --------------------------------------------------------------------------- quicr and dl against brute force


@settings(deadline=None)
@given(road_states())
def test_quicr_is_marginal_of_own_road_and_removal_counterfactual(state) -> None:
    road, cap, wts = state
    m = len(cap)
    out = agent_rewards("quicr", road, None, cap, wts)
    k = Counter(road)
    g = float(system_utility(occupancy(road, m), cap, wts))
    for i, j in enumerate(road):
        marginal = f(k[j], cap[j], wts[j]) - f(k[j] - 1, cap[j], wts[j])
        without_i = road[:i] + road[i + 1 :]
        removed = g - float(system_utility(occupancy(without_i, m), cap, wts)) if without_i else g
        assert out[i] == pytest.approx(marginal, rel=1e-9, abs=1e-10)
        assert out[i] == pytest.approx(removed, rel=1e-9, abs=1e-10)


@st.composite
def moves(draw):
    """A state plus each driver's previous road, one step away or the same (clipped at the ends)."""
    road, cap, wts = draw(road_states())
    m = len(cap)
    step = draw(st.lists(st.sampled_from([-1, 0, 1]), min_size=len(road), max_size=len(road)))
    prev = [min(max(j + d, 0), m - 1) for j, d in zip(road, step)]
    return road, prev, cap, wts


@settings(deadline=None)
@given(moves())
def test_dl_is_zero_for_a_driver_who_stayed(move) -> None:
    road, prev, cap, wts = move
    out = agent_rewards("dl", road, prev, cap, wts)
    stayed = np.asarray(road) == np.asarray(prev)
    assert np.all(out[stayed] == 0.0)  # exactly zero, not merely small


@settings(deadline=None)
@given(moves())
def test_dl_equals_brute_force_counterfactual(move) -> None:
    road, prev, cap, wts = move
    out = agent_rewards("dl", road, prev, cap, wts)
    g = brute_g(road, cap, wts)
    for i, p in enumerate(prev):
        back = road[:i] + [p] + road[i + 1 :]  # k - e_j + e_p
        assert out[i] == pytest.approx(g - brute_g(back, cap, wts), rel=1e-9, abs=1e-10)


# --------------------------------------------------------------------------- alignment


@st.composite
def one_driver_changes(draw):
    """A state, a driver ``i`` and another road ``b`` for it (everyone else fixed)."""
    road, cap, wts = draw(road_states())
    i = draw(st.integers(0, len(road) - 1))
    b = draw(st.integers(0, len(cap) - 1))
    moved = list(road)
    moved[i] = b
    return road, moved, i, cap, wts


@settings(deadline=None)
@given(one_driver_changes())
def test_quicr_change_equals_change_in_g(change) -> None:
    before, after, i, cap, wts = change
    d_reward = agent_rewards("quicr", after, None, cap, wts)[i] - agent_rewards("quicr", before, None, cap, wts)[i]
    d_g = brute_g(after, cap, wts) - brute_g(before, cap, wts)
    assert d_reward == pytest.approx(d_g, rel=1e-9, abs=1e-10)


@settings(deadline=None)
@given(one_driver_changes(), st.data())
def test_dl_change_equals_change_in_g_for_a_fixed_previous_road(change, data) -> None:
    # Within one step, relative to the same counterfactual road p, dl is aligned (paper Sec. 3.4).
    before, after, i, cap, wts = change
    prev = data.draw(st.lists(st.integers(0, len(cap) - 1), min_size=len(before), max_size=len(before)))
    d_reward = agent_rewards("dl", after, prev, cap, wts)[i] - agent_rewards("dl", before, prev, cap, wts)[i]
    d_g = brute_g(after, cap, wts) - brute_g(before, cap, wts)
    assert d_reward == pytest.approx(d_g, rel=1e-9, abs=1e-10)


def test_local_is_not_aligned() -> None:
    # c = [1, 1], w = [1, 10]. Driver 0 alone on road 0, three others on the high-weight road 1.
    cap, wts = [1.0, 1.0], [1.0, 10.0]
    before, after = [0, 1, 1, 1], [1, 1, 1, 1]
    # before: local_0 = f_0(1) = e^-1 = 0.368;  G = e^-1 + 10 * 3 e^-3 = 1.862
    # after:  local_0 = f_1(4) = 10 * 4 e^-4 = 0.733;  G = 0.733
    local_before = agent_rewards("local", before, None, cap, wts)[0]
    local_after = agent_rewards("local", after, None, cap, wts)[0]
    assert local_before == pytest.approx(E(-1), rel=1e-12)
    assert local_after == pytest.approx(40 * E(-4), rel=1e-12)
    g_before, g_after = brute_g(before, cap, wts), brute_g(after, cap, wts)
    assert g_before == pytest.approx(E(-1) + 30 * E(-3), rel=1e-12)
    assert g_after == pytest.approx(40 * E(-4), rel=1e-12)
    assert local_after > local_before  # the driver's own reward rises...
    assert g_after < g_before  # ...while the system's falls: a tragedy of the commons
    # quicr sees the same move as the loss it is.
    q_before = agent_rewards("quicr", before, None, cap, wts)[0]
    q_after = agent_rewards("quicr", after, None, cap, wts)[0]
    assert q_after - q_before == pytest.approx(g_after - g_before, rel=1e-12)


def test_per_driver_is_not_aligned() -> None:
    # c = [1, 2], w = [1, 10]. Driver 0 alone on road 0 joins the three drivers on road 1.
    cap, wts = [1.0, 2.0], [1.0, 10.0]
    before, after = [0, 1, 1, 1], [1, 1, 1, 1]
    # share w_j e^(-k_j / c_j): before 1 * e^(-1/1) = 0.368, after 10 * e^(-4/2) = 1.353
    # G: before e^-1 + 10 * 3 e^(-3/2) = 7.062, after 10 * 4 e^(-4/2) = 5.413
    share_before = agent_rewards("per_driver", before, None, cap, wts)[0]
    share_after = agent_rewards("per_driver", after, None, cap, wts)[0]
    assert share_before == pytest.approx(E(-1), rel=1e-12)
    assert share_after == pytest.approx(10 * E(-2), rel=1e-12)
    g_before, g_after = brute_g(before, cap, wts), brute_g(after, cap, wts)
    assert g_before == pytest.approx(E(-1) + 30 * E(-1.5), rel=1e-12)
    assert g_after == pytest.approx(40 * E(-2), rel=1e-12)
    assert share_after > share_before
    assert g_after < g_before


def test_dl_differs_for_the_same_final_state_reached_from_different_roads() -> None:
    # Two trajectories end in the same state (so the same G) but came from different roads.
    cap, wts = [2.0, 1.0], [1.0, 3.0]
    road = [0, 0, 1]
    stayed = agent_rewards("dl", road, [0, 0, 1], cap, wts)
    arrived = agent_rewards("dl", road, [0, 0, 0], cap, wts)  # driver 2 came over from road 0
    assert agent_rewards("global", road, None, cap, wts)[2] == pytest.approx(5 * E(-1), rel=1e-12)  # G of both
    assert stayed[2] == 0.0
    # G([2, 1]) - G([3, 0]) = 5 e^-1 - 3 e^-1.5
    assert arrived[2] == pytest.approx(5 * E(-1) - 3 * E(-1.5), rel=1e-12)
    assert arrived[2] > 0.1
    # quicr does not depend on the path.
    assert agent_rewards("quicr", road, [0, 0, 0], cap, wts)[2] == agent_rewards("quicr", road, [0, 0, 1], cap, wts)[2]


def test_dl_is_not_aligned_through_time() -> None:
    # The Figure 1 argument on a line of four roads with one driver and T = 2.
    # c_j = 1 and w = [10, 9, 1, 8], so G(e_j) = w_j e^-1 ranks roads 0 > 1 > 3 > 2.
    # The driver starts on road 1. Its first move picks the intermediate road p in {0, 1, 2};
    # its second the final road j in {p - 1, p, p + 1}; only the final step is rewarded.
    # The value of p is the best final reward reachable from it.
    cap, wts = [1.0] * 4, [10.0, 9.0, 1.0, 8.0]

    def reachable(p: int) -> list[int]:
        return [j for j in (p - 1, p, p + 1) if 0 <= j < 4]

    def value(scheme: str, p: int) -> float:
        return max(float(agent_rewards(scheme, [j], [p], cap, wts)[0]) for j in reachable(p))

    g_value = {p: value("global", p) for p in (0, 1, 2)}
    dl_value = {p: value("dl", p) for p in (0, 1, 2)}
    quicr_value = {p: value("quicr", p) for p in (0, 1, 2)}
    # G: roads 0 and 1 both reach road 0 (10 e^-1); road 2 reaches at best road 1 (9 e^-1).
    assert g_value == pytest.approx({0: 10 * E(-1), 1: 10 * E(-1), 2: 9 * E(-1)}, rel=1e-12)
    # dl measures against the intermediate road: max_j G(e_j) - G(e_p).
    assert dl_value == pytest.approx({0: 0.0, 1: E(-1), 2: 8 * E(-1)}, abs=1e-12)
    assert max(dl_value, key=dl_value.get) == 2  # dl's learner detours via the worst road...
    assert g_value[2] < g_value[0]  # ...which costs G
    # quicr's values rank the intermediate roads exactly as G does (here they are equal: n = 1).
    assert quicr_value == pytest.approx(g_value, rel=1e-12)


# --------------------------------------------------------------------------- batches and k


@pytest.mark.parametrize("scheme", SCHEMES)
def test_batched_rows_equal_per_trial_calls(scheme: str) -> None:
    rng = np.random.default_rng(7)
    cap, wts = rng.uniform(0.5, 6.0, 5), rng.uniform(0.0, 10.0, 5)
    road = rng.integers(0, 5, (4, 11))
    prev = np.clip(road + rng.integers(-1, 2, road.shape), 0, 4)
    batched = agent_rewards(scheme, road, prev, cap, wts)
    assert batched.shape == (4, 11) and batched.dtype == np.float64
    for t in range(4):
        np.testing.assert_array_equal(batched[t], agent_rewards(scheme, road[t], prev[t], cap, wts))
    # Two leading axes behave the same as one.
    deep = agent_rewards(scheme, road.reshape(2, 2, 11), prev.reshape(2, 2, 11), cap, wts)
    np.testing.assert_array_equal(deep.reshape(4, 11), batched)


def test_global_broadcasts_each_trials_g_to_its_drivers() -> None:
    rng = np.random.default_rng(3)
    cap, wts = rng.uniform(0.5, 6.0, 4), rng.uniform(0.0, 10.0, 4)
    road = rng.integers(0, 4, (3, 9))
    out = agent_rewards("global", road, None, cap, wts)
    assert out.shape == (3, 9)
    g = system_utility(occupancy(road, 4), cap, wts)
    assert g.shape == (3,)
    np.testing.assert_allclose(out, np.broadcast_to(g[:, None], (3, 9)), rtol=1e-12)
    for t in range(3):
        assert np.all(out[t] == out[t, 0])
        assert out[t, 0] == pytest.approx(brute_g(road[t].tolist(), cap.tolist(), wts.tolist()), rel=1e-12)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_passing_k_or_tables_changes_nothing(scheme: str) -> None:
    rng = np.random.default_rng(11)
    cap, wts = rng.uniform(0.5, 6.0, 6), rng.uniform(0.0, 10.0, 6)
    road = rng.integers(0, 6, (5, 13))
    prev = np.clip(road + rng.integers(-1, 2, road.shape), 0, 5)
    plain = agent_rewards(scheme, road, prev, cap, wts)
    k = occupancy(road, 6)
    np.testing.assert_array_equal(agent_rewards(scheme, road, prev, cap, wts, k=k), plain)
    np.testing.assert_array_equal(agent_rewards(scheme, road, prev, cap, wts, k=k.astype(float)), plain)
    tables = reward_tables(13, cap, wts)
    np.testing.assert_array_equal(agent_rewards(scheme, road, prev, cap, wts, k=k, tables=tables), plain)


def test_system_utility_of_a_batch() -> None:
    k = np.array([[[2, 1], [0, 3]], [[3, 0], [1, 2]]])
    g = system_utility(k, CAP, WTS)
    assert g.shape == (2, 2)
    assert g[0, 1] == pytest.approx(f(0, 2, 1) + f(3, 1, 3), rel=1e-12)
    assert g[1, 0] == pytest.approx(3 * E(-1.5), rel=1e-12)


# --------------------------------------------------------------------------- step rewards


@pytest.mark.parametrize("scheme", SCHEMES)
def test_step_rewards_zero_before_the_last_step(scheme: str) -> None:
    road, prev = [[0, 0, 1], [1, 1, 0]], [[0, 1, 0], [1, 0, 0]]
    for step in range(4):
        out = step_rewards(scheme, road, prev, CAP, WTS, step=step, horizon=5)
        assert out.shape == (2, 3)
        assert np.all(out == 0.0)
    final = step_rewards(scheme, road, prev, CAP, WTS, step=4, horizon=5)
    np.testing.assert_array_equal(final, agent_rewards(scheme, road, prev, CAP, WTS))
    assert np.any(final != 0.0)


def test_step_rewards_single_step_is_the_last_step() -> None:
    out = step_rewards("quicr", ROAD, None, CAP, WTS, step=0, horizon=1)
    np.testing.assert_array_equal(out, agent_rewards("quicr", ROAD, None, CAP, WTS))


def test_step_rewards_passes_k_through() -> None:
    k = occupancy(ROAD, 2)
    out = step_rewards("local", ROAD, None, CAP, WTS, step=2, horizon=3, k=k)
    np.testing.assert_array_equal(out, agent_rewards("local", ROAD, None, CAP, WTS))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"step": 0, "horizon": 0}, "horizon"),
        ({"step": 3, "horizon": 3}, "step"),
        ({"step": -1, "horizon": 3}, "step"),
    ],
)
def test_step_rewards_bad_step_or_horizon(kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        step_rewards("quicr", ROAD, None, CAP, WTS, **kwargs)


def test_step_rewards_checks_the_scheme_before_the_last_step() -> None:
    with pytest.raises(ConfigError, match="scheme"):
        step_rewards("nope", ROAD, None, CAP, WTS, step=0, horizon=3)


@pytest.mark.parametrize(
    "road, capacity, weight, match",
    [
        ([0, 0, 1], [0.0, 1.0], [1.0, 3.0], "capacity"),
        ([0, 0, 1], [2.0, 1.0], [-1.0, 3.0], "weight"),
        ([0, 0, 5], [2.0, 1.0], [1.0, 3.0], "road"),
    ],
)
def test_step_rewards_validates_inputs_at_every_step(road, capacity, weight, match) -> None:
    with pytest.raises(ConfigError, match=match):
        step_rewards("quicr", road, None, capacity, weight, step=0, horizon=3)


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "capacity, weight, match",
    [
        ([0.0, 1.0], [1.0, 1.0], "capacity"),
        ([2.0, -1.0], [1.0, 1.0], "capacity"),
        ([2.0, float("nan")], [1.0, 1.0], "capacity"),
        ([2.0, 1.0], [1.0, -0.5], "weight"),
        ([2.0, 1.0], [1.0, float("inf")], "weight"),
        ([2.0, 1.0, 3.0], [1.0, 1.0], "same length"),
        ([], [], "capacity"),
        ([[2.0, 1.0]], [[1.0, 1.0]], "capacity"),
    ],
)
def test_bad_road_set_raises(capacity, weight, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        agent_rewards("quicr", [0, 0], None, capacity, weight)


@pytest.mark.parametrize("road", [[0, 2], [-1, 0], [[0, 1], [1, 7]]])
def test_road_index_out_of_range_raises(road) -> None:
    with pytest.raises(ConfigError, match=r"^road holds road index"):
        agent_rewards("local", road, None, CAP, WTS)


def test_prev_road_out_of_range_raises_for_dl() -> None:
    with pytest.raises(ConfigError, match=r"^prev_road holds road index 2"):
        agent_rewards("dl", [0, 1], [0, 2], CAP, WTS)


def test_dl_needs_a_prev_road_of_the_same_shape() -> None:
    with pytest.raises(ConfigError, match="prev_road is required"):
        agent_rewards("dl", [0, 1], None, CAP, WTS)
    with pytest.raises(ConfigError, match="prev_road shape"):
        agent_rewards("dl", [0, 1], [0], CAP, WTS)


@pytest.mark.parametrize(
    "road, match",
    [
        (0, "road must be an array"),
        ([0.0, 1.0], "road must hold integer"),
        ([True, False], "road must hold integer"),
        (np.zeros((2, 0), dtype=int), "road must hold at least one driver"),
    ],
)
def test_malformed_road_raises(road, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        agent_rewards("local", road, None, CAP, WTS)


@pytest.mark.parametrize("scheme", ["Global", "difference", "", "q"])
def test_unknown_scheme_raises(scheme: str) -> None:
    with pytest.raises(ConfigError, match="scheme must be one of"):
        agent_rewards(scheme, ROAD, None, CAP, WTS)


@pytest.mark.parametrize(
    "k, match",
    [
        ([2, 1, 0], "k must have shape"),
        ([1.5, 1.5], "whole vehicle counts"),
        ([4, 1], "does not count the drivers. roads"),
    ],
)
def test_bad_k_raises(k, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        agent_rewards("quicr", ROAD, None, CAP, WTS, k=k)


def test_tables_too_small_raise() -> None:
    with pytest.raises(ConfigError, match="tables"):
        agent_rewards("quicr", ROAD, None, CAP, WTS, tables=reward_tables(1, CAP, WTS))


@pytest.mark.parametrize("scheme", SCHEMES)
def test_negative_k_raises(scheme: str) -> None:
    with pytest.raises(ConfigError, match="k"):
        agent_rewards(scheme, [1, 1], [1, 1], [1.0, 1.0], [1.0, 1.0], k=[-1, 2])


def test_k_inconsistent_with_road_raises() -> None:
    with pytest.raises(ConfigError, match="k"):
        agent_rewards("quicr", [0, 1], None, [1.0, 1.0], [1.0, 1.0], k=[0, 2])


def test_prev_road_of_wrong_shape_raises_config_error_for_any_scheme() -> None:
    with pytest.raises(ConfigError, match="prev_road"):
        agent_rewards("quicr", [0, 1], [0, 1, 1], CAP, WTS)


def test_config_error_is_a_value_error_and_a_quicr_error() -> None:
    with pytest.raises(ValueError):
        agent_rewards("quicr", ROAD, None, [0.0, 1.0], WTS)
    with pytest.raises(QuicrError):
        agent_rewards("quicr", ROAD, None, [0.0, 1.0], WTS)


# --------------------------------------------------------------------------- the dl counterfactual road


def test_dl_counterfactual_fixed_road_hand_computed() -> None:
    # Drivers on [0, 0, 1] (k = [2, 1]), counterfactual road 1 for everyone.
    utility, share = reward_tables(3, CAP, WTS)
    fn = dl_counterfactual("road", 1)
    out = fn(np.array(ROAD), np.array([1, 1, 1]), np.array([2, 1]), utility, share)
    g = 5 * E(-1)
    # a road-0 driver moved to road 1: k = [1, 2]; G = e^-0.5 + 6 e^-2.
    on_road0 = g - (E(-0.5) + 6 * E(-2))
    assert out == pytest.approx([on_road0, on_road0, 0.0], rel=1e-12)
    assert out[2] == 0.0  # a driver already on the counterfactual road is paid 0
    assert fn.__name__ == "dl_road1"


def test_dl_counterfactual_ignores_the_previous_road() -> None:
    utility, share = reward_tables(3, CAP, WTS)
    fn = dl_counterfactual("road", 0)
    k = np.array([2, 1])
    a = fn(np.array(ROAD), np.array([0, 1, 0]), k, utility, share)
    b = fn(np.array(ROAD), np.array([1, 1, 1]), k, utility, share)
    assert np.array_equal(a, b)
    # ...and equals the built-in dl when every previous road is road 0.
    assert np.array_equal(a, agent_rewards("dl", ROAD, [0, 0, 0], CAP, WTS))


def test_dl_counterfactual_previous_is_the_builtin_scheme() -> None:
    utility, share = reward_tables(3, CAP, WTS)
    out = dl_counterfactual("previous")(np.array(ROAD), np.array([0, 1, 0]), np.array([2, 1]), utility, share)
    assert np.array_equal(out, agent_rewards("dl", ROAD, [0, 1, 0], CAP, WTS))


@settings(deadline=None)
@given(road_states(), st.data())
def test_dl_counterfactual_equals_brute_force(state, data) -> None:
    road, cap, wts = state
    c = data.draw(st.integers(0, len(cap) - 1))
    utility, share = reward_tables(len(road), cap, wts)
    k = occupancy(road, len(cap))
    out = dl_counterfactual("road", c)(np.array(road), np.array(road), k, utility, share)
    g = brute_g(road, cap, wts)
    for i, j in enumerate(road):
        moved = list(road)
        moved[i] = c
        assert out[i] == pytest.approx(g - brute_g(moved, cap, wts), rel=1e-9, abs=1e-9)


def test_dl_counterfactual_rejects_bad_arguments() -> None:
    with pytest.raises(ConfigError, match="kind"):
        dl_counterfactual("start")
    with pytest.raises(ConfigError, match="road"):
        dl_counterfactual("road", -1)
    utility, share = reward_tables(3, CAP, WTS)
    with pytest.raises(ConfigError, match="below the 2 roads"):
        dl_counterfactual("road", 2)(np.array(ROAD), np.array(ROAD), np.array([2, 1]), utility, share)


# --------------------------------------------------------------------------- measured counterfactuals


@settings(deadline=None)
@given(moves())
def test_counterfactual_rewards_with_the_models_values_are_the_models_rewards(move) -> None:
    # The measured path (SUMO's re-simulations) and the model path compute one formula: fed
    # the model's own G(k), f_j, shares, G(k - e_j) and G(k - e_j + e_p), the measured one
    # reproduces every scheme's model reward.
    road, prev, cap, wts = move
    m = len(cap)
    k = np.bincount(road, minlength=m)
    factual = brute_g(road, cap, wts)
    lane_term = np.array([f(k[j], c, w) for j, (c, w) in enumerate(zip(cap, wts))])
    own = np.array([wts[j] * math.exp(-k[j] / cap[j]) for j in road])
    removed = np.full(m, np.nan)
    moved = np.full((m, m), np.nan)
    for i, (j, p) in enumerate(zip(road, prev)):
        removed[j] = brute_g(road[:i] + road[i + 1:], cap, wts)
        if j != p:
            moved[j, p] = brute_g(road[:i] + [p] + road[i + 1:], cap, wts)
    for scheme in SCHEMES:
        expected = agent_rewards(scheme, road, prev, cap, wts)
        got = counterfactual_rewards(SCHEME_CODES[scheme], road, prev, factual, lane_term, own, removed, moved)
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-10)


def test_utility_refuses_road_sets_and_counts_of_other_lengths():
    from quicr_traffic.errors import ConfigError
    from quicr_traffic.rewards import system_utility

    with pytest.raises(ConfigError, match="k must have 1 roads"):
        system_utility(np.array([1, 2]), [1.0], [1.0])  # numpy alone would stretch the one road over two
    with pytest.raises(ConfigError, match="capacity and weight must be 1-D of one length"):
        system_utility(np.array([1, 2, 3]), [1.0, 2.0, 3.0], [1.0, 1.0])
    assert float(system_utility(np.array([1, 2]), [1.0, 2.0], [1.0, 1.0])) == pytest.approx(
        np.exp(-1.0) + 2 * np.exp(-1.0))
