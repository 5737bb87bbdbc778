"""Greedy evaluation through scenarios, the runner and the tables (``[learning] eval_every``)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from quicr_traffic import scenario as sio
from quicr_traffic.errors import ScenarioError
from quicr_traffic.tables import evaluation_rows, summarize, training_rows
from quicr_traffic.learners import train
from quicr_traffic.study import run_study


def evaluated(every: int = 25, per_point: int = 4) -> sio.Scenario:
    s = sio.with_overrides(sio.builtin("traffic_50"), seeds=2, episodes=60, drivers=(12,), algorithms=("q", "quicr"))
    return replace(s, learning=replace(s.learning, eval_every=every, eval_episodes=per_point))


def test_evaluation_rows_follow_the_training_rows_and_match_train(tmp_path) -> None:
    s = evaluated()
    study = run_study(s, tmp_path / "out", workers=1, progress=False, plots=True)
    episodes = pd.read_parquet(tmp_path / "out" / "episodes.parquet")
    train_part, eval_part = training_rows(episodes), evaluation_rows(episodes)
    assert len(train_part) == 2 * 2 * 60
    # Points 0, 25, 50 (60 is no multiple of 25), 4 greedy episodes each.
    assert len(eval_part) == 2 * 2 * 3 * 4
    assert sorted(eval_part["episode"].unique()) == [0, 25, 50]
    assert sorted(eval_part["eval_episode"].unique()) == [0, 1, 2, 3]
    assert train_part["eval_episode"].isna().all()
    # The rows are train()'s own evaluation, bit for bit.
    result = train(s.problem(12), "quicr", 60, seed=0, trials=[1], eval_every=25, eval_episodes=4)
    mine = eval_part[(eval_part["algorithm"] == "quicr") & (eval_part["seed"] == 1)].sort_values(["episode", "eval_episode"])
    np.testing.assert_allclose(mine["global_reward"].to_numpy(), result.evaluation.global_reward[0].ravel(), rtol=1e-15)
    # And training is exactly the run without evaluation.
    plain = train(s.problem(12), "quicr", 60, seed=0, trials=[1])
    rows = train_part[(train_part["algorithm"] == "quicr") & (train_part["seed"] == 1)].sort_values("episode")
    np.testing.assert_allclose(rows["global_reward"].to_numpy(), plain.global_reward[0], rtol=1e-15)
    # The summary reports the greedy policy at the last point, from the evaluation rows alone.
    summary = study.summary.set_index("algorithm")
    last = mine[mine["episode"] == 50]["performance"].mean()
    other = eval_part[(eval_part["algorithm"] == "quicr") & (eval_part["seed"] == 0) & (eval_part["episode"] == 50)]
    assert summary.loc["quicr", "greedy_after"] == 50
    assert summary.loc["quicr", "greedy_final_mean"] == pytest.approx((last + other["performance"].mean()) / 2)
    assert summary.loc["quicr", "final_performance_mean"] == summarize(train_part).set_index("algorithm").loc[
        "quicr", "final_performance_mean"]
    # Resuming trusts the runs: their record counts the evaluation rows.
    again = run_study(s, tmp_path / "out", workers=1, progress=False, plots=False)
    assert again.computed == 0 and again.skipped == 4


def test_evaluation_keys_are_validated_and_invisible_when_off() -> None:
    assert "eval_every" not in sio.to_toml(sio.builtin("traffic_50"))  # old digests stay as they were
    text = sio.to_toml(evaluated(10, 3))
    assert "eval_every = 10" in text and "eval_episodes = 3" in text
    assert sio.loads(text) == evaluated(10, 3)
    base = sio.to_toml(sio.builtin("traffic_50"))
    with pytest.raises(ScenarioError, match=r"\[learning\]\.eval_every"):
        sio.loads(base.replace("[learning]\n", "[learning]\neval_every = -1\n"))
    with pytest.raises(ScenarioError, match=r"\[learning\]\.eval_episodes"):
        sio.loads(base.replace("[learning]\n", "[learning]\neval_every = 5\neval_episodes = 0\n"))
    # Every model takes it (SUMO: tests/sumo/test_rules_and_evaluation.py; grid: tests/test_grid_rules.py).
    for name in ("sumo_highway", "grid_edge_40"):
        text = sio.to_toml(sio.builtin(name)).replace("[learning]\n", "[learning]\neval_every = 5\nrule = \"sarsa\"\n")
        assert (sio.loads(text).learning.eval_every, sio.loads(text).learning.rule) == (5, "sarsa")
