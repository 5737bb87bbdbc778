"""The grid world's token rewards in the reward layer: observation semantics and hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quicr_traffic.gridworld import DOWN, LEFT, RIGHT, UP, GridProblem, episode_value, step_outcome, transition_table
from quicr_traffic.rewards import GRID_SCHEMES, SCHEME_CODES, token_rewards, token_step_value, track_sole_observers

VALUES = np.array([(s + 1) / 10 for s in range(9)])  # 3 x 3, square s holds (s + 1) / 10
TABLE = transition_table(3)
#: No token has a sole first observer yet (the state of ``quicr_episode`` at the start of an episode).
NO_SOLE = np.full(9, -1, dtype=np.int64)


def rewards_of(scheme: str, previous, square, remaining=VALUES, per_agent: bool = False) -> np.ndarray:
    square = np.asarray(square, dtype=np.int64)
    count, occupied = step_outcome(square, 9)
    cf = TABLE[np.asarray(previous, dtype=np.int64), RIGHT]
    return token_rewards(SCHEME_CODES[scheme], square, cf, count, occupied, np.asarray(remaining, dtype=float),
                         per_agent, NO_SOLE, VALUES)


def episode_rewards(problem: GridProblem, scheme: str, actions) -> np.ndarray:
    """Every step's rewards of an episode in which agent i takes ``actions[i, t]``, shape ``(n, T)``: the reward
    layer driven as the engines drive it (rewards, then the per-token state, then the tokens marked observed)."""
    actions = np.asarray(actions, dtype=np.int64)
    remaining = problem.token_values.copy()
    sole = np.full(problem.squares, -1, dtype=np.int64)
    square = np.full(problem.agents, problem.start, dtype=np.int64)
    out = np.empty(actions.shape)
    for t in range(actions.shape[1]):
        new = problem.next_square[square, actions[:, t]]
        count, occupied = step_outcome(new, problem.squares)
        out[:, t] = token_rewards(SCHEME_CODES[scheme], new, problem.next_square[square, RIGHT], count, occupied,
                                  remaining, problem.per_agent, sole, problem.token_values)
        track_sole_observers(sole, new, count, occupied, remaining)
        remaining[occupied] = 0.0
        square = new
    return out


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
    quicr, dl, local = (token_rewards(SCHEME_CODES[scheme], square, cf, count, occupied, remaining, per_agent,
                                      np.full(squares, -1, dtype=np.int64), p.token_values)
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


# --------------------------------------------------------------------------- quicr_episode: i absorbed for the episode
# Three agents on the 3 x 3 grid of VALUES from the centre (4): square s holds (s + 1) / 10. Each case gives the moves
# (one row per agent) and every step's rewards by hand, row per agent, paid once and once per agent on the token.
EPISODES = {
    # Agents 0 and 1 reach 7 (0.8) together: neither is paid for it, under quicr or quicr_episode (the other still
    # observes it at that step); then each takes a token of its own, which nobody else ever reaches.
    "together": ([[UP, RIGHT], [UP, LEFT]],
                 [[0.0, 0.9], [0.0, 0.7]],
                 [[0.8, 0.9], [0.8, 0.7]]),
    # Agent 0 alone takes 5 (0.6) at step 0, agent 1 reaches it at step 2: in the world without agent 0, agent 1
    # would have been paid 0.6 then, so agent 0 is charged 0.6 at step 2 (0.8 for 7 − 0.6). Agent 0's 8 and 7 and
    # agent 1's 3 and 4 are never reached by the other: no charge for them.
    "taken early": ([[RIGHT, UP, LEFT], [LEFT, RIGHT, RIGHT]],
                    [[0.6, 0.9, 0.2], [0.4, 0.5, 0.0]],
                    [[0.6, 0.9, 0.2], [0.4, 0.5, 0.0]]),
    # Agents 1 and 2 together reach 5, taken alone by agent 0 at step 0: charged its value once, or (paid per
    # agent) once for each of the two, who would both have been paid it then: 0.8 − 2 × 0.6.
    "two arrive": ([[RIGHT, UP, LEFT], [LEFT, RIGHT, RIGHT], [LEFT, RIGHT, RIGHT]],
                   [[0.6, 0.9, 0.2], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
                   [[0.6, 0.9, 0.8 - 1.2], [0.4, 0.5, 0.0], [0.4, 0.5, 0.0]]),
    # Agents 0 and 1 share 5 and agents 0 and 2 share 8; agent 2 alone took 7 at step 0, which agent 0 reaches at
    # step 2: agent 2 is charged 0.8 then. Agent 2 back on 5 at step 2, first observed by two agents together,
    # charges nobody.
    "three": ([[RIGHT, UP, LEFT], [RIGHT, DOWN, LEFT], [UP, RIGHT, DOWN]],
              [[0.0, 0.0, 0.0], [0.0, 0.3, 0.2], [0.8, 0.0, -0.8]],
              [[0.6, 0.9, 0.0], [0.6, 0.3, 0.2], [0.8, 0.9, -0.8]]),
}


@pytest.mark.parametrize("per_agent", [False, True], ids=["once", "per_agent"])
@pytest.mark.parametrize("case", list(EPISODES))
def test_quicr_episode_by_hand(case: str, per_agent: bool) -> None:
    moves, once, literal = EPISODES[case]
    p = GridProblem(3, len(moves), len(moves[0]), tuple(VALUES), "per_agent" if per_agent else "once")
    got = episode_rewards(p, "quicr_episode", moves)
    assert got == pytest.approx(np.array(literal if per_agent else once), abs=1e-12)
    # Agent by agent, the episode's rewards sum to G − G_{-i}; quicr's differ from them only by the charges.
    quicr = episode_rewards(p, "quicr", moves)
    charges = {"together": [], "taken early": [(0, 2)], "two arrive": [(0, 2)], "three": [(2, 2)]}[case]
    assert {(int(i), int(t)) for i, t in zip(*np.nonzero(np.abs(quicr - got) > 1e-12))} == set(charges)


def test_quicr_episode_by_hand_against_g_without_the_agent() -> None:
    # "three", paid once: G = 0.6 + 0.8 + 0.9 + 0.3 + 0.2 = 2.8; without agent 0 or agent 2 the others still observe
    # every token (G_{-i} = 2.8, so both sum to 0); without agent 1, tokens 2 (0.3) and 1 (0.2) go: 0.5.
    moves = np.array(EPISODES["three"][0])
    p = GridProblem(3, 3, 3, tuple(VALUES))
    assert episode_value(p, moves) == pytest.approx(2.8)
    assert episode_rewards(p, "quicr_episode", moves).sum(axis=1) == pytest.approx([0.0, 0.5, 0.0], abs=1e-12)


def g_without(p: GridProblem, actions: np.ndarray, i: int) -> float:
    """G_{-i} by brute force: the episode replayed from the others' actions, agent i deleted (it observes nothing)."""
    if p.agents == 1:
        return 0.0
    rest = GridProblem(p.side, p.agents - 1, p.horizon, p.values, p.token_pay)
    return episode_value(rest, np.delete(actions, i, axis=0))


