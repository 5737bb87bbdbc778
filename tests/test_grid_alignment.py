"""Measured alignment and sensitivity on the grid world: hand-computed deviations, identities, properties, learned
policies.

The references replay episodes with their own loop over the reward layer (:func:`episode_rewards_ref`, the engines'
order: rewards, then the per-token state, then the tokens marked observed) and compute ``G_{-i}`` by replaying the
episode without the agent (:func:`g_without`), so they share no code with the module under test but the reward layer.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quicr_traffic.errors import ConfigError
from quicr_traffic.grid_alignment import (
    COLUMNS,
    DEFAULT_SCHEMES,
    Deviations,
    GridEpisodeSample,
    alignment_by_step,
    deviate,
    deviation_effects,
    draw_deviations,
    episode_returns,
    episode_rewards,
    learned_alignment,
    measure,
    paths,
    play_learned_episodes,
    random_policy_episodes,
    sample_learned_episodes,
    summarize,
)
from quicr_traffic.gridworld import DOWN, LEFT, RIGHT, UP, GridProblem, episode_value
from quicr_traffic.learners import LearningConfig, train_grid
from quicr_traffic.rewards import GRID_SCHEMES
from tests.test_token_rewards import episode_rewards as token_reference_rewards

# --------------------------------------------------------------------------- references

#: Every step's rewards of one episode, shape ``(n, T)``: the reward layer driven as the engines drive it, the
#: token-reward tests' own reference (independent of the module under test).
episode_rewards_ref = token_reference_rewards



def g_without(p: GridProblem, actions: np.ndarray, i: int) -> float:
    """``G_{-i}``: the episode replayed from the others' actions, agent i deleted (it observes nothing)."""
    if p.agents == 1:
        return 0.0
    rest = GridProblem(p.side, p.agents - 1, p.horizon, p.values, p.token_pay)
    return episode_value(rest, np.delete(actions, i, axis=0))


# --------------------------------------------------------------------------- a hand-computed case
#
# 3 x 3 grid, square s = 3 y + x holds (s + 1) / 10; both agents start on the centre 4:
#     6 (.7)  7 (.8)  8 (.9)
#     3 (.4)  4 (.5)  5 (.6)
#     0 (.1)  1 (.2)  2 (.3)
# Recorded (T = 3): agent 0 right, down, left: 5, 2, 1; agent 1 up, right, down: 7, 8, 5.
#   step 0, [5, 7]: r = 1.4; local = quicr = [.6, .8]; dl [0 (took action 0), .8 (5 is taken: nothing to join)].
#   step 1, [2, 8]: r = 1.2; local = quicr = [.3, .9]; dl [.3 (right of 5 is the wall, 5 observed), 0 (took right)].
#   step 2, [1, 5]: r = .2 (5 observed); local = quicr = [.2, 0]; dl [.2, 0] (right of 2 and of 8: walls, observed).
#     quicr_episode: agent 0 alone took 5 at step 0 and agent 1 now stands on it: agent 0 is charged .6.
#   G = 2.8; returns global [2.8, 2.8], local = quicr [1.1, 1.7], dl [.5, .8],
#   quicr_episode [.6 + .3 + .2 - .6, 1.7] = [.5, 1.7] = [G - G_{-0}, G - G_{-1}] = [2.8 - 2.3, 2.8 - 1.1].
V3 = tuple((s + 1) / 10 for s in range(9))
HAND = GridProblem(3, 2, 3, V3)
HAND_RECORD = [[RIGHT, DOWN, LEFT], [UP, RIGHT, DOWN]]
HAND_ACTIONS = np.array([HAND_RECORD, HAND_RECORD])  # two copies of the episode, each with its own deviations
# Episode 0: agent 0 goes up at t = 0 (7, 4, 3), agent 1 left at t = 2 (7, 8, 7).
# Episode 1: agent 0 goes up at t = 1 (5, 8, 7), agent 1 left at t = 1 (7, 6, 3).
HAND_OWN = Deviations(step=np.array([[0, 2], [1, 1]]), action=np.array([[UP, LEFT], [UP, LEFT]]))
# For sensitivity: agent 1's world has agent 0 up at t = 1; agent 0's world has agent 1 left at t = 1.
HAND_OTHERS = Deviations(step=np.array([[1, 1], [1, 1]]), action=np.array([[UP, LEFT], [UP, LEFT]]))


