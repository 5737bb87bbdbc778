"""The TD(0) learners: the action rule, the update, determinism, engine identity, and learning.

The numba engine compiles once per action count (cached on disk by numba);
every problem here uses 3 actions (multi-step) or 9 (single-step on the
default road set), so the whole file triggers at most two compilations.
"""

from __future__ import annotations

import numpy as np
import pytest

from quicr_traffic.errors import ConfigError
from quicr_traffic.learners import (
    ALGORITHMS,
    DRAW_CHUNK,
    LearningConfig,
    TrainingResult,
    scheme_for,
    select_actions,
    play_episode,
    td_update,
    train,
    trial_keys,
)
from quicr_traffic.optimum import optimal_allocation, optimal_allocation_reachable
from quicr_traffic.rewards import SCHEME_CODES, agent_rewards, reward_tables, system_utility
from quicr_traffic.road import RoadProblem, default_roads, start_roads
from quicr_traffic.streams import episode_draws

#: Small problems for identity and determinism: 21 drivers is more than one
#: kernel group of 16, and 70 episodes cross two draw-chunk boundaries.
SMALL_DRIVERS = 21
SMALL_EPISODES = 70
SMALL_PROBLEMS = {
    "multi-step-T8": RoadProblem(default_roads(SMALL_DRIVERS), SMALL_DRIVERS, "multi-step", 8),
    "multi-step-T3": RoadProblem(default_roads(SMALL_DRIVERS), SMALL_DRIVERS, "multi-step", 3),
    "single-step": RoadProblem(default_roads(SMALL_DRIVERS), SMALL_DRIVERS, "single-step", 1),
}


def assert_results_equal(a: TrainingResult, b: TrainingResult) -> None:
    """Bit-identical results (array_equal, not allclose)."""
    assert np.array_equal(a.q, b.q)
    assert np.array_equal(a.global_reward, b.global_reward)
    assert np.array_equal(a.occupancy, b.occupancy)
    assert np.array_equal(a.optimum, b.optimum)


# --------------------------------------------------------------------------- configuration


def test_default_config_is_the_papers_traffic_setting() -> None:
    config = LearningConfig()
    assert (config.epsilon, config.alpha) == (0.05, 0.5)


@pytest.mark.parametrize("epsilon", [-0.01, 1.01, float("nan"), "0.1", None])
def test_epsilon_outside_unit_interval_raises(epsilon) -> None:
    with pytest.raises(ConfigError, match="epsilon"):
        LearningConfig(epsilon=epsilon)


@pytest.mark.parametrize("alpha", [0.0, -0.5, 1.5, float("nan"), "0.5"])
def test_alpha_outside_half_open_interval_raises(alpha) -> None:
    with pytest.raises(ConfigError, match="alpha"):
        LearningConfig(alpha=alpha)


@pytest.mark.parametrize("epsilon, alpha", [(0.0, 1.0), (1.0, 1e-9), (0, 1)])
def test_boundary_values_are_accepted_unchanged(epsilon, alpha) -> None:
    config = LearningConfig(epsilon=epsilon, alpha=alpha)
    assert (config.epsilon, config.alpha) == (epsilon, alpha)


def test_algorithms_map_to_schemes() -> None:
    assert ALGORITHMS == ("q", "local", "quicr", "dl", "per_driver")
    assert [scheme_for(a) for a in ALGORITHMS] == ["global", "local", "quicr", "dl", "per_driver"]


TINY = RoadProblem(default_roads(5), 5, "multi-step", 2)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"algorithm": "sarsa"}, "algorithm"),
        ({"algorithm": "global"}, "algorithm"),  # a scheme name, not an algorithm
        ({"episodes": 0}, "episodes"),
        ({"episodes": -3}, "episodes"),
        ({"episodes": 10.0}, "episodes"),
        ({"engine": "cuda"}, "engine"),
        ({"engine": "Numba"}, "engine"),
        ({"trials": 0}, "trials"),
        ({"trials": []}, "trials"),
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "seed"),
    ],
)
def test_train_rejects_bad_arguments(kwargs: dict, match: str) -> None:
    args = {"problem": TINY, "algorithm": "quicr", "episodes": 3} | kwargs
    with pytest.raises(ConfigError, match=match):
        train(**args)