@settings(max_examples=80, deadline=None)
@given(st.data())
def test_quicr_episode_sums_to_the_episode_difference_reward(data) -> None:
    """For random small episodes, each agent's quicr_episode rewards sum to G − G_{-i}, G_{-i} computed by replaying
    the episode without agent i; paid once or once per agent on a token; token values with zeros among them."""
    side = data.draw(st.integers(2, 4))
    n = data.draw(st.integers(1, 4))
    horizon = data.draw(st.integers(1, 6))
    values = data.draw(st.lists(st.sampled_from([0.0, 0.25, 0.5, 1.0]), min_size=side * side, max_size=side * side))
    p = GridProblem(side, n, horizon, tuple(values), data.draw(st.sampled_from(["once", "per_agent"])))
    actions = np.array(data.draw(st.lists(st.lists(st.integers(0, 3), min_size=horizon, max_size=horizon),
                                          min_size=n, max_size=n)))
    g = episode_value(p, actions)
    got = episode_rewards(p, "quicr_episode", actions).sum(axis=1)
    assert got == pytest.approx([g - g_without(p, actions, i) for i in range(n)], abs=1e-9)
    # The per-step system reward of every scheme's layer is the one G sums, so global's rewards sum to G.
    assert episode_rewards(p, "global", actions)[0].sum() == pytest.approx(g, abs=1e-9)


def test_the_grid_schemes_have_codes_and_the_road_model_has_no_quicr_episode() -> None:
    from quicr_traffic.errors import ConfigError
    from quicr_traffic.rewards import SCHEMES, scheme_function

    assert GRID_SCHEMES == ("global", "local", "quicr", "dl", "quicr_episode")
    assert SCHEME_CODES["quicr_episode"] == 5 and len(set(SCHEME_CODES.values())) == len(SCHEME_CODES)
    assert "quicr_episode" not in SCHEMES
    with pytest.raises(ConfigError, match="scheme must be one of"):
        scheme_function("quicr_episode")