def test_the_recorded_hand_episode() -> None:
    returns, g = episode_returns(HAND, np.array(HAND_RECORD))
    assert g == pytest.approx(2.8) and g == episode_value(HAND, np.array(HAND_RECORD))
    assert returns["global"] == pytest.approx([2.8, 2.8])
    assert returns["local"] == pytest.approx([1.1, 1.7])
    assert returns["quicr"] == pytest.approx([1.1, 1.7])
    assert returns["dl"] == pytest.approx([0.5, 0.8])
    assert returns["quicr_episode"] == pytest.approx([0.5, 1.7])
    rewards, system = episode_rewards(HAND, np.array(HAND_RECORD), ["quicr_episode", "dl"])
    assert list(rewards) == ["quicr_episode", "dl"]
    assert rewards["quicr_episode"] == pytest.approx(np.array([[0.6, 0.3, -0.4], [0.8, 0.9, 0.0]]))
    assert rewards["dl"] == pytest.approx(np.array([[0.0, 0.3, 0.2], [0.8, 0.0, 0.0]]))
    assert system == pytest.approx([1.4, 1.2, 0.2])


def test_deviate_and_paths_by_hand() -> None:
    deviated = deviate(HAND_ACTIONS, HAND_OWN)
    assert deviated[0].tolist() == [[UP, DOWN, LEFT], [UP, RIGHT, LEFT]]
    assert deviated[1].tolist() == [[RIGHT, UP, LEFT], [UP, LEFT, DOWN]]
    # The recorded moves after the deviation are replayed from where it left the agent.
    assert paths(HAND, deviated)[:, :, 1:].tolist() == [[[7, 4, 3], [7, 8, 7]], [[5, 8, 7], [7, 6, 3]]]
    assert paths(HAND, HAND_ACTIONS)[0].tolist() == [[4, 5, 2, 1], [4, 7, 8, 5]]
    assert np.array_equal(HAND_ACTIONS, [HAND_RECORD, HAND_RECORD])  # the recorded actions are left untouched


