"""Every learning rule and greedy evaluation on real SUMO (libsumo), highway and ring.

A rule is shown to be applied by replay: the numpy reference (``apply_rule``) replays
each recorded SUMO episode (lanes SUMO reported, actions taken, rewards paid) into a
Q-table of its own, which must equal the SUMO loop's bit for bit, and every action of
the next episode must be the one that Q-table and the run's draws choose. Replaying
with a wrong rule (TD(0) in place of the scenario's) gives another table.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from quicr_traffic import scenario as scenario_io
from quicr_traffic.tables import evaluation_rows, summarize, training_rows
from quicr_traffic.learners import DRAW_CHUNK, LearningConfig, apply_rule, select_actions, trial_keys
from quicr_traffic.streams import episode_draws
from quicr_traffic.sumo.training import eval_sumo_seeds, run_sumo, sumo_seeds

REPO = Path(__file__).resolve().parents[2]
HIGHWAY = REPO / "scenarios" / "sumo_highway.toml"


def scenario(name: str, drivers: int, episodes: int, **learning) -> scenario_io.Scenario:
    base = scenario_io.load(HIGHWAY) if name == "highway" else scenario_io.builtin("sumo_ring")
    s = scenario_io.with_overrides(base, episodes=episodes, seeds=1, drivers=(drivers,))
    return replace(s, learning=replace(s.learning, **learning))


def recorded_run(s: scenario_io.Scenario, algorithm: str, drivers: int):
    episodes = []
    problem = s.problem(drivers)
    q = np.zeros((drivers, problem.horizon, problem.states, problem.actions))
    table, _ = run_sumo(s, algorithm, drivers, 0, on_episode=lambda e, played: episodes.append(played), q=q)
    return table, episodes, q


def replay(s: scenario_io.Scenario, drivers: int, episodes, config: LearningConfig) -> tuple[int, np.ndarray]:
    """The replayed Q-table, and the recorded actions that it and the run's draws would not choose."""
    problem = s.problem(drivers)
    (key,) = trial_keys(s.learning.seed, [0])
    draws = episode_draws(key, 0, DRAW_CHUNK, drivers, problem.horizon + 1)
    q = np.zeros((drivers, problem.horizon, problem.states, problem.actions))
    agent = np.arange(drivers)
    wrong = 0
    for e, played in enumerate(episodes):
        for t in range(problem.horizon):
            chosen = select_actions(q[agent, t, played.roads[:, t]], draws[e][:, t + 1], config.epsilon)
            wrong += int(np.count_nonzero(chosen != played.actions[:, t]))
        rewards = np.zeros((drivers, problem.horizon))
        rewards[:, -1] = played.rewards
        apply_rule(q, played.roads, played.actions, rewards, config)
    return wrong, q


@pytest.mark.parametrize(
    ("network", "rule", "algorithm"),
    [("highway", "sarsa", "quicr"), ("highway", "monte_carlo", "dl"), ("ring", "q_lambda", "local"),
     ("ring", "td_lambda", "quicr")],
)
def test_sumo_applies_the_scenarios_rule(network: str, rule: str, algorithm: str) -> None:
    drivers = 12 if network == "highway" else 50
    lam = {"lambda_": 0.6} if rule in ("q_lambda", "td_lambda") else {}
    # Much exploration, so that Sarsa's target (the action taken) often differs from the max.
    s = scenario(network, drivers, 8, rule=rule, epsilon=0.4, **lam)
    config = s.learning_config()
    assert config.rule == rule
    table, episodes, q = recorded_run(s, algorithm, drivers)
    assert len(table) == len(episodes) == 8 and table["requested_shifts"].sum() > 0
    wrong, replayed = replay(s, drivers, episodes, config)
    assert wrong == 0 and np.array_equal(q, replayed) and np.count_nonzero(q) > drivers
    # The check has teeth: TD(0) on the same episodes learns another table.
    _, td0 = replay(s, drivers, episodes, replace(config, rule="q"))
    assert not np.array_equal(q, td0)


def test_sumo_greedy_evaluation_rows_and_training_unchanged() -> None:
    s = scenario("highway", 12, 5, rule="monte_carlo")
    plain, _ = run_sumo(s, "quicr", 12, 0)
    evaluated = replace(s, learning=replace(s.learning, eval_every=2, eval_episodes=2))
    table, _ = run_sumo(evaluated, "quicr", 12, 0)
    train_part, eval_part = training_rows(table), evaluation_rows(table)
    # Training is the same bits with or without the greedy episodes in between.
    pd.testing.assert_frame_equal(train_part.drop(columns=["phase", "eval_episode"]).reset_index(drop=True), plain)
    # Points 0, 2, 4, two greedy episodes each: real SUMO episodes with their measures.
    assert eval_part["episode"].tolist() == [0, 0, 2, 2, 4, 4]
    assert eval_part["eval_episode"].tolist() == [0, 1] * 3
    assert (eval_part["mean_speed"] > 5).all() and (eval_part[[f"k_{j}" for j in range(9)]].sum(axis=1) == 12).all()
    assert eval_part["requested_shifts"].dtype == np.int64
    np.testing.assert_allclose(eval_part["performance"], eval_part["global_reward"] / eval_part["optimum"])
    summary = summarize(table)
    assert summary["greedy_after"].tolist() == [4]
    assert summary["greedy_final_mean"].iloc[0] == pytest.approx(eval_part["performance"].iloc[-2:].mean())
    # Deterministic, and the evaluation's SUMO seeds are apart from the training's.
    again, _ = run_sumo(evaluated, "quicr", 12, 0)
    pd.testing.assert_frame_equal(table, again)
    assert not set(eval_sumo_seeds(0, 0, 6)) & set(sumo_seeds(0, 0, 5))


def test_sumo_ring_greedy_evaluation_measures_sumos_utility() -> None:
    s = scenario("ring", 50, 2, eval_every=2, eval_episodes=1)
    table, _ = run_sumo(s, "quicr", 50, 0)
    eval_part = evaluation_rows(table)
    assert len(eval_part) == 2 and (eval_part["measured_utility"] > 0).all()
    assert (eval_part["measured_optimum"] == training_rows(table)["measured_optimum"].iloc[0]).all()


def test_cli_runs_a_sumo_rule_with_greedy_evaluation(tmp_path: Path) -> None:
    text = HIGHWAY.read_text().replace('"../networks', f'"{REPO}/networks')
    text = text.replace("[learning]\n", '[learning]\nrule = "td_lambda"\nlambda = 0.5\neval_every = 2\neval_episodes = 1\n')
    path = tmp_path / "rules.toml"
    path.write_text(text)
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "quicr_traffic.cli", "run", str(path), "--out", str(out), "--seeds", "1",
         "--episodes", "2", "--drivers", "10", "--algorithms", "quicr", "--workers", "1", "--no-plots"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
    )
    assert proc.returncode == 0, proc.stderr
    episodes = pd.read_parquet(out / "episodes.parquet")
    assert episodes["phase"].tolist() == ["train", "train", "eval", "eval"]
    assert episodes.loc[episodes["phase"] == "eval", "episode"].tolist() == [0, 2]
    assert 'rule = "td_lambda"' in (out / "config.toml").read_text()
