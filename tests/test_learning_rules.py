"""The learning rules beyond TD(0): Sarsa, Watkins's Q(lambda), Sarsa(lambda) and Monte Carlo.

Hand-computed updates on one two-step example, the limits (lambda = 0 is the
one-step rule, lambda = 1 is Monte Carlo where theory says so), bit-identical
engines for every rule, and that the default rule leaves TD(0) untouched.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quicr_traffic import _kernels
from quicr_traffic.errors import ConfigError
from quicr_traffic.learners import (
    RULES,
    LearningConfig,
    apply_rule,
    first_visits,
    lambda_update,
    monte_carlo_update,
    sarsa_update,
    td_update,
    train,
)
from quicr_traffic.road import RoadProblem, default_roads
from quicr_traffic.traces import trace_sums

SMALL_DRIVERS = 21
SMALL_EPISODES = 70
SMALL_PROBLEMS = {
    "multi-step-T8": RoadProblem(default_roads(SMALL_DRIVERS), SMALL_DRIVERS, "multi-step", 8),
    "multi-step-T3": RoadProblem(default_roads(SMALL_DRIVERS), SMALL_DRIVERS, "multi-step", 3),
    "single-step": RoadProblem(default_roads(SMALL_DRIVERS), SMALL_DRIVERS, "single-step", 1),
}


def assert_results_equal(a, b) -> None:
    assert np.array_equal(a.q, b.q)
    assert np.array_equal(a.global_reward, b.global_reward)
    assert np.array_equal(a.occupancy, b.occupancy)


# --------------------------------------------------------------------------- configuration


def test_rule_defaults_and_validation() -> None:
    config = LearningConfig()
    assert (config.rule, config.lam, config.first_visit) == ("q", 0.9, False)
    with pytest.raises(ConfigError, match="rule must be one of q, sarsa"):
        LearningConfig(rule="watkins")
    for lam in (-0.01, 1.01, True, "0.5"):
        with pytest.raises(ConfigError, match="lambda must be in"):
            LearningConfig(rule="q_lambda", lam=lam)
    with pytest.raises(ConfigError, match="first_visit must be true or false"):
        LearningConfig(rule="monte_carlo", first_visit=1)


def test_kernel_rule_codes_are_the_learners_codes() -> None:
    k = _kernels
    assert RULES == {"q": k.Q, "sarsa": k.SARSA, "q_lambda": k.Q_LAMBDA, "td_lambda": k.TD_LAMBDA,
                     "monte_carlo": k.MONTE_CARLO}


# --------------------------------------------------------------------------- the two-step example
#
# Two drivers, T = 2, 3 road-states, 3 actions, alpha = 0.5, reward R = 4 at the last step.
# Both start with Q(t=0, road 1, a=2) = 1, Q(t=1, road 2, a=0) = 2 and Q(t=1, road 2, a=1) = 6.
# Both take a_0 = 2 from road 1 to road 2. Then driver 0 takes a_1 = 0 (not greedy: 2 < 6),
# driver 1 takes a_1 = 1 (greedy).

STATES = np.array([[1, 2, 2], [1, 2, 2]])
ACTIONS = np.array([[2, 0], [2, 1]])
REWARDS = np.array([[0.0, 4.0], [0.0, 4.0]])


def example_q() -> np.ndarray:
    q = np.zeros((2, 2, 3, 3))
    q[:, 0, 1, 2] = 1.0
    q[:, 1, 2, 0] = 2.0
    q[:, 1, 2, 1] = 6.0
    return q


def updated(rule: str, lam: float = 0.5, first_visit: bool = False) -> np.ndarray:
    q = example_q()
    apply_rule(q, STATES, ACTIONS, REWARDS, LearningConfig(alpha=0.5, rule=rule, lam=lam, first_visit=first_visit))
    return q


def the_two_values(q: np.ndarray) -> list[tuple[float, float]]:
    """Per driver: (Q(0, road 1, a_0), Q(1, road 2, a_1))."""
    return [(q[i, 0, 1, 2], q[i, 1, 2, ACTIONS[i, 1]]) for i in range(2)]


@pytest.mark.parametrize(
    "rule, expected",
    [
        # t = 0: 1 + 0.5 (max(2, 6) - 1) = 3.5 for both; t = 1: 2 + 0.5 (4 - 2) = 3 and 6 + 0.5 (4 - 6) = 5.
        ("q", [(3.5, 3.0), (3.5, 5.0)]),
        # The next action actually taken: driver 0: 1 + 0.5 (2 - 1) = 1.5; driver 1: 1 + 0.5 (6 - 1) = 3.5.
        ("sarsa", [(1.5, 3.0), (3.5, 5.0)]),
        # Target the return 4 at both steps: 1 + 0.5 (4 - 1) = 2.5.
        ("monte_carlo", [(2.5, 3.0), (2.5, 5.0)]),
        # Sarsa(0.5): driver 0: delta_0 = 2 - 1 = 1 -> 1.5; delta_1 = 4 - 2 = 2 reaches step 0 with
        # trace 0.5: 1.5 + 0.5 * 2 * 0.5 = 2.0. Driver 1: delta_0 = 5 -> 3.5; delta_1 = -2: 3.5 - 0.5 = 3.0.
        ("td_lambda", [(2.0, 3.0), (3.0, 5.0)]),
        # Watkins: delta_0 = 6 - 1 = 5 -> 3.5 for both. Driver 0's a_1 is not greedy, so its trace is cut
        # and delta_1 = 2 does not reach step 0 (3.5 stays); driver 1's is greedy: 3.5 + 0.5 * -2 * 0.5 = 3.0.
        ("q_lambda", [(3.5, 3.0), (3.0, 5.0)]),
    ],
)
def test_each_rule_on_the_two_step_example(rule: str, expected: list[tuple[float, float]]) -> None:
    q = updated(rule)
    assert the_two_values(q) == expected
    # Nothing else moved; driver 0's untaken action 1 keeps its 6.
    moved = np.zeros(q.shape, dtype=bool)
    moved[:, 0, 1, 2] = True
    moved[0, 1, 2, 0] = moved[1, 1, 2, 1] = True
    assert np.array_equal(q[~moved], example_q()[~moved])


def test_the_named_update_functions_are_the_rules() -> None:
    for rule, update in [("q", td_update), ("sarsa", sarsa_update)]:
        q = example_q()
        update(q, STATES, ACTIONS, REWARDS, 0.5)
        assert np.array_equal(q, updated(rule))
    q = example_q()
    monte_carlo_update(q, STATES, ACTIONS, REWARDS, 0.5)
    assert np.array_equal(q, updated("monte_carlo"))


def test_watkins_counts_a_tied_greedy_action_as_greedy() -> None:
    # Driver 0's a_1 = 0 now ties the maximum (6 = 6): no cut, so Q(lambda) equals Sarsa(lambda) there.
    q = example_q()
    q[0, 1, 2, 0] = 6.0
    lambda_update(q, STATES, ACTIONS, REWARDS, 0.5, 0.5, watkins=True)
    # delta_0 = 6 - 1 = 5 -> 3.5; delta_1 = 4 - 6 = -2 -> 3.5 - 0.5 = 3.0 at step 0.
    assert q[0, 0, 1, 2] == 3.0


def test_lambda_one_and_zero_on_the_example() -> None:
    # lambda = 1: Sarsa(1) is Monte Carlo (2.5 at step 0); Watkins's Q(1) only for the greedy driver 1.
    assert the_two_values(updated("td_lambda", lam=1.0)) == the_two_values(updated("monte_carlo"))
    assert the_two_values(updated("q_lambda", lam=1.0)) == [(3.5, 3.0), (2.5, 5.0)]
    # lambda = 0: the one-step rules.
    assert np.array_equal(updated("q_lambda", lam=0.0), updated("q"))
    assert np.array_equal(updated("td_lambda", lam=0.0), updated("sarsa"))


# --------------------------------------------------------------------------- the trace sums


def test_trace_sums_by_hand() -> None:
    # S_2 = 4; S_1 = 2 + 0.5 * 4 = 4; S_0 = 1 + 0.5 * 4 = 3 (exact in binary, any summation order).
    step = np.array([1.0, 2.0, 4.0])
    trace_sums(step, np.full(3, 0.5))
    assert step.tolist() == [3.0, 4.0, 4.0]
    # A cut after step 1: step 2's error stops there; S_1 = 2, S_0 = 1 + 0.5 * 2 = 2.
    step = np.array([1.0, 2.0, 4.0])
    trace_sums(step, np.array([0.5, 0.0, 0.5]))
    assert step.tolist() == [2.0, 2.0, 4.0]


def forward_sums(step: np.ndarray, decay: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The definition, summed forward: S_k = sum_{t=k}^{c_k} step_t * prod_{j=k}^{t-1} decay_j; and sum |terms|."""
    horizon = step.shape[0]
    total, size = np.zeros_like(step), np.zeros_like(step)
    for k in range(horizon):
        factor = np.ones(step.shape[1:])
        for t in range(k, horizon):
            total[k] += factor * step[t]
            size[k] += np.abs(factor * step[t])
            if t + 1 < horizon:
                factor = factor * decay[t]
    return total, size