def test_train_rejects_negative_trial_indices() -> None:
    with pytest.raises(ConfigError, match="trials"):
        train(TINY, "quicr", 3, trials=[-1])


# --------------------------------------------------------------------------- select_actions


def test_greedy_choice_is_the_argmax() -> None:
    rng = np.random.default_rng(0)
    q = rng.normal(size=(200, 5))  # continuous values: no ties
    u = rng.random(200)
    np.testing.assert_array_equal(select_actions(q, u, 0.0), q.argmax(axis=-1))
    # With epsilon > 0, every draw at or above epsilon is greedy too.
    greedy = u >= 0.3
    np.testing.assert_array_equal(select_actions(q, u, 0.3)[greedy], q.argmax(axis=-1)[greedy])


def test_ties_are_broken_uniformly() -> None:
    row = np.array([1.0, 3.0, 3.0, 0.0, 3.0])  # three greedy actions: 1, 2, 4
    n = 30_000
    grid = (np.arange(n) + 0.5) / n
    picks = select_actions(np.broadcast_to(row, (n, 5)), grid, 0.0)
    counts = np.bincount(picks, minlength=5)
    assert counts[0] == counts[3] == 0
    assert counts[[1, 2, 4]].tolist() == [n // 3] * 3  # the draw splits into exact thirds
    # Random draws, with exploration on: among greedy choices, each tie near 1/3.
    rng = np.random.default_rng(1)
    u = rng.random(60_000)
    picks = select_actions(np.broadcast_to(row, (60_000, 5)), u, 0.1)
    greedy = picks[u >= 0.1]
    assert set(np.unique(greedy)) == {1, 2, 4}
    np.testing.assert_allclose(np.bincount(greedy, minlength=5)[[1, 2, 4]] / greedy.size, 1 / 3, atol=0.01)


def test_all_zero_q_is_uniform_over_every_action() -> None:
    n = 9_000
    picks = select_actions(np.zeros((n, 3)), (np.arange(n) + 0.5) / n, 0.05)
    np.testing.assert_allclose(np.bincount(picks, minlength=3) / n, 1 / 3, atol=2 / n)


def test_draws_below_epsilon_explore_uniformly() -> None:
    row = np.array([0.0, 0.0, 9.0, 0.0])  # action 2 is the unique greedy one
    epsilon, n = 0.25, 40_000
    u = (np.arange(n) + 0.5) / n * epsilon  # every draw explores
    counts = np.bincount(select_actions(np.broadcast_to(row, (n, 4)), u, epsilon), minlength=4)
    assert counts.tolist() == [n // 4] * 4
    # floor(u / epsilon * A): the ends of the exploring range.
    assert select_actions(row[None, :], np.array([0.0]), epsilon).tolist() == [0]
    assert select_actions(row[None, :], np.array([np.nextafter(epsilon, 0.0)]), epsilon).tolist() == [3]
    # Draws at or above epsilon never explore.
    above = np.linspace(epsilon, np.nextafter(1.0, 0.0), 1000)
    assert np.all(select_actions(np.broadcast_to(row, (1000, 4)), above, epsilon) == 2)


def test_epsilon_one_always_explores() -> None:
    row = np.array([5.0, 0.0, 0.0])
    n = 3_000
    picks = select_actions(np.broadcast_to(row, (n, 3)), (np.arange(n) + 0.5) / n, 1.0)
    assert np.bincount(picks, minlength=3).tolist() == [1000, 1000, 1000]


def test_select_actions_keeps_batch_shape() -> None:
    rng = np.random.default_rng(2)
    q = rng.integers(0, 3, (4, 6, 3)).astype(float)
    u = rng.random((4, 6))
    out = select_actions(q, u, 0.2)
    assert out.shape == (4, 6) and out.dtype == np.int64
    np.testing.assert_array_equal(out.reshape(-1), select_actions(q.reshape(24, 3), u.reshape(24), 0.2))


@pytest.fixture(scope="module")
def compiled_choose():
    """The kernel's own action rule (``_kernels._choose``), compiled, over a batch of rows."""
    numba = pytest.importorskip("numba")
    from quicr_traffic import _kernels

    @numba.njit
    def choose_all(q, u, epsilon):
        n, actions = q.shape
        flat = q.reshape(-1)
        out = np.empty(n, dtype=np.int64)
        for i in range(n):
            out[i] = _kernels._choose(flat, i * actions, u[i], epsilon, actions)
        return out

    return choose_all


@pytest.mark.parametrize("actions", [3, 9])
@pytest.mark.parametrize("epsilon", [0.0, 0.05, 0.5, 1.0])
def test_kernel_rule_equals_select_actions(compiled_choose, actions: int, epsilon: float) -> None:
    rng = np.random.default_rng(actions)
    q = rng.integers(0, 3, (5_000, actions)).astype(np.float64)  # many ties of every size
    q[:100] = 0.0
    u = rng.random(5_000)
    u[:10] = [0.0, epsilon, np.nextafter(epsilon, 0.0), np.nextafter(1.0, 0.0), 0.5, 0.05, 0.1, 0.9, 0.99, 0.01]
    u = np.clip(u, 0.0, np.nextafter(1.0, 0.0))
    np.testing.assert_array_equal(compiled_choose(q, u, epsilon), select_actions(q, u, epsilon))


# --------------------------------------------------------------------------- td_update


def test_td_update_hand_computed() -> None:
    # Two drivers, T = 2, 3 road-states, 3 actions, alpha = 0.5, reward 4 at the last step.
    q = np.zeros((2, 2, 3, 3))
    q[1, 1, 2, 1] = 6.0  # driver 1 already values action 1 in state (t=1, road 2)
    states = np.array([[1, 2, 2], [1, 2, 2]])
    actions = np.array([[2, 0], [2, 0]])
    rewards = np.array([[0.0, 4.0], [0.0, 4.0]])

    td_update(q, states, actions, rewards, 0.5)
    # Driver 0, t = 0: target 0 + max Q(1, 2, .) read *before* this episode's t = 1 update = 0.
    assert q[0, 0, 1, 2] == 0.0
    # t = 1: target is the reward alone (no future after the last step): 0 + 0.5 * (4 - 0).
    assert q[0, 1, 2, 0] == 2.0
    # Driver 1, t = 0: max over the next state's actions is 6 (an action not taken): 0.5 * 6.
    assert q[1, 0, 1, 2] == 3.0
    assert q[1, 1, 2, 0] == 2.0
    assert q[1, 1, 2, 1] == 6.0

    td_update(q, states, actions, rewards, 0.5)
    assert q[0, 0, 1, 2] == 1.0  # 0 + 0.5 * (0 + 2 - 0)
    assert q[0, 1, 2, 0] == 3.0  # 2 + 0.5 * (4 - 2)
    assert q[1, 0, 1, 2] == 4.5  # 3 + 0.5 * (0 + 6 - 3)
    # Nothing else moved.
    touched = np.zeros(q.shape, dtype=bool)
    touched[:, 0, 1, 2] = touched[:, 1, 2, 0] = True
    touched[1, 1, 2, 1] = True
    assert np.all(q[~touched] == 0.0)


def test_td_update_with_alpha_one_copies_the_target() -> None:
    q = np.zeros((1, 3, 1, 2))
    states = np.zeros((1, 4), dtype=np.int64)
    actions = np.array([[1, 0, 1]])
    rewards = np.array([[0.0, 0.0, 7.5]])
    for _ in range(3):
        td_update(q, states, actions, rewards, 1.0)
    # The final reward travels back one layer per episode (undiscounted).
    assert q[0, :, 0].tolist() == [[0.0, 7.5], [7.5, 0.0], [0.0, 7.5]]


def test_play_episode_uses_the_road_model_hooks() -> None:
    # The SUMO backend plugs in its own start and move; the rewards follow the roads they return.
    problem = RoadProblem(default_roads(6), 6, "multi-step", 3)
    cap, wts = problem.roads.arrays()
    tables = reward_tables(6, cap, wts)
    u = np.random.default_rng(0).random((6, 4))
    q = np.zeros((6, 3, problem.m, 3))
    moves: list[int] = []

    def move(step: int, requested: np.ndarray) -> np.ndarray:
        moves.append(step)
        return np.full_like(requested, 4 + step % 2)  # the simulator puts everyone on road 4, 5, 4

    episode = play_episode(q, u, problem, LearningConfig(), SCHEME_CODES["dl"], tables,
                           start=lambda drawn: np.zeros_like(drawn), move=move)
    assert moves == [0, 1, 2]
    np.testing.assert_array_equal(episode.roads, [[0, 4, 5, 4]] * 6)
    assert episode.occupancy.tolist() == [0, 0, 0, 0, 6, 0, 0, 0, 0]
    # dl against road 5, where every driver was one step earlier.
    np.testing.assert_array_equal(episode.rewards, agent_rewards("dl", [4] * 6, [5] * 6, cap, wts))
    # The learner updated the (t, road) states it was actually in.
    assert np.any(q[:, 2, 5] != 0.0) and np.all(q[:, 2, :5] == 0.0)


# --------------------------------------------------------------------------- what train returns


def test_training_result_shapes_and_invariants() -> None:
    problem = SMALL_PROBLEMS["multi-step-T8"]
    result = train(problem, "quicr", 40, seed=3, trials=2)
    m = problem.m
    assert result.q.shape == (2, SMALL_DRIVERS, 8, m, 3)
    assert result.global_reward.shape == result.optimum.shape == result.performance.shape == (2, 40)
    assert result.occupancy.shape == (2, 40, m) and result.occupancy.dtype == np.int64
    assert np.all(result.occupancy.sum(axis=-1) == SMALL_DRIVERS)
    cap, wts = problem.roads.arrays()
    np.testing.assert_array_equal(result.global_reward, system_utility(result.occupancy, cap, wts))
    # T = m - 1: every road is reachable, so G* is the unconstrained optimum in every episode.
    assert np.all(result.optimum == optimal_allocation(SMALL_DRIVERS, cap, wts).value)
    np.testing.assert_array_equal(result.performance, result.global_reward / result.optimum)
    assert np.all(result.performance <= 1.0 + 1e-12) and np.all(result.performance > 0.0)
    assert np.any(result.q != 0.0)


def test_single_step_q_table_has_one_state() -> None:
    result = train(SMALL_PROBLEMS["single-step"], "dl", 5, seed=0)
    assert result.q.shape == (1, SMALL_DRIVERS, 1, 1, 9)


def test_reach_limited_optimum_follows_each_episodes_start_roads() -> None:
    problem = SMALL_PROBLEMS["multi-step-T3"]
    assert not problem.all_reachable
    episodes = 40
    result = train(problem, "q", episodes, seed=4, trials=[0, 5])
    cap, wts = problem.roads.arrays()
    for row, trial in enumerate([0, 5]):
        (key,) = trial_keys(4, [trial])
        draws = episode_draws(key, 0, episodes, SMALL_DRIVERS, 4)
        for e in range(episodes):
            starts = start_roads(draws[e, :, 0], problem.m)
            assert result.optimum[row, e] == optimal_allocation_reachable(starts, 3, cap, wts).value
    assert np.all(result.performance <= 1.0 + 1e-12)
    # Start roads come from the trial's stream alone, so another algorithm faces the same G*.
    np.testing.assert_array_equal(train(problem, "local", episodes, seed=4, trials=[0, 5]).optimum, result.optimum)


def test_episode_optimum_hook_is_called_per_episode_in_order_and_changes_nothing_else() -> None:
    problem = SMALL_PROBLEMS["multi-step-T3"]
    default = train(problem, "quicr", 40, seed=4, trials=[0, 5])
    seen: list[np.ndarray] = []

    def recorded(starts: np.ndarray) -> float:
        seen.append(starts.copy())
        return float(len(seen))  # the call's index: shows the order the values land in

    hooked = train(problem, "quicr", 40, seed=4, trials=[0, 5], episode_optimum=recorded)
    assert len(seen) == 80
    np.testing.assert_array_equal(hooked.optimum, np.arange(1.0, 81.0).reshape(2, 40))
    np.testing.assert_array_equal(hooked.occupancy, default.occupancy)
    np.testing.assert_array_equal(hooked.q, default.q)
    cap, wts = problem.roads.arrays()
    assert optimal_allocation_reachable(seen[41], 3, cap, wts).value == default.optimum[1, 1]
    # Every road reachable: G* is one constant and the hook is never asked.
    train(SMALL_PROBLEMS["multi-step-T8"], "q", 5, episode_optimum=recorded)
    assert len(seen) == 80


def test_progress_counts_every_trial_episode() -> None:
    seen: list[int] = []
    train(TINY, "quicr", 70, trials=2, progress=seen.append, engine="numpy")
    assert seen == [32, 32, 6, 32, 32, 6]  # the numpy engine's draw chunks
    seen.clear()
    train(TINY, "quicr", 70, trials=2, progress=seen.append)
    assert seen == [70, 70]  # the kernel's blocks hold about 2**20 agent-steps


@pytest.mark.parametrize("rule", ["q", "sarsa", "q_lambda"])
def test_the_kernels_blocks_are_invisible_in_the_results(rule: str, monkeypatch) -> None:
    from quicr_traffic.learners import traffic

    config = LearningConfig(rule=rule)
    whole = train(TINY, "dl", 70, trials=2, config=config)
    monkeypatch.setattr(traffic, "KERNEL_BLOCK_STEPS", 1)  # blocks of DRAW_CHUNK = 32 episodes
    seen: list[int] = []
    cut = train(TINY, "dl", 70, trials=2, config=config, progress=seen.append)
    assert seen == [32, 32, 6, 32, 32, 6]
    assert np.array_equal(whole.q, cut.q) and np.array_equal(whole.occupancy, cut.occupancy)


# --------------------------------------------------------------------------- determinism


@pytest.mark.parametrize("engine", ["numba", "numpy"])
def test_same_seed_same_bits(engine: str) -> None:
    problem = SMALL_PROBLEMS["multi-step-T3"]
    first = train(problem, "quicr", 40, seed=11, trials=2, engine=engine)
    second = train(problem, "quicr", 40, seed=11, trials=2, engine=engine)
    assert_results_equal(first, second)


@pytest.mark.parametrize("engine", ["numba", "numpy"])
def test_different_seeds_differ(engine: str) -> None:
    problem = SMALL_PROBLEMS["multi-step-T3"]
    a = train(problem, "quicr", 40, seed=11, engine=engine)
    b = train(problem, "quicr", 40, seed=12, engine=engine)
    assert not np.array_equal(a.q, b.q)
    assert not np.array_equal(a.occupancy, b.occupancy)
    # Within one run, trials are independent streams too.
    both = train(problem, "quicr", 40, seed=11, trials=2, engine=engine)
    assert not np.array_equal(both.q[0], both.q[1])


def test_a_trial_does_not_depend_on_its_batch() -> None:
    problem = SMALL_PROBLEMS["multi-step-T8"]
    alone = train(problem, "dl", 50, seed=5, trials=[2])
    batch = train(problem, "dl", 50, seed=5, trials=[0, 1, 2])
    np.testing.assert_array_equal(alone.q[0], batch.q[2])
    np.testing.assert_array_equal(alone.global_reward[0], batch.global_reward[2])
    np.testing.assert_array_equal(alone.occupancy[0], batch.occupancy[2])
    # trials=N means indices 0..N-1.
    assert_results_equal(train(problem, "dl", 50, seed=5, trials=3), batch)


@pytest.mark.parametrize("engine", ["numba", "numpy"])
def test_a_shorter_run_is_a_prefix_of_a_longer_one(engine: str) -> None:
    problem = SMALL_PROBLEMS["multi-step-T3"]
    short = train(problem, "quicr", 40, seed=9, trials=2, engine=engine)
    long = train(problem, "quicr", 100, seed=9, trials=2, engine=engine)
    np.testing.assert_array_equal(short.global_reward, long.global_reward[:, :40])
    np.testing.assert_array_equal(short.occupancy, long.occupancy[:, :40])
    np.testing.assert_array_equal(short.optimum, long.optimum[:, :40])


# --------------------------------------------------------------------------- engine identity


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("name", list(SMALL_PROBLEMS))
def test_numba_and_numpy_engines_agree_bit_for_bit(name: str, algorithm: str) -> None:
    problem = SMALL_PROBLEMS[name]
    fast = train(problem, algorithm, SMALL_EPISODES, seed=1, trials=2, engine="numba")
    reference = train(problem, algorithm, SMALL_EPISODES, seed=1, trials=2, engine="numpy")
    assert_results_equal(fast, reference)
    assert np.any(fast.q != 0.0)


@pytest.mark.parametrize("epsilon, alpha", [(0.0, 1.0), (1.0, 0.5), (0.3, 0.1)])
def test_engines_agree_at_other_hyper_parameters(epsilon: float, alpha: float) -> None:
    config = LearningConfig(epsilon=epsilon, alpha=alpha)
    problem = SMALL_PROBLEMS["multi-step-T3"]
    fast = train(problem, "quicr", SMALL_EPISODES, seed=2, config=config, engine="numba")
    reference = train(problem, "quicr", SMALL_EPISODES, seed=2, config=config, engine="numpy")
    assert_results_equal(fast, reference)


def test_engines_agree_with_one_driver_and_one_episode() -> None:
    problem = RoadProblem(default_roads(1), 1, "multi-step", 2)
    for episodes in (1, 2, DRAW_CHUNK, DRAW_CHUNK + 1):
        assert_results_equal(
            train(problem, "dl", episodes, seed=0, engine="numba"),
            train(problem, "dl", episodes, seed=0, engine="numpy"),
        )


# --------------------------------------------------------------------------- learning
#
# The paper's traffic setting at 50 drivers (Sec. 5.2, Figure 8): the default
# nine roads, T = 8, epsilon = 0.05, alpha = 0.5, 2000 episodes, 8 seeds.
# "Final" is the mean performance over the last 10% of episodes and all seeds;
# the early peak is the best 50-episode moving average of the seed-mean curve
# in the first half of the run.

LEARN_DRIVERS = 50
LEARN_EPISODES = 2000
LEARN_TRIALS = 8


@pytest.fixture(scope="module")
def multi_step_curves() -> dict[str, np.ndarray]:
    problem = RoadProblem(default_roads(LEARN_DRIVERS), LEARN_DRIVERS, "multi-step", 8)
    return {
        algorithm: train(problem, algorithm, LEARN_EPISODES, seed=0, trials=LEARN_TRIALS).performance
        for algorithm in ("q", "local", "quicr", "dl")
    }


@pytest.fixture(scope="module")
def single_step_curves() -> dict[str, np.ndarray]:
    problem = RoadProblem(default_roads(LEARN_DRIVERS), LEARN_DRIVERS, "single-step", 1)
    return {
        algorithm: train(problem, algorithm, LEARN_EPISODES, seed=0, trials=LEARN_TRIALS).performance
        for algorithm in ("q", "local", "quicr", "dl")
    }


def final(performance: np.ndarray) -> float:
    return float(performance[:, -LEARN_EPISODES // 10 :].mean())


def early_peak(performance: np.ndarray, window: int = 50) -> float:
    curve = performance.mean(axis=0)[: LEARN_EPISODES // 2]
    return float(np.convolve(curve, np.ones(window) / window, mode="valid").max())


def test_quicr_beats_q_local_and_dl_on_the_multi_step_problem(multi_step_curves) -> None:
    quicr = final(multi_step_curves["quicr"])
    assert quicr > final(multi_step_curves["q"])
    assert quicr > final(multi_step_curves["local"])
    assert quicr > final(multi_step_curves["dl"])
    assert quicr > 0.9


def test_local_declines_from_its_early_peak(multi_step_curves) -> None:
    # Tragedy of the commons: drivers learn the high-weight roads, then overuse them.
    local = multi_step_curves["local"]
    assert final(local) < early_peak(local) - 0.05


def test_performance_never_exceeds_the_optimum(multi_step_curves) -> None:
    for performance in multi_step_curves.values():
        assert np.all(performance <= 1.0 + 1e-12)


def test_single_step_dl_matches_quicr_and_local_collapses(single_step_curves) -> None:
    # Sec. 6: in one step dl is aligned, so it does as well as quicr; local still declines.
    quicr, dl = final(single_step_curves["quicr"]), final(single_step_curves["dl"])
    assert abs(dl - quicr) < 0.05
    assert quicr > final(single_step_curves["q"])
    assert quicr > final(single_step_curves["local"])
    assert final(single_step_curves["local"]) < early_peak(single_step_curves["local"]) - 0.05


# --------------------------------------------------------------------------- greedy evaluation


@pytest.mark.parametrize("kind, horizon", [("multi-step", 4), ("single-step", 1)])
def test_greedy_evaluation_leaves_training_untouched_and_agrees_across_engines(kind: str, horizon: int) -> None:
    problem = RoadProblem(default_roads(15), 15, kind, horizon)
    plain = train(problem, "quicr", 70, seed=4, trials=2)
    evaluated = {engine: train(problem, "quicr", 70, seed=4, trials=2, engine=engine, eval_every=32, eval_episodes=3)
                 for engine in ("numba", "numpy")}
    for result in evaluated.values():
        np.testing.assert_array_equal(result.q, plain.q)
        np.testing.assert_array_equal(result.global_reward, plain.global_reward)
    a, b = evaluated["numba"].evaluation, evaluated["numpy"].evaluation
    np.testing.assert_array_equal(a.after, [0, 32, 64])  # 70 is no multiple of 32
    assert a.global_reward.shape == (2, 3, 3) and a.occupancy.shape == (2, 3, 3, 9)
    np.testing.assert_array_equal(a.occupancy, b.occupancy)
    np.testing.assert_array_equal(a.global_reward, b.global_reward)
    assert np.all(a.occupancy.sum(axis=-1) == 15)


def test_greedy_evaluation_plays_the_argmax_policy_of_the_q_tables_then() -> None:
    # Evaluating a run of E episodes at its end must equal a greedy replay of its final Q-tables
    # with the evaluation stream's draws, done by hand here.
    from quicr_traffic.learners import evaluation_generators, select_actions

    problem = RoadProblem(default_roads(10), 10, "multi-step", 3)
    result = train(problem, "dl", 40, seed=1, trials=[5], eval_every=20, eval_episodes=2)
    stream = evaluation_generators(1, [5])[0]
    stream.random((2, 10, 4))  # point 0
    stream.random((2, 10, 4))  # point 20
    draws = stream.random((2, 10, 4))  # point 40, the final Q-tables
    q, agent = result.q[0], np.arange(10)
    for e, u in enumerate(draws):
        roads = start_roads(u[:, 0], 9)
        for t in range(3):
            greedy = select_actions(q[agent, t, roads], u[:, t + 1], 0.0)
            assert np.all(q[agent, t, roads, greedy] == q[agent, t, roads].max(axis=-1))
            roads = problem.next_road[roads, greedy]
        np.testing.assert_array_equal(result.evaluation.occupancy[0, 2, e], np.bincount(roads, minlength=9))
    # Before training every action ties: the greedy policy is uniformly random, the "random level".
    assert 0 < result.evaluation.performance[0, 0].mean() < 1


def test_bad_evaluation_arguments_name_the_key() -> None:
    problem = RoadProblem(default_roads(5), 5, "multi-step", 2)
    with pytest.raises(ConfigError, match="eval_every"):
        train(problem, "q", 5, eval_every=0)
    with pytest.raises(ConfigError, match="eval_episodes"):
        train(problem, "q", 5, eval_every=2, eval_episodes=0)