def test_own_deviations_by_hand() -> None:
    fx = deviation_effects(HAND_ACTIONS, HAND, HAND_OWN, HAND_OTHERS)
    # Episode 0, agent 0 up at t = 0: 7 (with agent 1), 4, 3.
    #   step 0, [7, 7]: r = .8; local .8; quicr 0 (shared); dl 0 - .6 (right would have taken 5 alone).
    #   step 1, [4, 8]: r = .5 + .9; agent 0 alone on the start square 4, never observed: local = quicr = .5;
    #     dl .5 (right of 7 is 8, where agent 1 is).
    #   step 2, [3, 5]: r = .4 + .6 (agent 1 now first observes 5); local = quicr = .4; dl .4 (5 is taken).
    #   G' = 3.2: +.4. Returns: local 1.7 (+.6), quicr .9 (-.2), dl .3 (-.2), quicr_episode .9 = 3.2 - 2.3 (+.4).
    # QUICR credited agent 0 with 5 (.6), which agent 1 observes at step 2 anyway: it is not aligned through time.
    expected = {"global": 0.4, "local": 0.6, "quicr": -0.2, "dl": -0.2, "quicr_episode": 0.4}
    assert fx.delta_g[0, 0] == pytest.approx(0.4)
    for scheme, value in expected.items():
        assert fx.own[scheme][0, 0] == pytest.approx(value, abs=1e-12), scheme
    # Episode 0, agent 1 left at t = 2: onto 7, observed by itself, instead of 5, observed by agent 0: nothing changes.
    assert fx.delta_g[0, 1] == 0.0 and all(fx.own[s][0, 1] == pytest.approx(0.0, abs=1e-12) for s in GRID_SCHEMES)
    # Episode 1, agent 0 up at t = 1: 5, 8 (with agent 1), 7 (observed).
    #   step 1, [8, 8]: r = .9; local .9, quicr 0, dl 0 (right of 5: the wall, observed). step 2, [7, 5]: r = 0;
    #   local = quicr = dl = 0; quicr_episode: agent 1 stands on 5, which agent 0 alone took: charged .6.
    #   G' = 2.3: -.5. Returns: local 1.5 (+.4), quicr .6 (-.5), dl 0 (-.5), quicr_episode 0 = 2.3 - 2.3 (-.5).
    # Local gains by joining agent 1 on 8 while G falls: local is not aligned.
    expected = {"global": -0.5, "local": 0.4, "quicr": -0.5, "dl": -0.5, "quicr_episode": -0.5}
    assert fx.delta_g[1, 0] == pytest.approx(-0.5)
    for scheme, value in expected.items():
        assert fx.own[scheme][1, 0] == pytest.approx(value, abs=1e-12), scheme
    # Episode 1, agent 1 left at t = 1: 7, 6, 3. step 1, [2, 6]: r = .3 + .7; local = quicr = .7; dl .7 - .9 (right
    #   of 7 is 8, free). step 2, [1, 3]: r = .2 + .4; local = quicr = dl = .4 (right of 6 is 7, observed).
    #   G' = 3.0: +.2. Returns: local = quicr 1.9 (+.2), dl 1.0 (+.2), quicr_episode 1.9 = 3.0 - 1.1 (+.2).
    assert fx.delta_g[1, 1] == pytest.approx(0.2)
    for scheme in GRID_SCHEMES:
        assert fx.own[scheme][1, 1] == pytest.approx(0.2, abs=1e-12), scheme
    assert fx.last_step.tolist() == [[False, True], [False, False]]


def test_others_deviations_by_hand() -> None:
    fx = deviation_effects(HAND_ACTIONS, HAND, HAND_OWN, HAND_OTHERS)
    # Agent 0 keeps 5, 2, 1 while agent 1 goes 7, 6, 3 (episode 1's own world of agent 1): G = 3.0 (+.2). Agent 0's
    # tokens are all its own as before: local, quicr and dl unchanged; quicr_episode 3.0 - 1.9 = 1.1 (+.6): agent 1
    # never reaches 5 now, so agent 0 is not charged for it.
    expected_0 = {"global": 0.2, "local": 0.0, "quicr": 0.0, "dl": 0.0, "quicr_episode": 0.6}
    # Agent 1 keeps 7, 8, 5 while agent 0 goes 5, 8, 7: G = 2.3 (-.5). Agent 1 shares 8 (quicr 0 there, -.9); its
    # local and dl are unchanged (dl was 0 on 8 already: it took action 0); quicr_episode 2.3 - 2.3 = 0 (-1.7).
    expected_1 = {"global": -0.5, "local": 0.0, "quicr": -0.9, "dl": 0.0, "quicr_episode": -1.7}
    for e in range(2):  # both episodes have the same "others" deviations
        for scheme in GRID_SCHEMES:
            assert fx.others[scheme][e, 0] == pytest.approx(expected_0[scheme], abs=1e-12), scheme
            assert fx.others[scheme][e, 1] == pytest.approx(expected_1[scheme], abs=1e-12), scheme