trace_cases = st.integers(1, 12).flatmap(lambda horizon: st.tuples(
    st.lists(st.lists(st.floats(-1e3, 1e3), min_size=4, max_size=4), min_size=horizon, max_size=horizon),
    st.lists(st.lists(st.booleans(), min_size=4, max_size=4), min_size=horizon, max_size=horizon),
    st.floats(0.0, 1.0),
))


@settings(max_examples=300, deadline=None, database=None)
@given(trace_cases)
def test_trace_sums_equal_the_forward_sum_of_the_traces(case) -> None:
    # Random errors and Watkins cuts, four agents side by side as the numpy reference runs them:
    # the Horner recursion is the explicit sum of alpha * delta_t * e_k(t), up to rounding
    # (1e-12 relative to the size of its terms, since terms of both signs may cancel).
    values, cuts, lam = case
    step = np.array(values)
    decay = np.where(np.array(cuts), 0.0, lam)
    expected, size = forward_sums(step, decay)
    got = step.copy()
    trace_sums(got, decay)
    assert np.all(np.abs(got - expected) <= 1e-12 * size)
    # Column by column (the kernels' one agent at a time) gives the same bits as all at once.
    for i in range(step.shape[1]):
        column = step[:, i].copy()
        trace_sums(column, decay[:, i].copy())
        assert np.array_equal(column, got[:, i])


