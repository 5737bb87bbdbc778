"""The grid world's token rewards in the reward layer: observation semantics and hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quicr_traffic.gridworld import RIGHT, GridProblem, step_outcome, transition_table
from quicr_traffic.rewards import SCHEME_CODES, token_rewards, token_step_value

VALUES = np.array([(s + 1) / 10 for s in range(9)])  # 3 x 3, square s holds (s + 1) / 10
TABLE = transition_table(3)


def rewards_of(scheme: str, previous, square, remaining=VALUES, per_agent: bool = False) -> np.ndarray:
    square = np.asarray(square, dtype=np.int64)
    count, occupied = step_outcome(square, 9)
    cf = TABLE[np.asarray(previous, dtype=np.int64), RIGHT]
    return token_rewards(SCHEME_CODES[scheme], square, cf, count, occupied, np.asarray(remaining, dtype=float),
                         per_agent)


def test_two_agents_on_one_new_token_pay_once_globally_twice_locally_and_never_under_quicr() -> None:
    # Both move up from the centre (4) onto square 7 (0.8), unobserved.
    g = rewards_of("global", [4, 4], [7, 7])
    assert g.tolist() == [0.8, 0.8]  # the system reward counts the token once
    assert rewards_of("local", [4, 4], [7, 7]).tolist() == [0.8, 0.8]  # each agent is paid in full
    assert rewards_of("quicr", [4, 4], [7, 7]).tolist() == [0.0, 0.0]  # removing either leaves it observed
    # dl: action 0 (right) would have put each on 5, where it would have observed 0.6 alone.
    assert rewards_of("dl", [4, 4], [7, 7]) == pytest.approx([-0.6, -0.6])


def test_eq_11_read_literally_pays_every_agent_on_a_new_token() -> None:
    # Both move up from the centre (4) onto square 7 (0.8), unobserved: r_t = 2 × 0.8.
    assert rewards_of("global", [4, 4], [7, 7], per_agent=True).tolist() == [1.6, 1.6]
    assert rewards_of("local", [4, 4], [7, 7], per_agent=True).tolist() == [0.8, 0.8]
    # Removing one agent removes its 0.8 only: QUICR's reward is local Q's.
    assert rewards_of("quicr", [4, 4], [7, 7], per_agent=True).tolist() == [0.8, 0.8]
    # dl: on 5 instead each would be paid 0.6, whoever else is there.
    assert rewards_of("dl", [4, 4], [7, 7], per_agent=True) == pytest.approx([0.2, 0.2])
    # Three agents, two on 5 (0.6) and one on 7 (0.8): 2 × 0.6 + 0.8. Agents 0 and 1 took action 0: dl = 0.
    # Agent 2 on 5 instead would be paid 0.6 beside the two already there: 0.8 − 0.6.
    assert rewards_of("global", [4, 4, 4], [5, 5, 7], per_agent=True) == pytest.approx([2.0] * 3)
    assert rewards_of("dl", [4, 4, 4], [5, 5, 7], per_agent=True) == pytest.approx([0.0, 0.0, 0.2])
    # An observed token still pays nobody.
    remaining = VALUES.copy()
    remaining[7] = 0.0
    for scheme in ("global", "local", "quicr"):
        assert rewards_of(scheme, [4, 4], [7, 7], remaining, per_agent=True).tolist() == [0.0, 0.0]


def test_an_observed_token_pays_nothing_under_any_scheme() -> None:
    remaining = VALUES.copy()
    remaining[7] = 0.0
    for scheme in ("global", "local", "quicr"):
        assert rewards_of(scheme, [4], [7], remaining).tolist() == [0.0]


def test_hand_computed_3x3_step_for_every_scheme() -> None:
    # Three agents from the centre: 0 and 1 go right to 5 (0.6), 2 goes up to 7 (0.8).
    prev, square = [4, 4, 4], [5, 5, 7]
    assert rewards_of("global", prev, square) == pytest.approx([1.4, 1.4, 1.4])
    assert rewards_of("local", prev, square) == pytest.approx([0.6, 0.6, 0.8])
    assert rewards_of("quicr", prev, square) == pytest.approx([0.0, 0.0, 0.8])
    # dl: agents 0 and 1 took action 0, so their counterfactual is the fact: 0. Agent 2 on 5
    # instead would join two agents there and add nothing: 0.8 - 0.
    assert rewards_of("dl", prev, square) == pytest.approx([0.0, 0.0, 0.8])

    # Next step, 5 and 7 observed. From [5, 5, 7]: agent 0 up to 8 (0.9), agent 1 left to 4
    # (0.5), agent 2 right to 8.
    remaining = VALUES.copy()
    remaining[[5, 7]] = 0.0
    prev, square = [5, 5, 7], [8, 4, 8]
    assert rewards_of("global", prev, square, remaining) == pytest.approx([1.4] * 3)
    assert rewards_of("local", prev, square, remaining) == pytest.approx([0.9, 0.5, 0.9])
    assert rewards_of("quicr", prev, square, remaining) == pytest.approx([0.0, 0.5, 0.0])
    # dl: from 5 (the right wall) action 0 stays on 5, already observed: agent 0 loses nothing
    # it alone observed (0), agent 1 alone on 4: 0.5 - 0. Agent 2's action 0 from 7 is 8: the fact.
    assert rewards_of("dl", prev, square, remaining) == pytest.approx([0.0, 0.5, 0.0])


def test_dl_subtracts_the_token_action_0_would_have_observed() -> None:
    # One agent up from the centre to 7 (0.8); right would have observed 5 (0.6) alone.
    assert rewards_of("dl", [4], [7]) == pytest.approx([0.8 - 0.6])
    # If another agent is already on 5, the counterfactual adds nothing there.
    assert rewards_of("dl", [4, 4], [7, 5]) == pytest.approx([0.8, 0.0])


def test_step_value_sums_distinct_squares_once_or_once_per_agent() -> None:
    count, occupied = step_outcome(np.array([5, 7, 5], dtype=np.int64), 9)
    assert token_step_value(occupied, VALUES, count, False) == pytest.approx(1.4)
    assert token_step_value(occupied, VALUES, count, True) == pytest.approx(2 * 0.6 + 0.8)
    assert token_step_value(np.array([], dtype=np.int64), VALUES, np.zeros(9, dtype=np.int64), True) == 0.0


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_counterfactual_rewards_match_recomputing_the_system_reward(data) -> None:
    """quicr and dl equal r_t minus r_t recomputed from scratch with agent i moved (O(n) vs brute force), with a
    token paid once or once per agent on it."""
    per_agent = data.draw(st.booleans())
    side = data.draw(st.integers(2, 5))
    n = data.draw(st.integers(1, 7))
    p = GridProblem.build("edge", side, n, 1)
    squares = side * side
    previous = np.array(data.draw(st.lists(st.integers(0, squares - 1), min_size=n, max_size=n)), dtype=np.int64)
    actions = np.array(data.draw(st.lists(st.integers(0, 3), min_size=n, max_size=n)), dtype=np.int64)
    observed = np.array(data.draw(st.lists(st.booleans(), min_size=squares, max_size=squares)))
    remaining = np.where(observed, 0.0, p.token_values)
    square = p.next_square[previous, actions]
    cf = p.next_square[previous, RIGHT]

    def system(squares_now: np.ndarray) -> float:
        if per_agent:  # eq. 11 as written: sum over agents i of the unobserved token under i
            return float(sum(remaining[x] for x in squares_now.tolist()))
        return float(sum(remaining[x] for x in set(squares_now.tolist())))

    count, occupied = step_outcome(square, squares)
    r = system(square)
    assert token_step_value(occupied, remaining, count, per_agent) == pytest.approx(r)
    quicr, dl, local = (token_rewards(SCHEME_CODES[scheme], square, cf, count, occupied, remaining, per_agent)
                        for scheme in ("quicr", "dl", "local"))
    for i in range(n):
        others = np.delete(square, i)
        assert quicr[i] == pytest.approx(r - system(others))
        assert dl[i] == pytest.approx(r - system(np.append(others, cf[i])))
        assert local[i] == remaining[square[i]]
    # A "stay" under action 0 (the agent moved right, or bumped the right wall doing so) gets dl = 0.
    assert np.all(dl[actions == RIGHT] == 0.0)
    # The QUICR rewards never sum to more than the system reward: shared tokens pay nobody.
    assert quicr.sum() <= r + 1e-12
