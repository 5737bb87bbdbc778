"""The learning rules beyond TD(0) on the grid world: by hand, against the reference, engines bit-identical."""

from __future__ import annotations

import numpy as np
import pytest

from quicr_traffic.gridworld import GridProblem
from quicr_traffic.learners import (
    GRID_ALGORITHMS,
    RULES,
    LearningConfig,
    apply_rule,
    play_grid_episode,
    train_grid,
)
from quicr_traffic.rewards import SCHEME_CODES

VALUES_3X3 = tuple((s + 1) / 10 for s in range(9))
SMALL = GridProblem.build("random", 9, 21, 9, token_seed=5)
SMALL_EPISODES = 70
CONFIGS = {
    "sarsa": LearningConfig(epsilon=0.15, rule="sarsa"),
    "q_lambda": LearningConfig(epsilon=0.15, rule="q_lambda", lam=0.7),
    "td_lambda": LearningConfig(epsilon=0.15, rule="td_lambda", lam=0.7),
    "monte_carlo": LearningConfig(epsilon=0.15, rule="monte_carlo"),
    "monte_carlo-first": LearningConfig(epsilon=0.15, rule="monte_carlo", first_visit=True),
}


def one_episode(rule: str, layers: int = 2, **kwargs) -> np.ndarray:
    # 1 agent on 3 x 3 from square 4, epsilon 0 and zero Q: the draws pick right (4 -> 5, token 0.6)
    # then up (5 -> 8, token 0.9); local rewards 0.6 and 0.9.
    p = GridProblem(3, 1, 2, VALUES_3X3)
    q = np.zeros((1, layers, 9, 4))
    value = play_grid_episode(q, np.array([[0.1, 0.3]]), p, LearningConfig(epsilon=0.0, alpha=0.5, rule=rule, **kwargs),
                              SCHEME_CODES["local"])
    assert value == pytest.approx(1.5)
    return q


def test_each_rule_on_one_grid_episode_by_hand() -> None:
    # Sarsa: step 0 reads Q(1, 5, up) = 0 before step 1 writes it: 0.5 * 0.6; step 1: 0.5 * 0.9.
    q = one_episode("sarsa")
    assert (q[0, 0, 4, 0], q[0, 1, 5, 1]) == pytest.approx((0.3, 0.45)) and np.count_nonzero(q) == 2
    # Monte Carlo: returns 1.5 and 0.9.
    q = one_episode("monte_carlo")
    assert (q[0, 0, 4, 0], q[0, 1, 5, 1]) == pytest.approx((0.75, 0.45))
    # Sarsa(lambda = 0.5): delta_0 = 0.6 -> Q0 = 0.3, trace 0.5; delta_1 = 0.9 -> Q1 = 0.45 and
    # Q0 += 0.5 * 0.9 * 0.5 = 0.225.
    q = one_episode("td_lambda", lam=0.5)
    assert (q[0, 0, 4, 0], q[0, 1, 5, 1]) == pytest.approx((0.525, 0.45))
    # Watkins: step 1's action (up on 5) was tied-greedy, so the trace survives: the same.
    assert np.array_equal(one_episode("q_lambda", lam=0.5), q)


def test_untimed_first_visit_differs_from_every_visit_when_a_square_recurs() -> None:
    # With the square alone as state, (4, down) recurs: 4 -down-> 1 -down-> 1 (the wall) -up-> 4 -down-> 1.
    # Local rewards 0.2, 0, 0.5, 0 (tokens are taken once); returns 0.7, 0.5, 0.5, 0.
    p = GridProblem(3, 1, 4, VALUES_3X3)
    u = np.array([[0.8, 0.8, 0.3, 0.8]])  # zero Q, epsilon 0: floor(4 u) = down, down, up, down
    every, first = np.zeros((1, 1, 9, 4)), np.zeros((1, 1, 9, 4))
    for q, fv in ((every, False), (first, True)):
        value = play_grid_episode(q, u, p, LearningConfig(epsilon=0.0, alpha=0.5, rule="monte_carlo", first_visit=fv),
                                  SCHEME_CODES["local"])
        assert value == pytest.approx(0.7)
        assert (q[0, 0, 1, 3], q[0, 0, 1, 1]) == pytest.approx((0.25, 0.25))
    # Every visit: 0.5 * 0.7, then += 0.5 * (0 - 0.35); first visit: the first only.
    assert every[0, 0, 4, 3] == pytest.approx(0.175) and first[0, 0, 4, 3] == pytest.approx(0.35)


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_untimed_trace_errors_read_the_table_the_episode_was_played_with(engine: str) -> None:
    # The recurring path above, Sarsa(0.5), alpha 0.5, zero Q: every error is its step's reward
    # (0.2, 0, 0.5, 0), the Q-values it reads being those the episode was played with, all 0, so
    # step = (0.1, 0, 0.25, 0) and, from the last step back, S = (0.1625, 0.125, 0.25, 0).
    # (4, down) gets S_0 + S_3, (1, down) S_1, (1, up) S_2. Step by step, step 2's error would
    # have read the 0.1 that step 0 had written into (4, down).
    p = GridProblem(3, 1, 4, VALUES_3X3)
    u = np.array([[0.8, 0.8, 0.3, 0.8]])
    q = np.zeros((1, 1, 9, 4))
    config = LearningConfig(epsilon=0.0, alpha=0.5, rule="td_lambda", lam=0.5)
    if engine == "numpy":
        value = play_grid_episode(q, u, p, config, SCHEME_CODES["local"])
    else:
        pytest.importorskip("numba")
        from quicr_traffic import _grid_kernels

        out = np.zeros(1)
        _grid_kernels.grid_kernel(RULES["td_lambda"])(
            q, u[None], p.next_square, p.start, np.ascontiguousarray(p.token_values), 0.0, 0.5, 0.5, False,
            SCHEME_CODES["local"], False, 1, out, np.zeros(9, dtype=np.int64), 1.0)
        value = out[0]
    assert value == pytest.approx(0.7)
    assert (q[0, 0, 4, 3], q[0, 0, 1, 3], q[0, 0, 1, 1]) == pytest.approx((0.1625, 0.125, 0.25), abs=1e-15)
    assert np.count_nonzero(q) == 3