@settings(max_examples=50, deadline=None, database=None)
@given(trace_cases)
def test_the_compiled_trace_sums_are_the_reference_bit_for_bit(case) -> None:
    numba = pytest.importorskip("numba")
    values, cuts, lam = case
    step = np.array(values)
    decay = np.where(np.array(cuts), 0.0, lam)
    reference = step.copy()
    trace_sums(reference, decay)
    compiled = compiled_trace_sums(numba)
    for i in range(step.shape[1]):
        column = np.ascontiguousarray(step[:, i])
        compiled(column, np.ascontiguousarray(decay[:, i]))
        assert np.array_equal(column, reference[:, i])


def compiled_trace_sums(numba):
    """The kernels' trace sums (``_kernels._apply_traces``'s), compiled on one agent's column."""

    @numba.njit
    def run(step, decay):
        _kernels._trace_sums(step, decay)

    return run


def test_lambda_update_adds_each_steps_sum_to_its_entry() -> None:
    # One driver, T = 3, all Q 0 except the visited entries, Sarsa(0.5), alpha = 1, reward 7 at the end:
    # delta = (Q1 - Q0, Q2 - Q1, 7 - Q2) = (1, 2, 4) with Q = (0, 1, 3); S = (3, 4, 4) as by hand above.
    q = np.zeros((1, 3, 1, 2))
    q[0, :, 0, 1] = [0.0, 1.0, 3.0]
    lambda_update(q, np.zeros((1, 4), dtype=np.int64), np.ones((1, 3), dtype=np.int64),
                  np.array([[0.0, 0.0, 7.0]]), 1.0, 0.5, watkins=False)
    assert q[0, :, 0, 1].tolist() == [3.0, 5.0, 7.0]
    assert not q[0, :, 0, 0].any()


# --------------------------------------------------------------------------- first visit


def test_first_visits_marks_the_first_occurrence_of_each_key() -> None:
    keys = np.array([[3, 5, 3, 3, 7], [1, 2, 3, 4, 5]])
    assert first_visits(keys).tolist() == [[True, True, False, False, True], [True] * 5]


def test_first_visit_monte_carlo_equals_every_visit_on_the_road_model() -> None:
    # The state (t, road) includes the step, so no (state, action) recurs in an episode:
    # the two variants are the same rule here, bit for bit, over a whole training run.
    problem = SMALL_PROBLEMS["multi-step-T8"]
    runs = [train(problem, "quicr", 40, seed=3, trials=2, engine="numpy",
                  config=LearningConfig(rule="monte_carlo", first_visit=fv)) for fv in (False, True)]
    assert_results_equal(*runs)
    assert np.any(runs[0].q != 0.0)