def test_sensitivity_of_the_hand_episode() -> None:
    one = Deviations(HAND_OWN.step[:1], HAND_OWN.action[:1])
    others = Deviations(HAND_OTHERS.step[:1], HAND_OTHERS.action[:1])
    frame = summarize(deviation_effects(HAND_ACTIONS[:1], HAND, one, others)).set_index("scheme")
    assert list(frame.reset_index().columns) == list(COLUMNS)
    # Own |delta R| over the two agents (agent 1's changes nothing): global (.4 + 0) / 2, local .6 / 2, quicr .2 / 2,
    # dl .2 / 2, quicr_episode .4 / 2. Others': global (.2 + .5) / 2, local 0, quicr (0 + .9) / 2, dl 0,
    # quicr_episode (.6 + 1.7) / 2.
    own = {"global": 0.2, "local": 0.3, "quicr": 0.1, "dl": 0.1, "quicr_episode": 0.2}
    others = {"global": 0.35, "local": 0.0, "quicr": 0.45, "dl": 0.0, "quicr_episode": 1.15}
    for scheme in GRID_SCHEMES:
        assert frame.loc[scheme, "own_mean_abs"] == pytest.approx(own[scheme], abs=1e-12)
        assert frame.loc[scheme, "others_mean_abs"] == pytest.approx(others[scheme], abs=1e-12)
    assert frame.loc["global", "sensitivity"] == pytest.approx(4 / 7)
    assert frame.loc["quicr", "sensitivity"] == pytest.approx(2 / 9)
    assert frame.loc["quicr_episode", "sensitivity"] == pytest.approx(4 / 23)
    assert frame.loc["local", "sensitivity"] == frame.loc["dl", "sensitivity"] == np.inf  # others change nothing
    # One deviation moved G (agent 0's); it was not at the last step.
    assert (frame["alignment_samples"] == 1).all() and (frame["alignment_last_step_samples"] == 0).all()
    assert frame["alignment_last_step"].isna().all()
    assert frame["alignment"].to_dict() == {"global": 1.0, "local": 1.0, "quicr": 0.0, "dl": 0.0, "quicr_episode": 1.0}


def test_alignment_and_by_step_of_the_hand_case() -> None:
    fx = deviation_effects(HAND_ACTIONS, HAND, HAND_OWN, HAND_OTHERS)
    frame = summarize(fx).set_index("scheme")
    # Three deviations move G: (0, 0) +.4, (1, 0) -.5, (1, 1) +.2; (0, 1) at the last step changes nothing.
    assert (frame["alignment_samples"] == 3).all()
    assert frame.loc["global", "alignment"] == frame.loc["quicr_episode", "alignment"] == 1.0
    assert frame.loc["local", "alignment"] == pytest.approx(2 / 3)  # (1, 0): local +.4, G -.5
    assert frame.loc["quicr", "alignment"] == frame.loc["dl", "alignment"] == pytest.approx(2 / 3)  # (0, 0)
    by_step = alignment_by_step(fx, HAND_OWN.step).set_index(["scheme", "step"])
    assert by_step.loc[("quicr", 0), "samples"] == 1 and by_step.loc[("quicr", 0), "alignment"] == 0.0
    assert by_step.loc[("quicr", 1), "samples"] == 2 and by_step.loc[("quicr", 1), "alignment"] == 1.0
    assert by_step.loc[("local", 1), "alignment"] == 0.5
    assert by_step.loc[("dl", 2), "samples"] == 0 and np.isnan(by_step.loc[("dl", 2), "alignment"])


@pytest.mark.parametrize("token_pay", ["once", "per_agent"])
def test_a_deviation_raises_local_while_lowering_g(token_pay: str) -> None:
    # T = 1: agent 0 goes right to 5 (.6), agent 1 up to 7 (.8). Agent 0 deviates up, onto agent 1's token.
    p = GridProblem(3, 2, 1, V3, token_pay)
    actions = np.array([[[RIGHT], [UP]]])
    own = Deviations(step=np.array([[0, 0]]), action=np.array([[UP, UP]]))  # agent 1's "deviation" is its own move
    fx = deviation_effects(actions, p, own)
    # Either way local is paid the token under the agent in full: .6 -> .8.
    assert fx.own["local"][0, 0] == pytest.approx(0.2)
    if token_pay == "once":
        # G: .6 + .8 -> .8, -.6. quicr: .6 -> 0 (shared). dl: 0 (took action 0) -> 0 - .6 (5 would be its alone).
        # quicr_episode: (1.4 - .8) -> (.8 - .8).
        assert fx.delta_g[0, 0] == pytest.approx(-0.6)
        for scheme in ("global", "quicr", "dl", "quicr_episode"):
            assert fx.own[scheme][0, 0] == pytest.approx(-0.6), scheme
        assert summarize(fx).set_index("scheme").loc["local", "alignment"] == 0.0
    else:
        # Paid per agent on a token, both agents on 7 are paid .8: G 1.4 -> 1.6, and local is aligned.
        assert fx.delta_g[0, 0] == pytest.approx(0.2)
        assert all(fx.own[s][0, 0] == pytest.approx(0.2) for s in GRID_SCHEMES)
    assert fx.delta_g[0, 1] == 0.0


