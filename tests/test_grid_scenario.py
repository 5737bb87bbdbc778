"""Grid-world scenarios: the [grid] table, its errors, the built-ins, and `quicr-traffic run` / `plot` on them."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from quicr_traffic import scenario as sio
from quicr_traffic.errors import ScenarioError
from quicr_traffic.study import run_study
from test_cli import PNG_MAGIC, assert_ok, assert_user_error, cli

GRID = """
name = "g"
model = "gridworld"
[grid]
distribution = "random"
side = 8
horizon = 6
reference_agents = 6
[drivers]
count = 6
[learning]
episodes = 20
seeds = 2
epsilon = 0.15
"""


def test_builtin_grid_scenarios_hold_the_seeds_settings() -> None:
    edge = sio.builtin("grid_edge_40")
    assert (edge.model, edge.grid.distribution, edge.drivers.count) == ("gridworld", "edge", (40,))
    assert (edge.learning.epsilon, edge.learning.alpha, edge.learning.seeds) == (0.15, 0.5, 30)
    p = edge.problem(40)
    assert (p.side, p.horizon, p.agents) == (20, 20, 40)
    assert sio.builtin("grid_random_40").grid.distribution == "random"
    for name in ("grid_edge_scaling", "grid_random_scaling"):
        s = sio.builtin(name)
        sizes = [(s.problem(n).side, s.problem(n).horizon) for n in s.drivers.count]
        assert s.drivers.count[0] == 40 and s.drivers.count[-1] == 400
        assert sizes[0] == (20, 20) and sizes[-1] == (63, 63)


def test_grid_scenario_round_trips_without_road_tables() -> None:
    s = sio.loads(GRID)
    text = sio.to_toml(s)
    assert "[grid]" in text and "[roads]" not in text and "[episode]" not in text
    assert sio.loads(text) == s and sio.loads(text).digest() == s.digest()
    assert sio.loads(GRID.replace('"random"', '"edge"')).digest() != s.digest()


def test_token_pay_is_written_only_when_set_so_existing_digests_stay() -> None:
    s = sio.loads(GRID)
    assert s.grid.token_pay == "once" and "token_pay" not in sio.to_toml(s)
    assert sio.loads(GRID.replace("side = 8", 'side = 8\ntoken_pay = "once"')).digest() == s.digest()
    literal = sio.loads(GRID.replace("side = 8", 'side = 8\ntoken_pay = "per_agent"'))
    assert 'token_pay = "per_agent"' in sio.to_toml(literal) and literal.digest() != s.digest()
    assert sio.loads(sio.to_toml(literal)) == literal
    assert literal.problem(6).per_agent and not s.problem(6).per_agent
    # The results of the built-in grid studies keep their digests: none of them sets the key.
    for name in ("grid_edge_40", "grid_random_40", "grid_edge_scaling", "grid_random_scaling"):
        assert "token_pay" not in sio.to_toml(sio.builtin(name))


def test_discount_is_written_only_when_set_and_reaches_the_learners(tmp_path: Path) -> None:
    s = sio.loads(GRID)
    assert s.grid.discount == 1.0 and "discount" not in sio.to_toml(s)
    assert sio.loads(GRID.replace("side = 8", "side = 8\ndiscount = 1.0")).digest() == s.digest()
    discounted = sio.loads(GRID.replace("side = 8", "side = 8\ndiscount = 0.9"))
    assert "discount = 0.9" in sio.to_toml(discounted) and discounted.digest() != s.digest()
    assert sio.loads(sio.to_toml(discounted)) == discounted
    for name in ("grid_edge_40", "grid_random_40", "grid_edge_scaling", "grid_random_scaling"):
        assert "discount" not in sio.to_toml(sio.builtin(name))
    # The scenario's discount is the one the learners use: its tables are train_grid's with that discount.
    from quicr_traffic.learners import train_grid

    tables = run_study(discounted, tmp_path / "d", workers=1, plots=False, progress=False).episodes
    rows = tables[(tables["algorithm"] == "quicr") & (tables["seed"] == 0)].sort_values("episode")
    direct = train_grid(discounted.problem(6), "quicr", 20, seed=discounted.learning.seed, trials=[0],
                        config=discounted.learning_config(), discount=0.9)
    assert np.array_equal(rows["global_reward"].to_numpy(), direct.global_reward[0])


@pytest.mark.parametrize("change, needle", [
    (('distribution = "random"', 'distribution = "cross"'), "[grid].distribution"),
    (("side = 8", "side = 1"), "[grid].side"),
    (("side = 8", "side = 8.5"), "[grid].side"),
    (("horizon = 6", "horizon = 0"), "[grid].horizon"),
    (("side = 8", "side = 8\nwidth = 3"), "[grid].width"),
    (("side = 8", "side = 8\nattractor_sigma = 0"), "[grid].attractor_sigma"),
    (("side = 8", "side = 8\ntoken_seed = -2"), "[grid].token_seed"),
    (("side = 8", 'side = 8\ntoken_pay = "twice"'), "[grid].token_pay"),
    (("side = 8", "side = 8\ntoken_pay = 1"), "[grid].token_pay"),
    (("side = 8", "side = 8\ndiscount = 0"), "[grid].discount"),
    (("side = 8", "side = 8\ndiscount = 1.5"), "[grid].discount"),
    (("side = 8", 'side = 8\ndiscount = "high"'), "[grid].discount"),
    (("epsilon = 0.15", 'epsilon = 0.15\nalgorithms = ["quicr", "per_driver"]'), "[learning].algorithms"),
    (("[drivers]", "[roads]\ncapacity = [1.0]\n[drivers]"), "[roads]"),
    (("[drivers]", "[episode]\nhorizon = 3\n[drivers]"), "[episode]"),
])
def test_bad_grid_keys_name_the_key(change, needle) -> None:
    with pytest.raises(ScenarioError) as info:
        sio.loads(GRID.replace(*change))
    assert needle in str(info.value)


def test_quicr_episode_is_a_grid_algorithm_only_and_its_runs_are_train_grids(tmp_path: Path) -> None:
    s = sio.loads(GRID.replace("epsilon = 0.15", 'epsilon = 0.15\nalgorithms = ["quicr", "quicr_episode"]'))
    assert s.learning.algorithms == ("quicr", "quicr_episode")
    tables = run_study(s, tmp_path / "e", workers=1, plots=False, progress=False).episodes
    from quicr_traffic.learners import train_grid

    rows = tables[(tables["algorithm"] == "quicr_episode") & (tables["seed"] == 1)].sort_values("episode")
    direct = train_grid(s.problem(6), "quicr_episode", 20, seed=s.learning.seed, trials=[1], config=s.learning_config())
    assert np.array_equal(rows["global_reward"].to_numpy(), direct.global_reward[0])
    # The road models have no such learner (their reward is paid at the last step only, where both readings of
    # the counterfactual coincide): refused with the key, the value and the model's own algorithms.
    with pytest.raises(ScenarioError, match=r"\[learning\]\.algorithms: expected algorithms of model 'abstract' among q, local, quicr, dl, "
                       r"per_driver, got 'quicr_episode'"):
        sio.loads('model = "abstract"\n[learning]\nalgorithms = ["quicr_episode"]\n')
    with pytest.raises(ScenarioError, match=r"\[learning\]\.algorithms.*among q, local, quicr, dl, per_driver, quicr_episode"):
        sio.loads(GRID.replace("epsilon = 0.15", 'epsilon = 0.15\nalgorithms = ["quicr_whole"]'))


def test_a_discount_below_one_with_another_rule_names_both_keys() -> None:
    text = GRID.replace("side = 8", "side = 8\ndiscount = 0.9").replace("epsilon = 0.15", 'epsilon = 0.15\nrule = "sarsa"')
    with pytest.raises(ScenarioError, match=r"\[grid\]\.discount.*\[learning\]\.rule"):
        sio.loads(text)


def test_grid_table_is_refused_outside_the_gridworld_model() -> None:
    with pytest.raises(ScenarioError, match=r"\[grid\]: only allowed"):
        sio.loads('model = "abstract"\n[grid]\nside = 5\n')


def test_pool_and_in_process_give_the_same_grid_tables(tmp_path: Path) -> None:
    s = sio.loads(GRID)
    one = run_study(s, tmp_path / "one", workers=1, plots=False, progress=False)
    two = run_study(s, tmp_path / "two", workers=2, plots=False, progress=False)
    key = ["algorithm", "drivers", "seed", "episode"]
    pd.testing.assert_frame_equal(one.episodes.sort_values(key).reset_index(drop=True),
                                  two.episodes.sort_values(key).reset_index(drop=True))
    assert set(one.episodes["algorithm"]) == {"q", "local", "quicr", "dl"}
    assert (one.episodes["model"] == "gridworld").all()
    assert one.episodes["performance"].between(0, 1).all()


def test_cli_runs_and_plots_a_grid_scenario(tmp_path: Path) -> None:
    path = tmp_path / "g.toml"
    path.write_text(GRID)
    proc = cli("run", path, "--out", "out", "--workers", "1", cwd=tmp_path)
    assert_ok(proc)
    assert "gridworld" in proc.stdout
    episodes = pd.read_parquet(tmp_path / "out" / "episodes.parquet")
    assert len(episodes) == 4 * 2 * 20 and (episodes["model"] == "gridworld").all()
    assert sio.load(tmp_path / "out" / "config.toml") == dataclasses.replace(sio.loads(GRID), source=None)
    (tmp_path / "out" / "learning_curves.png").unlink()
    assert_ok(cli("plot", "out", cwd=tmp_path))
    assert (tmp_path / "out" / "learning_curves.png").read_bytes()[:8] == PNG_MAGIC


def test_cli_bad_grid_key_is_one_line_exit_2(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(GRID.replace('distribution = "random"', 'distribution = "spiral"'))
    assert_user_error(cli("run", path, "--out", "out", cwd=tmp_path), "[grid].distribution", "spiral", "edge")