@pytest.mark.parametrize("engine", ["numpy", "numba"])
@pytest.mark.parametrize("trace_rule, one_step", [("q_lambda", "q"), ("td_lambda", "sarsa")])
def test_timed_grid_lambda_zero_reproduces_the_one_step_tables_exactly(engine: str, trace_rule: str,
                                                                       one_step: str) -> None:
    if engine == "numba":
        pytest.importorskip("numba")
    runs = [train_grid(SMALL, "quicr", 40, seed=6, trials=2, engine=engine,
                       config=LearningConfig(epsilon=0.15, rule=rule, lam=0.0)) for rule in (trace_rule, one_step)]
    assert np.array_equal(runs[0].q, runs[1].q) and np.array_equal(runs[0].global_reward, runs[1].global_reward)
    assert np.count_nonzero(runs[0].q) > 0


@pytest.mark.parametrize("algorithm", GRID_ALGORITHMS)
def test_timed_td0_online_equals_apply_rule_on_the_recorded_episode(algorithm: str) -> None:
    # The grid's online TD(0) and learners.apply_rule give the same bits when the step is in the state,
    # which is why the other rules may apply their updates at the episode's end.
    rng = np.random.default_rng(1)
    q_online = rng.random((SMALL.agents, SMALL.horizon, SMALL.squares, 4)).round(1)
    q_replay = q_online.copy()
    config = LearningConfig(epsilon=0.15)
    u = rng.random((SMALL.agents, SMALL.horizon))
    code = SCHEME_CODES[{"q": "global"}.get(algorithm, algorithm)]
    play_grid_episode(q_online, u, SMALL, config, code)
    recorded = replay_grid(q_replay, u, code, config)
    assert recorded > 0 and np.array_equal(q_online, q_replay)


def replay_grid(q: np.ndarray, u: np.ndarray, code: int, config: LearningConfig) -> int:
    """Play without learning, recording the episode, then apply_rule; returns the nonzero updates."""
    from quicr_traffic.gridworld import RIGHT, step_outcome
    from quicr_traffic.learners import select_actions
    from quicr_traffic.rewards import token_rewards, track_sole_observers

    n, horizon = SMALL.agents, SMALL.horizon
    agent = np.arange(n)
    remaining = SMALL.token_values.copy()
    sole = np.full(SMALL.squares, -1, dtype=np.int64)
    path = np.empty((n, horizon + 1), dtype=np.int64)
    actions = np.empty((n, horizon), dtype=np.int64)
    rewards = np.empty((n, horizon))
    path[:, 0] = SMALL.start
    for t in range(horizon):
        actions[:, t] = select_actions(q[agent, t, path[:, t]], u[:, t], config.epsilon)
        path[:, t + 1] = SMALL.next_square[path[:, t], actions[:, t]]
        count, occupied = step_outcome(path[:, t + 1], SMALL.squares)
        rewards[:, t] = token_rewards(code, path[:, t + 1], SMALL.next_square[path[:, t], RIGHT], count, occupied,
                                      remaining, False, sole, SMALL.token_values)
        track_sole_observers(sole, path[:, t + 1], count, occupied, remaining)
        remaining[occupied] = 0.0
    before = q.copy()
    apply_rule(q, path, actions, rewards, config)
    return int(np.count_nonzero(q != before))


@pytest.mark.parametrize("observe_time", [True, False])
@pytest.mark.parametrize("name", list(CONFIGS))
def test_grid_engines_agree_bit_for_bit_for_every_rule(name: str, observe_time: bool) -> None:
    pytest.importorskip("numba")
    kwargs = dict(seed=3, trials=[0, 4], visit_episodes=25, observe_time=observe_time, config=CONFIGS[name])
    fast = train_grid(SMALL, "quicr", SMALL_EPISODES, engine="numba", **kwargs)
    slow = train_grid(SMALL, "quicr", SMALL_EPISODES, engine="numpy", **kwargs)
    assert np.array_equal(fast.q, slow.q)
    assert np.array_equal(fast.global_reward, slow.global_reward)
    assert np.array_equal(fast.visits, slow.visits)
    assert np.count_nonzero(fast.q) > 0


