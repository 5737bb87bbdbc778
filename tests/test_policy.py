"""Saved policies: .npz round trip without pickle, greedy evaluation on the abstract model and on SUMO."""

from __future__ import annotations

import numpy as np
import pytest

from quicr_traffic.errors import ConfigError
from quicr_traffic.learners import select_actions, train
from quicr_traffic.policy import Policy, evaluate, load_policy, save_policy
from quicr_traffic.road import RoadProblem, default_roads, start_roads


@pytest.fixture(scope="module")
def learned() -> Policy:
    problem = RoadProblem(default_roads(9), 9, "multi-step", 8)
    result = train(problem, "quicr", 300, seed=0, trials=[2])
    return Policy(q=result.q[0], algorithm="quicr", problem=problem, meta={"seed": 0, "trial": 2, "episodes": 300})


def test_a_policy_round_trips_through_npz_without_pickle(learned: Policy, tmp_path) -> None:
    path = save_policy(tmp_path / "quicr-n9-s2", learned)
    assert path.name == "quicr-n9-s2.npz"
    with np.load(path, allow_pickle=False) as data:  # nothing in it needs pickle
        assert set(data.files) == {"q", "capacity", "weight", "header"}
    back = load_policy(path)
    np.testing.assert_array_equal(back.q, learned.q)
    assert back.problem == learned.problem and back.algorithm == "quicr" and back.meta["trial"] == 2


def test_greedy_evaluation_is_the_argmax_policy(learned: Policy) -> None:
    performance = evaluate(learned, 4, seed=3)
    from quicr_traffic.dynamics import episode_streams
    from quicr_traffic.optimum import optimal_allocation
    from quicr_traffic.rewards import system_utility

    rng, _ = episode_streams(3)
    p, agent = learned.problem, np.arange(9)
    cap, wts = p.roads.arrays()
    star = optimal_allocation(9, cap, wts).value
    for e in range(4):
        u = rng.random((9, p.horizon + 1))
        roads = start_roads(u[:, 0], p.m)
        for t in range(p.horizon):
            roads = p.next_road[roads, select_actions(learned.q[agent, t, roads], u[:, t + 1], 0.0)]
        assert performance[e] == system_utility(np.bincount(roads, minlength=p.m), cap, wts) / star
    # The learned greedy policy beats an untrained (uniformly random) one on the same episodes.
    untrained = Policy(np.zeros_like(learned.q), "quicr", learned.problem, {})
    assert evaluate(learned, 30, seed=5).mean() > evaluate(untrained, 30, seed=5).mean() + 0.1


def test_evaluation_on_sumo_matches_the_abstract_model_when_uncongested(learned: Policy) -> None:
    pytest.importorskip("libsumo")
    from quicr_traffic.scenario import builtin, with_overrides

    sumo = with_overrides(builtin("sumo_highway"), drivers=(9,))
    on_sumo = evaluate(learned, 3, seed=1, scenario=sumo, epsilon=0.05)
    abstract = evaluate(learned, 3, seed=1, epsilon=0.05)
    np.testing.assert_array_equal(on_sumo, abstract)  # nine spread-out vehicles: every change completes


def test_bad_policies_and_arguments_are_clear_errors(learned: Policy, tmp_path) -> None:
    with pytest.raises(ConfigError, match="policy file not found"):
        load_policy(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ConfigError, match="not a quicr-traffic policy file"):
        load_policy(tmp_path / "junk.npz")
    np.savez(tmp_path / "other.npz", q=np.zeros(3))
    with pytest.raises(ConfigError, match="not a quicr-traffic policy file"):
        load_policy(tmp_path / "other.npz")
    with pytest.raises(ConfigError, match="does not fit the problem"):
        Policy(np.zeros((2, 2, 2, 2)), "quicr", learned.problem, {})
    with pytest.raises(ConfigError, match="episodes"):
        evaluate(learned, 0)
    from quicr_traffic.scenario import builtin

    with pytest.raises(ConfigError, match="a policy plays the road models .*'gridworld' scenario"):
        evaluate(learned, 1, scenario=builtin("grid_edge_40"))
    with pytest.raises(ConfigError, match="its road problem differs"):
        evaluate(learned, 1, scenario=builtin("single_step"))
    (tmp_path / "table.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ConfigError, match=r"not a quicr-traffic policy file \(not an .npz archive\)") as err:
        load_policy(tmp_path / "table.csv")
    assert "pickle" not in str(err.value)
    # A scenario plays the policy on its own model's dynamics: the abstract model's are the
    # default's, so the same seed gives the same episodes.
    abstract = builtin("traffic_50")
    if abstract.problem(learned.problem.drivers) == learned.problem:
        np.testing.assert_array_equal(evaluate(learned, 3, scenario=abstract), evaluate(learned, 3))


def test_save_q_writes_a_policy_per_run_that_evaluates(tmp_path) -> None:
    from tests.test_cli import assert_ok, assert_user_error, cli

    proc = cli("run", "--drivers", "9", "--seeds", "2", "--episodes", "40", "--algorithms", "quicr", "--workers", "1",
               "--no-plots", "--save-q", "--out", "out", cwd=tmp_path)
    assert_ok(proc)
    policy = load_policy(tmp_path / "out" / "runs" / "quicr-n9-s1.q.npz")
    # The saved Q-tables are the run's own: training the same trial again gives the same bits.
    again = train(policy.problem, "quicr", 40, seed=0, trials=[1])
    np.testing.assert_array_equal(policy.q, again.q[0])
    assert policy.meta == {"scenario": "traffic-50", "run_seed": 0, "trial": 1, "episodes": 40}
    assert evaluate(policy, 3).shape == (3,)
    assert not list((tmp_path / "out" / "runs").glob(".*.tmp"))
    assert_user_error(cli("run", "grid_edge_40", "--save-q", "--out", "g", cwd=tmp_path), "--save-q")


def test_save_q_on_sumo_writes_the_runs_own_table_and_it_plays_on_sumo(tmp_path) -> None:
    pytest.importorskip("libsumo")
    from quicr_traffic.scenario import builtin, with_overrides
    from quicr_traffic.sumo.training import run_sumo
    from tests.test_cli import assert_ok, cli

    proc = cli("run", "sumo_highway", "--drivers", "6", "--seeds", "1", "--episodes", "6", "--algorithms", "quicr",
               "--workers", "1", "--no-plots", "--save-q", "--out", "out", cwd=tmp_path)
    assert_ok(proc)
    policy = load_policy(tmp_path / "out" / "runs" / "quicr-n6-s0.q.npz")
    s = with_overrides(builtin("sumo_highway"), drivers=(6,), episodes=6, seeds=1)
    again = np.zeros_like(policy.q)
    run_sumo(s, "quicr", 6, 0, q=again)  # the same trial once more: SUMO is deterministic per seed
    np.testing.assert_array_equal(policy.q, again)
    assert np.count_nonzero(policy.q) > 0
    played = evaluate(policy, 2, seed=3, scenario=s)
    assert played.shape == (2,) and np.all((played > 0) & (played <= 1 + 1e-12))