# --------------------------------------------------------------------------- identities and brute force


@st.composite
def problems_and_episodes(draw, max_agents: int = 4):
    side = draw(st.integers(2, 4))
    n = draw(st.integers(1, max_agents))
    horizon = draw(st.integers(1, 5))
    # Dyadic values: every sum is exact, so "aligned by construction" is exactly 1 whatever the band.
    values = draw(st.lists(st.sampled_from([0.0, 0.25, 0.5, 0.75, 1.0]), min_size=side * side, max_size=side * side))
    p = GridProblem(side, n, horizon, tuple(values), draw(st.sampled_from(["once", "per_agent"])))
    episodes = draw(st.integers(1, 3))
    return p, np.random.default_rng(draw(st.integers(0, 2**32 - 1))), episodes


@settings(max_examples=40, deadline=None)
@given(problems_and_episodes())
def test_effects_equal_brute_force_and_the_engines_agree(case) -> None:
    p, rng, episodes = case
    actions = rng.integers(0, 4, size=(episodes, p.agents, p.horizon))
    own, others = draw_deviations(actions, 4, rng), draw_deviations(actions, 4, rng)
    fx = deviation_effects(actions, p, own, others)
    ref = deviation_effects(actions, p, own, others, engine="numpy")
    assert np.array_equal(fx.delta_g, ref.delta_g) and fx.zero_band == ref.zero_band
    for scheme in GRID_SCHEMES:
        assert np.array_equal(fx.own[scheme], ref.own[scheme]) and np.array_equal(fx.others[scheme], ref.others[scheme])
    for e in range(episodes):
        before = {s: episode_rewards_ref(p, s, actions[e]).sum(axis=1) for s in GRID_SCHEMES}
        g = episode_value(p, actions[e])
        for i in range(p.agents):
            mine = actions[e].copy()
            mine[i, own.step[e, i]] = own.action[e, i]
            world = actions[e].copy()
            for j in range(p.agents):
                if j != i:
                    world[j, others.step[e, j]] = others.action[e, j]
            assert fx.delta_g[e, i] == pytest.approx(episode_value(p, mine) - g, abs=1e-12)
            for s in GRID_SCHEMES:
                after = episode_rewards_ref(p, s, mine)[i].sum()
                assert fx.own[s][e, i] == pytest.approx(after - before[s][i], abs=1e-12)
                there = episode_rewards_ref(p, s, world)[i].sum()
                assert fx.others[s][e, i] == pytest.approx(there - before[s][i], abs=1e-12)


@settings(max_examples=60, deadline=None)
@given(problems_and_episodes())
def test_quicr_episode_and_global_are_aligned_and_quicr_episode_is_g_minus_g_without(case) -> None:
    p, rng, episodes = case
    sample = random_policy_episodes(p, episodes, rng)
    for e in range(episodes):
        returns, g = episode_returns(p, sample.actions[e])
        assert g == sample.global_reward[e]
        assert np.all(returns["global"] == g)
        for i in range(p.agents):
            assert returns["quicr_episode"][i] == pytest.approx(g - g_without(p, sample.actions[e], i), abs=1e-12)
    own = draw_deviations(sample.actions, 4, rng)
    fx = deviation_effects(sample.actions, p, own)
    # quicr_episode's change is G's change: G_{-i} does not hold agent i.
    assert np.array_equal(fx.own["quicr_episode"], fx.delta_g)
    assert np.array_equal(fx.own["global"], fx.delta_g)
    frame = summarize(fx).set_index("scheme")
    if frame.loc["global", "alignment_samples"] == 0:
        return  # no deviation moved G (e.g. all values 0)
    assert frame.loc["global", "alignment"] == frame.loc["quicr_episode", "alignment"] == 1.0
    # At the last step a deviation changes only that step's reward, and quicr's and dl's move with r_T there.
    if frame.loc["quicr", "alignment_last_step_samples"] > 0:
        assert frame.loc["quicr", "alignment_last_step"] == frame.loc["dl", "alignment_last_step"] == 1.0