@pytest.mark.parametrize("algorithm", GRID_ALGORITHMS)
def test_grid_engines_agree_for_every_scheme_under_sarsa_lambda(algorithm: str) -> None:
    pytest.importorskip("numba")
    config = CONFIGS["td_lambda"]
    fast = train_grid(SMALL, algorithm, 40, seed=2, trials=1, engine="numba", config=config)
    slow = train_grid(SMALL, algorithm, 40, seed=2, trials=1, engine="numpy", config=config)
    assert np.array_equal(fast.q, slow.q) and np.array_equal(fast.global_reward, slow.global_reward)


def test_grid_rules_learn_different_tables_and_q_is_the_default() -> None:
    tables = {rule: train_grid(SMALL, "quicr", 40, seed=1, engine="numpy",
                               config=LearningConfig(epsilon=0.15, rule=rule, lam=0.5)).q for rule in RULES}
    names = list(tables)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            assert not np.array_equal(tables[a], tables[b]), (a, b)
    default = train_grid(SMALL, "quicr", 40, seed=1, engine="numpy")
    assert np.array_equal(default.q, tables["q"])


def test_grid_greedy_evaluation_leaves_training_alone_and_engines_agree() -> None:
    pytest.importorskip("numba")
    config = CONFIGS["q_lambda"]
    plain = train_grid(SMALL, "quicr", 60, seed=4, trials=2, config=config, engine="numpy")
    runs = [train_grid(SMALL, "quicr", 60, seed=4, trials=2, config=config, engine=engine,
                       eval_every=30, eval_episodes=3) for engine in ("numpy", "numba")]
    for run in runs:
        assert np.array_equal(run.q, plain.q) and np.array_equal(run.global_reward, plain.global_reward)
        assert run.evaluation.after.tolist() == [0, 30, 60]
        assert run.evaluation.global_reward.shape == (2, 3, 3)
    assert np.array_equal(runs[0].evaluation.global_reward, runs[1].evaluation.global_reward)
    ev = runs[0].evaluation
    # Untrained Q is all zero: the greedy policy breaks ties at random and earns something.
    assert (ev.global_reward > 0).all() and (ev.optimum == SMALL.upper_bound()).all()
    # A greedy episode played by hand from the final tables (the last point is the run's end) with the evaluation stream is the last value.
    from quicr_traffic.learners import evaluation_generators

    (stream,) = evaluation_generators(4, [1])
    draws = [stream.random((3, SMALL.agents, SMALL.horizon)) for _ in range(3)]
    q = runs[0].q[1].copy()
    value = play_grid_episode(q, draws[2][1], SMALL, LearningConfig(epsilon=0.0), SCHEME_CODES["quicr"], learn=False)
    assert value == ev.global_reward[1, 2, 1] and np.array_equal(q, runs[0].q[1])


def test_grid_scenario_with_a_rule_and_greedy_evaluation_through_the_cli(tmp_path) -> None:
    import subprocess
    import sys
    from pathlib import Path

    import pandas as pd

    from quicr_traffic import scenario as sio

    repo = Path(__file__).resolve().parents[1]
    text = sio.to_toml(sio.builtin("grid_edge_40")).replace(
        "[learning]\n", '[learning]\nrule = "monte_carlo"\nfirst_visit = true\neval_every = 5\neval_episodes = 2\n')
    path = tmp_path / "grid.toml"
    path.write_text(text)
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "quicr_traffic.cli", "run", str(path), "--out", str(out), "--seeds", "2",
         "--episodes", "10", "--algorithms", "quicr,dl", "--workers", "1", "--no-plots"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300,
        env={"PYTHONPATH": str(repo), "PATH": "/usr/bin:/bin"},
    )
    assert proc.returncode == 0, proc.stderr
    episodes = pd.read_parquet(out / "episodes.parquet")
    evals = episodes[episodes["phase"] == "eval"]
    assert len(episodes) == 2 * 2 * (10 + 3 * 2) and sorted(evals["episode"].unique()) == [0, 5, 10]
    # The rows are train_grid's own, bit for bit.
    s = sio.loads(text)
    result = train_grid(s.problem(40), "dl", 10, seed=0, trials=[1], config=s.learning_config(),
                        eval_every=5, eval_episodes=2)
    mine = evals[(evals["algorithm"] == "dl") & (evals["seed"] == 1)]
    np.testing.assert_allclose(mine["global_reward"].to_numpy(), result.evaluation.global_reward[0].ravel(), rtol=1e-12)
    train_rows = episodes[(episodes["phase"] == "train") & (episodes["algorithm"] == "dl") & (episodes["seed"] == 1)]
    np.testing.assert_allclose(train_rows["global_reward"].to_numpy(), result.global_reward[0], rtol=1e-12)
    summary = pd.read_csv(out / "summary.csv")
    assert (summary["greedy_after"] == 10).all()
