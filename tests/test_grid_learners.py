"""The TD(0) learners on the grid world: the rule by hand, engine identity, determinism, learning."""

from __future__ import annotations

import numpy as np
import pytest

from quicr_traffic.errors import ConfigError
from quicr_traffic.gridworld import GridProblem
from quicr_traffic.learners import (
    DRAW_CHUNK,
    GRID_ALGORITHMS,
    LearningConfig,
    GridTrainingResult,
    play_grid_episode,
    train_grid,
)
from quicr_traffic.rewards import SCHEME_CODES

VALUES_3X3 = tuple((s + 1) / 10 for s in range(9))
#: 21 agents on the Random distribution of a 9 x 9 grid, 70 episodes: crosses two draw chunks.
SMALL = GridProblem.build("random", 9, 21, 9, token_seed=5)
SMALL_EPISODES = 70
#: The same grid with eq. 11 read literally: a token pays once per agent on it.
LITERAL = GridProblem.build("random", 9, 21, 9, token_seed=5, token_pay="per_agent")


def assert_equal(a: GridTrainingResult, b: GridTrainingResult) -> None:
    assert np.array_equal(a.q, b.q)
    assert np.array_equal(a.global_reward, b.global_reward)
    assert np.array_equal(a.visits, b.visits)
    assert np.array_equal(a.optimum, b.optimum)


def test_one_episode_by_hand() -> None:
    p = GridProblem(3, 1, 2, VALUES_3X3)
    q = np.zeros((1, 2, 9, 4))
    # epsilon = 0 and all-zero Q: four tied actions, the draw picks floor(4 u): right, then up.
    u = np.array([[0.1, 0.3]])
    visits = np.zeros(9, dtype=np.int64)
    value = play_grid_episode(q, u, p, LearningConfig(epsilon=0.0, alpha=0.5), SCHEME_CODES["local"], visits)
    assert value == pytest.approx(0.6 + 0.9)  # 4 -> 5 (0.6) -> 8 (0.9)
    # Step 0: Q(0, 4, right) += 0.5 (0.6 + max Q(1, 5, .) - 0) = 0.3; step 1, the last: 0.5 * 0.9.
    assert q[0, 0, 4, 0] == pytest.approx(0.3)
    assert q[0, 1, 5, 1] == pytest.approx(0.45)
    assert np.count_nonzero(q) == 2
    assert visits.tolist() == [0, 0, 0, 0, 0, 1, 0, 0, 1]


def test_second_episode_bootstraps_from_the_first() -> None:
    p = GridProblem(3, 1, 2, VALUES_3X3)
    q = np.zeros((1, 2, 9, 4))
    config = LearningConfig(epsilon=0.0, alpha=0.5)
    u = np.array([[0.1, 0.3]])
    play_grid_episode(q, u, p, config, SCHEME_CODES["local"])
    # Greedy now: right at step 0 (0.3 > 0); at step 1 up on 5 (0.45). Same path, same rewards.
    play_grid_episode(q, u, p, config, SCHEME_CODES["local"])
    assert q[0, 0, 4, 0] == pytest.approx(0.3 + 0.5 * (0.6 + 0.45 - 0.3))
    assert q[0, 1, 5, 1] == pytest.approx(0.45 + 0.5 * (0.9 - 0.45))


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_a_discount_scales_the_bootstrapped_term_by_hand(engine: str) -> None:
    # Two episodes on the path 4 -> 5 -> 8 of test_second_episode_bootstraps_from_the_first, gamma = 0.9. The first
    # episode bootstraps from zeros: Q(0, 4, right) = 0.5 * 0.6 = 0.3 and Q(1, 5, up) = 0.5 * 0.9 = 0.45, as
    # undiscounted. The second reads Q(1, 5, up) = 0.45 at step 0: 0.3 + 0.5 * (0.6 + 0.9 * 0.45 - 0.3) = 0.6525
    # (0.675 undiscounted); the last step has no future, so 0.45 + 0.5 * (0.9 - 0.45) = 0.675 either way.
    p = GridProblem(3, 1, 2, VALUES_3X3)
    q = np.zeros((1, 2, 9, 4))
    u = np.array([[0.1, 0.3]])
    config = LearningConfig(epsilon=0.0, alpha=0.5)
    if engine == "numpy":
        values = [play_grid_episode(q, u, p, config, SCHEME_CODES["local"], discount=0.9) for _ in range(2)]
    else:
        pytest.importorskip("numba")
        from quicr_traffic import _grid_kernels

        out = np.zeros(2)
        _grid_kernels.grid_kernel()(q, np.stack([u, u]), p.next_square, p.start, np.ascontiguousarray(p.token_values),
                                    0.0, 0.5, 0.9, False, SCHEME_CODES["local"], False, 2, out,
                                    np.zeros(9, dtype=np.int64), 0.9)
        values = out.tolist()
    assert values == pytest.approx([1.5, 1.5])
    assert q[0, 0, 4, 0] == pytest.approx(0.3 + 0.5 * (0.6 + 0.9 * 0.45 - 0.3)) == pytest.approx(0.6525)
    assert q[0, 1, 5, 1] == pytest.approx(0.675)
    assert np.count_nonzero(q) == 2


