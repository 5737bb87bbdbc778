"""Rewards measured by SUMO: the settled interval, its replays from a saved state, and each scheme's reward.

Real libsumo throughout. Drivers without dawdling (``imperfection = 0``) replay a saved
interval exactly, which is what makes a one-vehicle counterfactual measurable.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from quicr_traffic import scenario as sio
from quicr_traffic.errors import ScenarioError
from quicr_traffic.rewards import SCHEME_CODES, measured_terms
from quicr_traffic.sumo import SumoConfig
from quicr_traffic.sumo.ring import SumoRing, ring_positions
from quicr_traffic.sumo.training import MeasuredRewards, run_sumo

NETWORKS = Path(__file__).resolve().parents[2] / "networks"
RING50 = NETWORKS / "ring9_n50.net.xml"

MEASURED = """
name = "measured"
model = "sumo"
[roads]
weight = [1, 5, 10, 1, 5, 10, 1, 5, 10]
[drivers]
count = 50
[learning]
algorithms = ["quicr", "dl"]
episodes = 3
seeds = 1
[sumo]
network = "package:ring9_n{drivers}.net.xml"
route = ["ab", "ba"]
settle = true
imperfection = 0.0
rewards = "measured"
objective = "throughput"
"""


@pytest.fixture(scope="module")
def small_ring(tmp_path_factory) -> Path:
    from tests.sumo.conftest import ring_network

    return ring_network(tmp_path_factory.mktemp("ring3"), length=150.0, lanes=3)


def _settled(ring: SumoRing, start: np.ndarray, last: np.ndarray) -> None:
    ring.reset(start, episode_seed=11)
    for _ in range(3):
        ring.step(start)
    ring.step(last)
    ring.settle(save_state=True)


def test_a_replay_without_an_edit_reproduces_the_settled_interval():
    config = SumoConfig(network=RING50, route=("ab", "ba"), imperfection=0.0)
    lanes = np.arange(50) % 9
    with SumoRing(config, roads=9, drivers=50, seed=1) as ring:
        _settled(ring, lanes, lanes)
        factual, speeds = ring.last_flow.copy(), ring.last_speeds.copy()
        measures = ring.episode_measures()
        again = ring.replay()
        removed = ring.replay(remove=0)
        assert ring.episode_measures() == measures  # the factual episode's, not the replay's
    np.testing.assert_allclose(again, factual, atol=0.05)  # the state file rounds positions
    # Each lane's flow is its vehicles' speeds summed: the odometer-based speeds agree.
    assert speeds.sum() == pytest.approx(factual.sum(), rel=2e-3)
    # Removing agent 0 (lane 0) takes its own flow away from lane 0 and changes no empty lane.
    assert removed[0] < factual[0] - 1.0
    assert factual.sum() - removed.sum() > 1.0


def test_with_dawdling_replays_would_not_agree():
    # Why measured rewards need imperfection = 0: SUMO 1.28 does not restore the dawdling's
    # random numbers, so two replays of one saved interval differ.
    config = SumoConfig(network=RING50, route=("ab", "ba"))
    lanes = np.arange(50) % 9
    with SumoRing(config, roads=9, drivers=50, seed=1) as ring:
        _settled(ring, lanes, lanes)
        first, second = ring.replay(), ring.replay()
    assert abs(first.sum() - second.sum()) > 0.05


def test_every_schemes_measured_reward_on_three_lanes_and_five_vehicles(small_ring: Path):
    # Five vehicles on a 3-lane, 150 m ring; vehicle 4 moves from lane 2 to lane 1 at the
    # last decision, the others stay. Each reward is checked against SUMO's own numbers:
    # the settled interval's flows and speeds and the replays from its saved state.
    config = SumoConfig(network=small_ring, route=("ab", "ba"), imperfection=0.0)
    start = np.array([0, 0, 1, 2, 2])
    last = np.array([0, 0, 1, 2, 1])
    weight = np.array([1.0, 5.0, 10.0])
    with SumoRing(config, roads=3, drivers=5, seed=3) as ring:
        _settled(ring, start, last)
        road = ring.lanes.copy()
        assert road.tolist() == last.tolist()  # the change completed before the settled interval
        prev = start.copy()
        flow, speeds = ring.last_flow.copy(), ring.last_speeds.copy()
        k = np.bincount(road, minlength=3)
        got = {}
        for objective in ("throughput", "weighted"):
            for scheme in ("global", "local", "per_driver", "quicr", "dl"):
                rewards = MeasuredRewards(ring, SCHEME_CODES[scheme], weight, objective)
                got[objective, scheme] = (rewards(road, prev, k, None, None), rewards.replays)
        without = {j: ring.replay(remove=int(np.flatnonzero(road == j)[0])) for j in range(3)}
        moved_back = ring.replay(move=(4, 2))
    for objective, w in (("throughput", np.ones(3)), ("weighted", weight)):
        g = float(np.sum(w * flow))
        np.testing.assert_allclose(got[objective, "global"][0], np.full(5, g))
        np.testing.assert_allclose(got[objective, "local"][0], (w * flow)[road])
        np.testing.assert_allclose(got[objective, "per_driver"][0], w[road] * speeds)
        quicr, replays = got[objective, "quicr"]
        assert replays == 3  # one re-simulation per occupied lane, not one per driver
        np.testing.assert_allclose(quicr, [g - float(np.sum(w * without[j])) for j in road], atol=1e-9)
        dl, replays = got[objective, "dl"]
        assert replays == 1  # one lane pair in use: 2 -> 1
        np.testing.assert_allclose(dl[:4], 0.0)  # the drivers who stayed
        assert dl[4] == pytest.approx(g - float(np.sum(w * moved_back)), abs=1e-9)
    # A driver's removal is felt: on these short lanes nobody's measured QUICR reward is 0.
    assert np.all(np.abs(got["throughput", "quicr"][0]) > 0.1)


def test_measured_reward_runs_are_deterministic_and_record_throughput():
    s = sio.loads(MEASURED)
    first, _ = run_sumo(s, "quicr", 50, 0)
    second, _ = run_sumo(s, "quicr", 50, 0)
    pd.testing.assert_frame_equal(first, second)
    np.testing.assert_allclose(first["throughput"], 3.6 * first["measured_utility"], rtol=2e-3)
    # The learners were taught by SUMO: the same run under model rewards plays other episodes.
    model = replace(s, options=replace(s.sumo, rewards="model"))
    other, _ = run_sumo(model, "quicr", 50, 0)
    assert not first["k_0"].equals(other["k_0"]) or not first["measured_utility"].equals(other["measured_utility"])


@pytest.mark.parametrize(("change", "message"), [
    ('settle = true\nimperfection = 0.0\nrewards = "measured"\nobjective = "fast"', r"\[sumo\]\.objective: expected one of"),
    ('rewards = "measured"', r"need settle = true, the interval they are measured on; imperfection = 0"),
    ('settle = true\nrewards = "measured"', r"need imperfection = 0: a saved state replays exactly"),
    ('counterfactuals = "joint"', r"\[sumo\]\.counterfactuals: only used with rewards = \"measured\""),
    ('overtake_right = "yes"', r"\[sumo\]\.overtake_right: expected true or false"),
    ('imperfection = 2.0', r"\[sumo\]\.imperfection: expected a number in \[0, 1\]"),
])
def test_bad_measured_reward_settings_are_refused_naming_the_key(change, message):
    text = MEASURED.split("settle = true")[0] + change + "\n"
    with pytest.raises(ScenarioError, match=message):
        sio.loads(text)


def test_measured_rewards_need_a_ring_and_name_every_missing_condition_at_once():
    highway = MEASURED.replace('network = "package:ring9_n{drivers}.net.xml"\nroute = ["ab", "ba"]',
                               'network = "package:highway9.net.xml"')
    with pytest.raises(ScenarioError, match=r"\[sumo\]\.rewards: \"measured\" rewards need a ring network"):
        sio.loads(highway)
    bare = highway.replace("settle = true\nimperfection = 0.0\n", "")
    with pytest.raises(ScenarioError, match=r"need a ring network.*; settle = true.*; imperfection = 0"):
        sio.loads(bare)
    # objective changes only a ring's measured utility: elsewhere it would change nothing.
    with pytest.raises(ScenarioError, match=r"\[sumo\]\.objective: SUMO's measured utility is measured on a ring"):
        sio.loads(bare.replace('rewards = "measured"\n', ""))


def test_the_env_refuses_measured_rewards_it_would_not_compute():
    pytest.importorskip("pettingzoo")
    from quicr_traffic.envs import parallel_env
    from quicr_traffic.errors import ConfigError

    with pytest.raises(ConfigError, match=r'rewards = "measured" runs in quicr-traffic run'):
        parallel_env(sio.loads(MEASURED))


def test_a_throughput_objective_counts_flows_unweighted():
    flow = np.array([10.0, 20.0, 0.0])
    weight = np.array([1.0, 5.0, 10.0])
    np.testing.assert_allclose(measured_terms(flow, weight, "throughput"), flow)
    np.testing.assert_allclose(measured_terms(flow, weight, "weighted"), [10.0, 100.0, 0.0])


def test_overtake_right_switches_the_coupling_to_a_slower_left_lane(tmp_path):
    # A 30 m/s lane (index 0, the rightmost) beside a loaded 12 m/s lane on its left. SUMO's
    # European rule (LC2013) keeps the fast lane's drivers behind slower left leaders above
    # 60 km/h; lcOvertakeRight = 1 (overtake_right) lets them pass.
    from tests.sumo.conftest import ring_network

    network = ring_network(tmp_path, length=500.0, lanes=2, speeds=[30.0, 12.0])
    lanes = np.array([0] * 8 + [1] * 12)
    fast = {}
    for rule in (False, True):
        config = SumoConfig(network=network, route=("ab", "ba"), overtake_right=rule, imperfection=0.0)
        with SumoRing(config, roads=2, drivers=20, seed=1) as ring:
            ring.reset(lanes, episode_seed=5)
            for t in range(8):
                ring.step(lanes, measure=t == 7)
            fast[rule] = float(ring.last_speeds[lanes == 0].mean())
    assert fast[True] > 20.0  # free to drive near the 30 m/s limit
    assert fast[False] < fast[True] - 5.0  # held to the slow lane's pace


def test_a_replayed_counterfactual_agrees_with_a_whole_episode_rerun_without_the_vehicle():
    # 20 random allocations of 50 drivers on the ring, every driver staying (no lane change),
    # 4 intervals then the settled one. QUICR's counterfactual for lane j is re-simulated from
    # the settled interval's saved state with one vehicle of lane j removed; the brute force
    # reruns the whole episode without that vehicle (the others at the same start positions).
    # They differ only by what the vehicle did before the interval, which must stay within
    # the seed-to-seed spread of G (other placements of the same allocation).
    rng = np.random.default_rng(2026)
    config = SumoConfig(network=RING50, route=("ab", "ba"), imperfection=0.0)
    cases, replayed = [], []
    with SumoRing(config, roads=9, drivers=50, seed=1) as ring:
        for case in range(20):
            lanes = rng.integers(0, 9, 50)
            where = ring_positions(lanes, rng, ring.ring.usable)
            ring.reset(lanes, episode_seed=100 + case, start_positions=where)
            for _ in range(4):
                ring.step(lanes)
            ring.settle(save_state=True)
            agent = int(rng.integers(0, 50))
            replayed.append(ring.replay(remove=agent).sum())
            cases.append((lanes, where, agent))
        spread = []
        for case, (lanes, _, _) in enumerate(cases[:5]):
            values = []
            for seed in range(4):
                ring.reset(lanes, episode_seed=1000 + 10 * case + seed)
                for _ in range(4):
                    ring.step(lanes)
                ring.settle()
                values.append(ring.last_flow.sum())
            spread.append(np.std(values, ddof=1))
    rerun = []
    with SumoRing(config, roads=9, drivers=49, seed=1) as ring:
        for case, (lanes, where, agent) in enumerate(cases):
            keep = np.arange(50) != agent
            ring.reset(lanes[keep], episode_seed=100 + case, start_positions=where[keep])
            for _ in range(4):
                ring.step(lanes[keep])
            ring.settle()
            rerun.append(ring.last_flow.sum())
    gap = np.abs(np.asarray(replayed) - np.asarray(rerun))
    noise = float(np.mean(spread))
    assert noise > 1.0  # placements matter: a real spread to compare against
    assert np.median(gap) < noise
    assert np.max(gap) < 3 * noise


def test_the_joint_counterfactual_takes_one_replay_and_matches_where_lanes_do_not_touch(small_ring: Path):
    # Lanes 0 and 2 loaded, lane 1 between them empty: removing a vehicle from one lane cannot
    # change the other, so one joint replay gives each lane's separate counterfactual.
    config = SumoConfig(network=small_ring, route=("ab", "ba"), imperfection=0.0)
    lanes = np.array([0, 0, 2, 2, 2])
    weight = np.array([1.0, 5.0, 10.0])
    with SumoRing(config, roads=3, drivers=5, seed=3) as ring:
        _settled(ring, lanes, lanes)
        k = np.bincount(lanes, minlength=3)
        separate = MeasuredRewards(ring, SCHEME_CODES["quicr"], weight, "weighted")
        joint = MeasuredRewards(ring, SCHEME_CODES["quicr"], weight, "weighted", joint=True)
        apart = separate(lanes, lanes, k, None, None)
        together = joint(lanes, lanes, k, None, None)
    assert (separate.replays, joint.replays) == (2, 1)
    np.testing.assert_allclose(together, apart, atol=0.05)


def test_the_run_time_estimate_counts_the_replays_of_measured_rewards():
    from quicr_traffic.models.sumo import STATE_FILE_SECONDS, SUMO_VEHICLE_STEPS_PER_SECOND

    s = sio.loads(MEASURED)
    model = replace(s, options=replace(s.sumo, rewards="model"))
    measured_steps, rate = s.plugin.episode_cost(s, 50)
    model_steps, _ = model.plugin.episode_cost(model, 50)
    # 9 lanes: 9 replayed 10 s intervals of 50 vehicles, and 10 state files.
    assert model_steps == 50 * 9 * 10  # 8 decisions and the settled interval
    assert measured_steps == model_steps + 9 * 50 * 10 + 10 * STATE_FILE_SECONDS * SUMO_VEHICLE_STEPS_PER_SECOND
    assert rate == SUMO_VEHICLE_STEPS_PER_SECOND