# --------------------------------------------------------------------------- the limits over training


@pytest.mark.parametrize("engine", ["numpy", "numba"])
@pytest.mark.parametrize("trace_rule, one_step", [("q_lambda", "q"), ("td_lambda", "sarsa")])
def test_lambda_zero_reproduces_the_one_step_tables_exactly(engine: str, trace_rule: str, one_step: str) -> None:
    problem = SMALL_PROBLEMS["multi-step-T8"]
    traced = train(problem, "dl", SMALL_EPISODES, seed=5, trials=2, engine=engine,
                   config=LearningConfig(rule=trace_rule, lam=0.0))
    plain = train(problem, "dl", SMALL_EPISODES, seed=5, trials=2, engine=engine, config=LearningConfig(rule=one_step))
    assert_results_equal(traced, plain)


def test_default_rule_is_td0() -> None:
    problem = SMALL_PROBLEMS["multi-step-T3"]
    default = train(problem, "quicr", SMALL_EPISODES, seed=6, engine="numba")
    explicit = train(problem, "quicr", SMALL_EPISODES, seed=6, engine="numba", config=LearningConfig(rule="q", lam=0.3))
    assert_results_equal(default, explicit)


episodes = st.integers(1, 5).flatmap(lambda horizon: st.tuples(
    st.just(horizon),
    st.lists(st.lists(st.floats(-10, 10), min_size=horizon * 9, max_size=horizon * 9), min_size=3, max_size=3),
    st.lists(st.lists(st.integers(0, 2), min_size=2 * horizon + 1, max_size=2 * horizon + 1), min_size=3, max_size=3),
    st.lists(st.floats(-10, 10), min_size=3, max_size=3),
))


@settings(max_examples=200, deadline=None, database=None)
@given(episodes, st.sampled_from([0.5, 1.0]))
def test_sarsa_lambda_one_is_every_visit_monte_carlo(episode, alpha: float) -> None:
    # Theory: offline TD(1) is constant-alpha every-visit Monte Carlo, because the errors
    # telescope, sum_{t >= k} delta_t = G_k - Q(s_k, a_k). The trace rules are the offline
    # updates (errors from the table the episode found), for any alpha; with the step in the
    # state they are the online ones too. Equal up to float rounding of that sum.
    horizon, values, choices, final = episode
    q = np.array(values).reshape(3, horizon, 3, 3)
    choices = np.array(choices)
    states, actions = choices[:, : horizon + 1], choices[:, horizon + 1 :]
    rewards = np.zeros((3, horizon))
    rewards[:, -1] = final
    traced, mc = q.copy(), q.copy()
    lambda_update(traced, states, actions, rewards, alpha, 1.0, watkins=False)
    monte_carlo_update(mc, states, actions, rewards, alpha)
    np.testing.assert_allclose(traced, mc, rtol=0, atol=1e-12)
    if alpha == 1.0:  # and with alpha = 1 each visited Q is the return, the final reward
        agent = np.arange(3)
        for t in range(horizon):
            np.testing.assert_allclose(mc[agent, t, states[:, t], actions[:, t]], final, rtol=0, atol=1e-12)