@pytest.mark.parametrize("observe_time", [True, False])
def test_discount_one_is_the_undiscounted_rule_bit_for_bit_and_below_one_engines_agree(observe_time: bool) -> None:
    pytest.importorskip("numba")
    kwargs = dict(seed=3, trials=[0, 4], visit_episodes=25, observe_time=observe_time)
    default = train_grid(SMALL, "quicr", SMALL_EPISODES, **kwargs)
    assert_equal(default, train_grid(SMALL, "quicr", SMALL_EPISODES, discount=1.0, **kwargs))
    assert_equal(default, train_grid(SMALL, "quicr", SMALL_EPISODES, discount=1, engine="numpy", **kwargs))
    fast = train_grid(SMALL, "quicr", SMALL_EPISODES, discount=0.9, **kwargs)
    assert_equal(fast, train_grid(SMALL, "quicr", SMALL_EPISODES, discount=0.9, engine="numpy", **kwargs))
    assert not np.array_equal(fast.q, default.q)


@pytest.mark.parametrize("discount", [0, 0.0, -0.5, 1.01, float("nan"), True, "0.9"])
def test_train_grid_rejects_a_discount_outside_0_1(discount) -> None:
    with pytest.raises(ConfigError, match="discount"):
        train_grid(SMALL, "quicr", 5, discount=discount)


def test_a_discount_below_one_needs_rule_q() -> None:
    with pytest.raises(ConfigError, match="discount.*rule 'q'"):
        train_grid(SMALL, "quicr", 5, discount=0.9, config=LearningConfig(epsilon=0.15, rule="sarsa"))
    train_grid(SMALL, "quicr", 5, discount=1.0, config=LearningConfig(epsilon=0.15, rule="sarsa"))


def test_untimed_state_shares_one_table_across_steps() -> None:
    p = GridProblem(3, 1, 2, VALUES_3X3)
    q = np.zeros((1, 1, 9, 4))
    play_grid_episode(q, np.array([[0.1, 0.3]]), p, LearningConfig(epsilon=0.0), SCHEME_CODES["local"])
    assert q[0, 0, 4, 0] == pytest.approx(0.3) and q[0, 0, 5, 1] == pytest.approx(0.45)


@pytest.mark.parametrize("problem", [SMALL, LITERAL], ids=["once", "per_agent"])
@pytest.mark.parametrize("observe_time", [True, False])
@pytest.mark.parametrize("algorithm", GRID_ALGORITHMS)
def test_compiled_and_reference_engines_are_bit_identical(algorithm: str, observe_time: bool,
                                                          problem: GridProblem) -> None:
    pytest.importorskip("numba")
    kwargs = dict(seed=3, trials=[0, 4], visit_episodes=25, observe_time=observe_time)
    fast = train_grid(problem, algorithm, SMALL_EPISODES, engine="numba", **kwargs)
    slow = train_grid(problem, algorithm, SMALL_EPISODES, engine="numpy", **kwargs)
    assert_equal(fast, slow)
    assert fast.q.shape == (2, 21, 9 if observe_time else 1, 81, 4)
    assert fast.visits.sum() == 2 * 25 * 21 * 9
    assert np.count_nonzero(fast.q) > 0


@pytest.mark.parametrize("algorithm", ["quicr", "quicr_episode"])
def test_same_seed_same_bits_other_seed_other_bits(algorithm: str) -> None:
    a = train_grid(SMALL, algorithm, 40, seed=1, trials=2)
    b = train_grid(SMALL, algorithm, 40, seed=1, trials=2)
    c = train_grid(SMALL, algorithm, 40, seed=2, trials=2)
    assert_equal(a, b)
    assert not np.array_equal(a.global_reward, c.global_reward)


@pytest.mark.parametrize("problem", [SMALL, LITERAL], ids=["once", "per_agent"])
def test_quicr_episode_learns_its_own_tables_under_either_pay(problem: GridProblem) -> None:
    # Removing the agent for the whole episode charges it when another agent later reaches a token it alone took,
    # so its tables are neither quicr's nor (paid per agent, where quicr's reward is local Q's) local Q's; the
    # first episode, played on all-zero tables, is the same random walk for every learner.
    episode, quicr, local = (train_grid(problem, a, SMALL_EPISODES, seed=2, trials=2)
                             for a in ("quicr_episode", "quicr", "local"))
    assert not np.array_equal(episode.q, quicr.q) and not np.array_equal(episode.q, local.q)
    assert np.array_equal(episode.global_reward[:, 0], quicr.global_reward[:, 0])