@settings(max_examples=40, deadline=None)
@given(problems_and_episodes(max_agents=1))
def test_one_agent_is_paid_g_under_every_scheme_but_dl(case) -> None:
    p, rng, episodes = case
    sample = random_policy_episodes(p, episodes, rng)
    for e in range(episodes):
        returns, g = episode_returns(p, sample.actions[e])
        for scheme in ("global", "local", "quicr", "quicr_episode"):
            assert returns[scheme][0] == g, scheme
    fx = deviation_effects(sample.actions, p, draw_deviations(sample.actions, 4, rng))
    for scheme in ("global", "local", "quicr", "quicr_episode"):
        assert np.array_equal(fx.own[scheme], fx.delta_g), scheme


def test_dl_with_one_agent_is_not_g() -> None:
    # One agent up from 4 to 7 (.8): G = .8, dl = .8 - .6 (right would have observed 5).
    returns, g = episode_returns(GridProblem(3, 1, 1, V3), np.array([[UP]]))
    assert g == pytest.approx(0.8) and returns["dl"][0] == pytest.approx(0.2)


# --------------------------------------------------------------------------- measure, samplers, determinism

EDGE = GridProblem.build("edge", 6, 8, 6)


def test_measure_is_deterministic_and_alignment_holds_on_random_play() -> None:
    sample = random_policy_episodes(EDGE, 30, np.random.default_rng(1))
    again = random_policy_episodes(EDGE, 30, np.random.default_rng(1))
    assert np.array_equal(sample.actions, again.actions) and np.array_equal(sample.global_reward, again.global_reward)
    a = measure(EDGE, sample, np.random.default_rng(2))
    b = measure(EDGE, sample.actions, np.random.default_rng(2))
    pd.testing.assert_frame_equal(a, b)
    assert list(a.columns) == list(COLUMNS) and a["scheme"].tolist() == list(DEFAULT_SCHEMES)
    frame = a.set_index("scheme")
    assert frame.loc["global", "alignment"] == frame.loc["quicr_episode", "alignment"] == 1.0
    assert frame.loc["quicr", "alignment_last_step"] == frame.loc["dl", "alignment_last_step"] == 1.0
    assert frame.loc["local", "alignment"] < 1.0 and frame.loc["dl", "alignment"] < 1.0
    assert frame.loc["global", "sensitivity"] < 1.0 < frame.loc["quicr_episode", "sensitivity"]
    assert (frame["alignment_samples"] > 50).all() and frame["alignment_samples"].nunique() == 1
    c = measure(EDGE, sample, np.random.default_rng(2), repeats=3)
    assert c["alignment_samples"].iloc[0] > a["alignment_samples"].iloc[0]
    d = measure(EDGE, sample, np.random.default_rng(2), schemes=["dl", "quicr"], engine="numpy")
    assert d["scheme"].tolist() == ["dl", "quicr"]


def test_random_policy_episodes_follow_the_model() -> None:
    sample = random_policy_episodes(EDGE, 5, np.random.default_rng(0))
    assert isinstance(sample, GridEpisodeSample)
    assert sample.actions.shape == (5, 8, 6) and sample.squares.shape == (5, 8, 7)
    assert np.all(sample.squares[..., 0] == EDGE.start)
    for t in range(6):
        moved = EDGE.next_square[sample.squares[..., t], sample.actions[..., t]]
        assert np.array_equal(sample.squares[..., t + 1], moved)
    assert sample.global_reward.tolist() == [episode_value(EDGE, a) for a in sample.actions]
    assert np.all(sample.performance > 0) and np.all(sample.performance <= 1)