@settings(max_examples=200, deadline=None, database=None)
@given(episodes)
def test_watkins_lambda_one_is_monte_carlo_when_every_action_is_greedy(episode) -> None:
    # Watkins's errors use max_a Q(s_{t+1}, a): they telescope to G_k - Q(s_k, a_k) only if
    # every later action is greedy (and then no trace is cut). Greedy episodes: actions argmax.
    horizon, values, choices, final = episode
    q = np.array(values).reshape(3, horizon, 3, 3)
    states = np.array(choices)[:, : horizon + 1]
    agent = np.arange(3)
    actions = np.stack([q[agent, t, states[:, t]].argmax(axis=-1) for t in range(horizon)], axis=1)
    rewards = np.zeros((3, horizon))
    rewards[:, -1] = final
    traced, mc = q.copy(), q.copy()
    lambda_update(traced, states, actions, rewards, 1.0, 1.0, watkins=True)
    monte_carlo_update(mc, states, actions, rewards, 1.0)
    np.testing.assert_allclose(traced, mc, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- engine identity

RULE_CONFIGS = {
    "sarsa": LearningConfig(rule="sarsa"),
    "q_lambda-0.9": LearningConfig(rule="q_lambda", lam=0.9),
    "q_lambda-1": LearningConfig(rule="q_lambda", lam=1.0, epsilon=0.2),
    "td_lambda-0.5": LearningConfig(rule="td_lambda", lam=0.5),
    "td_lambda-1-alpha1": LearningConfig(rule="td_lambda", lam=1.0, alpha=1.0),
    "monte_carlo": LearningConfig(rule="monte_carlo"),
    "monte_carlo-first": LearningConfig(rule="monte_carlo", first_visit=True, alpha=0.1),
}


@pytest.mark.parametrize("rule", list(RULE_CONFIGS))
@pytest.mark.parametrize("name", list(SMALL_PROBLEMS))
def test_numba_and_numpy_engines_agree_bit_for_bit_for_every_rule(name: str, rule: str) -> None:
    problem, config = SMALL_PROBLEMS[name], RULE_CONFIGS[rule]
    fast = train(problem, "quicr", SMALL_EPISODES, seed=1, trials=2, engine="numba", config=config)
    reference = train(problem, "quicr", SMALL_EPISODES, seed=1, trials=2, engine="numpy", config=config)
    assert_results_equal(fast, reference)
    assert np.any(fast.q != 0.0)


@pytest.mark.parametrize("algorithm", ["q", "local", "dl", "per_driver"])
def test_engines_agree_for_every_reward_scheme_under_q_lambda(algorithm: str) -> None:
    problem, config = SMALL_PROBLEMS["multi-step-T8"], LearningConfig(rule="q_lambda", lam=0.7, epsilon=0.1)
    fast = train(problem, algorithm, SMALL_EPISODES, seed=8, trials=2, engine="numba", config=config)
    reference = train(problem, algorithm, SMALL_EPISODES, seed=8, trials=2, engine="numpy", config=config)
    assert_results_equal(fast, reference)


def test_the_rules_learn_different_tables() -> None:
    problem = SMALL_PROBLEMS["multi-step-T8"]
    tables = {rule: train(problem, "quicr", SMALL_EPISODES, seed=1, engine="numba",
                          config=LearningConfig(rule=rule, lam=0.5)).q for rule in RULES}
    names = list(tables)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            assert not np.array_equal(tables[a], tables[b]), (a, b)


@settings(max_examples=12, deadline=None, database=None)
@given(rule=st.sampled_from(["q_lambda", "td_lambda"]), lam=st.sampled_from([0.0, 0.37, 0.9, 1.0]),
       epsilon=st.sampled_from([0.0, 0.3, 0.8]), alpha=st.sampled_from([0.1, 0.5, 1.0]))
def test_the_kernels_trace_updates_equal_the_reference(rule: str, lam: float, epsilon: float, alpha: float) -> None:
    # The kernel runs traces.trace_sums on one driver at a time, the reference on all at once;
    # high epsilon makes Watkins cuts frequent, epsilon 0 makes them rare.
    problem = SMALL_PROBLEMS["multi-step-T8"]
    config = LearningConfig(rule=rule, lam=lam, epsilon=epsilon, alpha=alpha)
    fast = train(problem, "dl", 30, seed=4, engine="numba", config=config)
    reference = train(problem, "dl", 30, seed=4, engine="numpy", config=config)
    assert_results_equal(fast, reference)


@pytest.mark.parametrize("rule", ["sarsa", "q_lambda", "td_lambda", "monte_carlo"])
def test_engines_agree_when_greedy_evaluations_flush_the_pending_episode(rule: str) -> None:
    # Evaluation points cut the kernel's blocks and apply the pending episode (the update entry).
    problem, config = SMALL_PROBLEMS["multi-step-T3"], LearningConfig(rule=rule, lam=0.6, epsilon=0.2)
    fast = train(problem, "quicr", 45, seed=2, engine="numba", config=config, eval_every=7, eval_episodes=2)
    reference = train(problem, "quicr", 45, seed=2, engine="numpy", config=config, eval_every=7, eval_episodes=2)
    assert_results_equal(fast, reference)
    np.testing.assert_array_equal(fast.evaluation.global_reward, reference.evaluation.global_reward)