@pytest.mark.parametrize("token_pay", ["once", "per_agent"])
@pytest.mark.parametrize("engine", ["numba", "numpy"])
def test_a_lone_agent_learns_the_same_bits_under_every_reward_but_dl(engine: str, token_pay: str) -> None:
    # With one agent the world without it pays nothing, at one step or for the episode, so quicr, quicr_episode and
    # local Q are all paid the global reward: their runs are Q's bit for bit. DL's counterfactual keeps the agent
    # (it takes action 0), so its reward and its runs differ.
    if engine == "numba":
        pytest.importorskip("numba")
    lone = GridProblem.build("random", 9, 1, 9, token_seed=5, token_pay=token_pay)
    runs = {a: train_grid(lone, a, SMALL_EPISODES, seed=3, trials=[0, 1], engine=engine) for a in GRID_ALGORITHMS}
    for algorithm in ("local", "quicr", "quicr_episode"):
        assert_equal(runs[algorithm], runs["q"])
    assert not np.array_equal(runs["dl"].q, runs["q"].q)
    assert np.count_nonzero(runs["q"].q) > 0


def test_trial_streams_do_not_depend_on_the_batch_and_runs_are_prefixes() -> None:
    both = train_grid(SMALL, "dl", SMALL_EPISODES, seed=1, trials=[0, 1])
    alone = train_grid(SMALL, "dl", SMALL_EPISODES, seed=1, trials=[1])
    assert np.array_equal(both.global_reward[1], alone.global_reward[0])
    assert np.array_equal(both.q[1], alone.q[0])
    short = train_grid(SMALL, "dl", DRAW_CHUNK + 3, seed=1, trials=[0, 1])
    assert np.array_equal(short.global_reward, both.global_reward[:, : DRAW_CHUNK + 3])


def test_per_agent_pay_makes_quicr_local_q_bit_for_bit_and_changes_g() -> None:
    # Eq. 11 read literally pays every agent on a new token, so QUICR's reward (r_t minus r_t without agent i) is
    # local Q's; with the same draws the two learn the same tables. Paid once, they differ.
    quicr, local = (train_grid(LITERAL, a, SMALL_EPISODES, seed=2, trials=2) for a in ("quicr", "local"))
    assert_equal(quicr, local)
    assert not np.array_equal(train_grid(SMALL, "quicr", SMALL_EPISODES, seed=2, trials=2).q,
                              train_grid(SMALL, "local", SMALL_EPISODES, seed=2, trials=2).q)
    # The same random agents (first episode, all-zero tables) observe the same tokens: paying per agent can only
    # add, and the normaliser is the per-agent bound.
    once = train_grid(SMALL, "q", 1, seed=2, trials=2)
    literal = train_grid(LITERAL, "q", 1, seed=2, trials=2)
    assert np.all(literal.global_reward >= once.global_reward) and np.any(literal.global_reward > once.global_reward)
    assert np.all(literal.optimum == LITERAL.upper_bound()) and np.all(literal.performance <= 1.0)


def test_normaliser_is_the_problems_bound() -> None:
    result = train_grid(SMALL, "q", 5)
    assert np.all(result.optimum == SMALL.upper_bound())
    assert np.all(result.performance <= 1.0) and np.all(result.performance > 0)


@pytest.mark.parametrize("kwargs, match", [
    ({"algorithm": "per_driver"}, "algorithm"), ({"episodes": 0}, "episodes"), ({"engine": "cuda"}, "engine"),
    ({"trials": []}, "trials"), ({"visit_episodes": 6}, "visit_episodes"), ({"seed": -1}, "seed"),
])
def test_train_grid_rejects_bad_arguments(kwargs, match) -> None:
    args = {"problem": SMALL, "algorithm": "quicr", "episodes": 5} | kwargs
    with pytest.raises(ConfigError, match=match):
        train_grid(**args)


def test_quicr_learns_and_global_q_barely_moves_on_the_edge_grid() -> None:
    """The seed's Fig. 3 setting, 1500 episodes, 2 seeds: QUICR far above Q, and above its own start."""
    p = GridProblem.build("edge", 20, 40, 20)
    perf = {a: train_grid(p, a, 1500, trials=2).performance.mean(axis=0) for a in ("q", "quicr")}
    assert perf["quicr"][-200:].mean() > perf["quicr"][:50].mean() + 0.15
    assert perf["quicr"][-200:].mean() > perf["q"][-200:].mean() + 0.2


def test_is_discount_takes_finite_reals_in_the_half_open_unit_interval() -> None:
    from quicr_traffic.learners.config import is_discount

    assert is_discount(1) and is_discount(1.0) and is_discount(0.9) and is_discount(1e-9)
    for bad in (0, 0.0, -0.1, 1.0000001, float("nan"), float("inf"), True, "0.9", None):
        assert not is_discount(bad), bad