def test_a_learned_policy_is_played_with_its_own_rule_and_left_untouched() -> None:
    p = GridProblem(3, 2, 2, V3)
    q = np.zeros((1, 2, 2, 9, 4))
    q[0, :, 0, 4, UP] = 1.0  # from the centre at t = 0, up is greedy
    q[0, :, 1, 7, LEFT] = 1.0  # then left
    before = q.copy()
    greedy = play_learned_episodes(p, q, 3, config=LearningConfig(epsilon=0.0), seed=4)
    assert np.array_equal(q, before)
    assert greedy.actions.tolist() == [[[UP, LEFT], [UP, LEFT]]] * 3
    assert greedy.global_reward == pytest.approx([0.8 + 0.7] * 3) and greedy.trial.tolist() == [0, 0, 0]
    explore = play_learned_episodes(p, q, 200, config=LearningConfig(epsilon=0.5), seed=4)
    # epsilon 0.5 picks uniformly half the time: the greedy move 5/8 of the time, each other one 1/8.
    share = (explore.actions[..., 0] == UP).mean()
    assert 0.55 < share < 0.70
    with pytest.raises(ConfigError, match="q must have shape"):
        play_learned_episodes(p, q[:, :, :1, :4], 1)


def test_sample_learned_episodes_is_deterministic_and_trial_streams_do_not_depend_on_the_batch() -> None:
    kwargs = dict(episodes=40, samples_per_trial=4, seed=5, config=LearningConfig(epsilon=0.15))
    a = sample_learned_episodes(EDGE, "quicr", trials=2, **kwargs)
    b = sample_learned_episodes(EDGE, "quicr", trials=2, **kwargs)
    assert np.array_equal(a.actions, b.actions) and np.array_equal(a.global_reward, b.global_reward)
    assert a.actions.shape == (8, 8, 6) and a.trial.tolist() == [0] * 4 + [1] * 4
    alone = sample_learned_episodes(EDGE, "quicr", trials=[1], **kwargs)
    assert np.array_equal(alone.actions, a.of_trial(1).actions)
    assert a.global_reward.tolist() == [episode_value(EDGE, x) for x in a.actions]
    # The same tables give the same episodes whether trained here or handed over.
    result = train_grid(EDGE, "quicr", 40, seed=5, trials=2, config=LearningConfig(epsilon=0.15))
    c = play_learned_episodes(EDGE, result.q, 4, config=LearningConfig(epsilon=0.15), seed=5)
    assert np.array_equal(c.actions, a.actions)
    d = play_learned_episodes(EDGE, result.q, 4, rng=np.random.default_rng(0))
    e = play_learned_episodes(EDGE, result.q, 4, rng=np.random.default_rng(0))
    assert np.array_equal(d.actions, e.actions) and not np.array_equal(d.actions, a.actions)


def test_learned_alignment_table_per_trial() -> None:
    frame = learned_alignment(EDGE, ["quicr", "dl"], episodes=30, samples_per_trial=5, trials=2, seed=1)
    assert list(frame.columns) == ["algorithm", "trial", "performance", *COLUMNS]
    assert frame.shape[0] == 2 * 2 * len(DEFAULT_SCHEMES)
    rows = frame.set_index(["algorithm", "trial", "scheme"])
    for algorithm in ("quicr", "dl"):
        for trial in (0, 1):
            assert rows.loc[(algorithm, trial, "global"), "alignment"] == 1.0
            assert rows.loc[(algorithm, trial, "quicr_episode"), "alignment"] == 1.0
    assert ((frame["performance"] > 0) & (frame["performance"] <= 1)).all()
    # A row depends on its algorithm and trial only: not on the others listed, nor on who trained it.
    quicr = train_grid(EDGE, "quicr", 30, seed=1, trials=2, config=LearningConfig(epsilon=0.15))
    alone = learned_alignment(EDGE, ["quicr"], samples_per_trial=5, trials=2, seed=1, results={"quicr": quicr})
    pd.testing.assert_frame_equal(alone, frame[frame["algorithm"] == "quicr"].reset_index(drop=True))


# --------------------------------------------------------------------------- errors


def test_bad_inputs_raise() -> None:
    with pytest.raises(ConfigError, match="problem must be a GridProblem"):
        deviation_effects(HAND_ACTIONS, "grid", HAND_OWN)
    with pytest.raises(ConfigError, match="actions must have shape"):
        deviation_effects(HAND_ACTIONS[:, :1], HAND, HAND_OWN)
    with pytest.raises(ConfigError, match="actions must lie"):
        deviation_effects(HAND_ACTIONS + 4, HAND, HAND_OWN)
    with pytest.raises(ConfigError, match="actions must hold integers"):
        deviation_effects(HAND_ACTIONS.astype(float), HAND, HAND_OWN)
    with pytest.raises(ConfigError, match="schemes must be among"):
        deviation_effects(HAND_ACTIONS, HAND, HAND_OWN, schemes=("per_driver",))
    with pytest.raises(ConfigError, match="schemes must be a sequence"):
        deviation_effects(HAND_ACTIONS, HAND, HAND_OWN, schemes="dl")
    with pytest.raises(ConfigError, match="own deviation steps"):
        deviation_effects(HAND_ACTIONS, HAND, Deviations(HAND_OWN.step + 3, HAND_OWN.action))
    with pytest.raises(ConfigError, match="others deviations must have shape"):
        deviation_effects(HAND_ACTIONS, HAND, HAND_OWN, Deviations(HAND_OWN.step[:1], HAND_OWN.action[:1]))
    with pytest.raises(ConfigError, match="own must be Deviations"):
        deviation_effects(HAND_ACTIONS, HAND, None)
    with pytest.raises(ConfigError, match="rtol"):
        deviation_effects(HAND_ACTIONS, HAND, HAND_OWN, rtol=-1.0)
    with pytest.raises(ConfigError, match="engine"):
        deviation_effects(HAND_ACTIONS, HAND, HAND_OWN, engine="cuda")
    with pytest.raises(ConfigError, match="repeats"):
        measure(HAND, HAND_ACTIONS, np.random.default_rng(0), repeats=0)
    with pytest.raises(ConfigError, match="rng must be a numpy.random.Generator"):
        measure(HAND, HAND_ACTIONS, 0)
    with pytest.raises(ConfigError, match=r"actions must have shape \(2, 3\)"):
        episode_rewards(HAND, HAND_ACTIONS)
    with pytest.raises(ConfigError, match="episodes"):
        random_policy_episodes(HAND, 0, np.random.default_rng(0))
    with pytest.raises(ConfigError, match="algorithm must be one of"):
        sample_learned_episodes(HAND, "per_driver", episodes=1, samples_per_trial=1)
    with pytest.raises(ConfigError, match="samples_per_trial"):
        learned_alignment(HAND, ["quicr"], episodes=1, samples_per_trial=0)
    with pytest.raises(ConfigError, match="episodes must be an integer"):
        learned_alignment(HAND, ["quicr"], samples_per_trial=1)
    with pytest.raises(ConfigError, match="algorithms must be among"):
        learned_alignment(HAND, ["per_driver"], episodes=1, samples_per_trial=1)
    with pytest.raises(ConfigError, match="results has a training"):
        learned_alignment(HAND, ["quicr"], samples_per_trial=1, results={"dl": None})
    with pytest.raises(ConfigError, match="trials must be distinct"):
        learned_alignment(HAND, ["quicr"], episodes=1, samples_per_trial=1, trials=[0, 0])
    with pytest.raises(ConfigError, match="trials must name one index per Q-table"):
        play_learned_episodes(HAND, np.zeros((2, 2, 3, 9, 4)), 1, trials=[0])
