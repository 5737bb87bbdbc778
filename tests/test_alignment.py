"""Measured alignment and sensitivity: hand-computed deviations, brute force, properties, learned policies.

The references recount occupancy from explicit road lists and write ``f`` and
the schemes' counterfactual definitions out in plain Python (``G(k) - G(k - e_j)``,
``G(k) - G(k - e_j + e_p)``), so they share no code with the module under test.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quicr_traffic.alignment import (
    COLUMNS,
    DEFAULT_SCHEMES,
    Deviations,
    EpisodeSample,
    FIGURE1_LEAVES,
    alignment_by_step,
    deviation_effects,
    figure1_example,
    draw_deviations,
    learned_alignment,
    sample_learned_episodes,
    measure,
    random_policy_episodes,
    replay,
    summarize,
)
from quicr_traffic.errors import ConfigError
from quicr_traffic.road import RoadProblem, RoadSet, default_roads

E = math.exp

# --------------------------------------------------------------------------- references


def g_of(roads: list[int], capacity, weight) -> float:
    counts = Counter(roads)
    return sum(w * counts.get(j, 0) * E(-counts.get(j, 0) / c) for j, (c, w) in enumerate(zip(capacity, weight)))


def reward_ref(scheme: str, i: int, roads: list[int], prev: int, capacity, weight) -> float:
    """Driver ``i``'s final reward from the definitions, on an explicit road list."""
    j = roads[i]
    g = g_of(roads, capacity, weight)
    others = roads[:i] + roads[i + 1 :]
    if scheme == "global":
        return g
    if scheme == "local":
        k = roads.count(j)
        return weight[j] * k * E(-k / capacity[j])
    if scheme == "quicr":
        return g - g_of(others, capacity, weight)
    if scheme == "dl":
        return g - g_of(others + [prev], capacity, weight)
    raise AssertionError(scheme)


def path_ref(start: int, actions: list[int], m: int) -> list[int]:
    road, path = start, [start]
    for a in actions:
        road = min(max(road + {0: 0, 1: -1, 2: 1}[a], 0), m - 1)
        path.append(road)
    return path


# --------------------------------------------------------------------------- a hand-computed case
#
# 3 roads, c = [1, 2, 1], w = [1, 2, 3], 3 drivers, T = 2 (actions: 0 stay, 1 down, 2 up).
#   driver 0: roads 0 0 0 (stay, stay)    driver 1: 1 1 2 (stay, up)    driver 2: 2 1 1 (down, stay)
#   final k = [1, 1, 1], previous roads [0, 1, 1].
#   f_0(1) = e^-1, f_0(2) = 2 e^-2, f_1(1) = 2 e^-.5, f_1(2) = 4 e^-1, f_2(1) = 3 e^-1, f_2(2) = 6 e^-2
#   G = 4 e^-1 + 2 e^-.5.
# Driver 1 deviates at t = 0 with "down": 1 -> 0, then its recorded "up": 0 -> 1. Final 1, previous 0,
# k' = [1, 2, 0], G' = 5 e^-1.

HAND = RoadProblem(RoadSet((1.0, 2.0, 1.0), (1.0, 2.0, 3.0)), 3, "multi-step", 2)
HAND_ROADS = np.array([[[0, 0, 0], [1, 1, 2], [2, 1, 1]]])
HAND_ACTIONS = np.array([[[0, 0], [0, 2], [1, 0]]])
# Own: driver 0 "down" at t = 1 (clipped at the end of the line: no change); driver 1 as above;
# driver 2 "up" at t = 1 (1 -> 2 instead of staying on 1).
HAND_OWN = Deviations(step=np.array([[1, 0, 1]]), action=np.array([[1, 1, 2]]))
# Others: driver 0 "up" at t = 1 (ends on 1); driver 1 "stay" at t = 1 (ends on 1); driver 2 "up" at t = 1 (2).
HAND_OTHERS = Deviations(step=np.array([[1, 1, 1]]), action=np.array([[2, 0, 2]]))


def test_replay_hand_computed() -> None:
    prev, final = replay(HAND_ROADS, HAND_ACTIONS, HAND_OWN, HAND.next_road)
    assert final.tolist() == [[0, 1, 2]]
    assert prev.tolist() == [[0, 0, 1]]
    # An "up" off the top of the line at t = 0 is a stay; the recorded "stay" then keeps road 2.
    clipped = Deviations(step=np.array([[0, 0, 0]]), action=np.array([[1, 1, 2]]))
    prev, final = replay(HAND_ROADS, HAND_ACTIONS, clipped, HAND.next_road)
    assert prev[0, 2] == final[0, 2] == 2


def test_replay_keeps_recorded_history_that_the_model_would_not_produce() -> None:
    # As in SUMO, where a requested shift can be refused: driver 1 asked "up" at t = 0 but stayed on 1.
    roads = np.array([[[0, 0, 0], [1, 1, 2], [2, 1, 1]]])
    actions = np.array([[[0, 0], [2, 2], [1, 0]]])
    late = Deviations(step=np.array([[0, 1, 0]]), action=np.array([[0, 0, 1]]))
    prev, final = replay(roads, actions, late, HAND.next_road)
    # Driver 1 deviates at t = 1 from its recorded road 1 (not from the model's 2): it stays on 1.
    assert prev[0, 1] == 1 and final[0, 1] == 1
    # Deviations that replace the recorded action by itself are a no-op on recorded model paths.
    same = Deviations(step=np.zeros((1, 3), dtype=np.int64), action=HAND_ACTIONS[..., 0])
    prev, final = replay(HAND_ROADS, HAND_ACTIONS, same, HAND.next_road)
    assert np.array_equal(final, HAND_ROADS[..., 2]) and np.array_equal(prev, HAND_ROADS[..., 1])
    prev, final = replay(HAND_ROADS, HAND_ACTIONS, HAND_OTHERS, HAND.next_road)
    assert final.tolist() == [[1, 1, 2]]
    assert prev.tolist() == [[0, 1, 1]]


def test_own_deviation_hand_computed() -> None:
    fx = deviation_effects(HAND_ROADS, HAND_ACTIONS, HAND, HAND_OWN, HAND_OTHERS)
    e1, eh = E(-1), E(-0.5)
    delta_g = e1 - 2 * eh  # 5 e^-1 - (4 e^-1 + 2 e^-.5)
    assert fx.delta_g[0, 1] == pytest.approx(delta_g, abs=1e-12)
    assert fx.own["global"][0, 1] == pytest.approx(delta_g, abs=1e-12)
    # local: f_2(1) = 3 e^-1  ->  f_1(2) = 4 e^-1.
    assert fx.own["local"][0, 1] == pytest.approx(e1, abs=1e-12)
    # quicr: f_2(1) - f_2(0) = 3 e^-1  ->  f_1(2) - f_1(1) = 4 e^-1 - 2 e^-.5; the change is delta G.
    assert fx.own["quicr"][0, 1] == pytest.approx(delta_g, abs=1e-12)
    # dl before (road 2, from 1): [f_2(1) - f_2(0)] - [f_1(2) - f_1(1)] = 2 e^-.5 - e^-1.
    # dl after (road 1, from 0, k' = [1, 2, 0]): [f_1(2) - f_1(1)] - [f_0(2) - f_0(1)]
    #   = 4 e^-1 - 2 e^-.5 - 2 e^-2 + e^-1.
    assert fx.own["dl"][0, 1] == pytest.approx(6 * e1 - 2 * E(-2) - 4 * eh, abs=1e-12)
    # Driver 0's "down" off the end of the line changes nothing.
    assert all(fx.own[s][0, 0] == 0.0 for s in DEFAULT_SCHEMES) and fx.delta_g[0, 0] == 0.0
    # Driver 2 at the last step (1 -> 2 from 1, k' = [1, 0, 2]): G' = e^-1 + 6 e^-2; dl moves as G does.
    assert fx.delta_g[0, 2] == pytest.approx(6 * E(-2) - 3 * e1 - 2 * eh, abs=1e-12)
    assert fx.own["dl"][0, 2] == pytest.approx(fx.delta_g[0, 2], abs=1e-12)
    assert fx.last_step.tolist() == [[True, False, True]]


def test_others_deviation_hand_computed() -> None:
    # Driver 1 keeps 1 1 2; drivers 0 and 2 end on 1 and 2: k = [0, 1, 2], G = 2 e^-.5 + 6 e^-2.
    fx = deviation_effects(HAND_ROADS, HAND_ACTIONS, HAND, HAND_OWN, HAND_OTHERS)
    e1, e2 = E(-1), E(-2)
    assert fx.others["global"][0, 1] == pytest.approx(6 * e2 - 4 * e1, abs=1e-12)
    assert fx.others["local"][0, 1] == pytest.approx(6 * e2 - 3 * e1, abs=1e-12)
    assert fx.others["quicr"][0, 1] == pytest.approx(6 * e2 - 6 * e1, abs=1e-12)
    # dl after: [f_2(2) - f_2(1)] - [f_1(2) - f_1(1)] = 6 e^-2 - 7 e^-1 + 2 e^-.5; before 2 e^-.5 - e^-1.
    assert fx.others["dl"][0, 1] == pytest.approx(6 * e2 - 6 * e1, abs=1e-12)


def test_summary_of_the_hand_case() -> None:
    fx = deviation_effects(HAND_ROADS, HAND_ACTIONS, HAND, HAND_OWN, HAND_OTHERS)
    frame = summarize(fx).set_index("scheme")
    assert list(summarize(fx).columns) == list(COLUMNS)
    # Two deviations move G (drivers 1 and 2), one of them at the last step (driver 2).
    assert (frame["alignment_samples"] == 2).all() and (frame["alignment_last_step_samples"] == 1).all()
    assert frame.loc["global", "alignment"] == frame.loc["quicr", "alignment"] == 1.0
    # Driver 1: delta G = e^-1 - 2 e^-.5 < 0, but local gains e^-1 > 0.
    assert frame.loc["local", "alignment"] < 1.0
    own_abs = np.mean(np.abs(fx.own["quicr"]))
    assert frame.loc["quicr", "own_mean_abs"] == pytest.approx(own_abs)
    assert frame.loc["quicr", "sensitivity"] == pytest.approx(own_abs / np.mean(np.abs(fx.others["quicr"])))


def test_dl_is_not_aligned_through_time_figure_1() -> None:
    # Seed Fig. 1 on a line of four roads, c = 1, w = [10, 9, 1, 8], one driver, T = 2.
    # Recorded 1 -> 1 -> 0 (stay, down): G = 10 e^-1, dl = G(e_0) - G(e_1) = e^-1.
    # Deviating at t = 0 with "up" (1 -> 2, then down -> 1): G = 9 e^-1, dl = G(e_1) - G(e_2) = 8 e^-1.
    # G falls, dl rises: the detour via the worst road is what dl rewards.
    problem = RoadProblem(RoadSet((1.0,) * 4, (10.0, 9.0, 1.0, 8.0)), 1, "multi-step", 2)
    roads, actions = np.array([[[1, 1, 0]]]), np.array([[[0, 1]]])
    through_time = Deviations(step=np.array([[0]]), action=np.array([[2]]))
    fx = deviation_effects(roads, actions, problem, through_time)
    assert fx.delta_g[0, 0] == pytest.approx(-E(-1), abs=1e-12)
    assert fx.own["dl"][0, 0] == pytest.approx(7 * E(-1), abs=1e-12)
    assert fx.own["quicr"][0, 0] == pytest.approx(-E(-1), abs=1e-12)
    frame = summarize(fx).set_index("scheme")
    assert frame.loc["dl", "alignment"] == 0.0
    assert frame.loc["quicr", "alignment"] == 1.0
    assert np.isnan(frame.loc["dl", "sensitivity"])  # no "others" deviations given
    # The same change made at the last step (1 -> 1 -> 2 instead of -> 0) is aligned for dl.
    last_step = Deviations(step=np.array([[1]]), action=np.array([[2]]))
    fx = deviation_effects(roads, actions, problem, last_step)
    assert np.sign(fx.own["dl"][0, 0]) == np.sign(fx.delta_g[0, 0]) == -1


def test_a_tie_between_identical_roads_is_no_change() -> None:
    # Single step, roads 0 and 1 identical: moving a driver from [2, 1] to [1, 2] leaves G unchanged.
    problem = RoadProblem(RoadSet((1.5, 1.5, 4.0), (2.0, 2.0, 1.0)), 3, "single-step", 1)
    roads, actions = np.array([[[2, 0], [2, 0], [2, 1]]]), np.array([[[0], [0], [1]]])
    own = Deviations(step=np.zeros((1, 3), dtype=np.int64), action=np.array([[1, 2, 1]]))
    frame = summarize(deviation_effects(roads, actions, problem, own)).set_index("scheme")
    # Driver 0's move is the tie; driver 1's (to road 2) moves G; driver 2's "deviation" is its own action.
    assert (frame["alignment_samples"] == 1).all()
    assert frame.loc["quicr", "alignment"] == frame.loc["dl", "alignment"] == 1.0


# --------------------------------------------------------------------------- brute force and properties


@st.composite
def problems_and_episodes(draw):
    m = draw(st.integers(2, 5))
    n = draw(st.integers(1, 6))
    kind = draw(st.sampled_from(["multi-step", "single-step"]))
    horizon = draw(st.integers(1, 4)) if kind == "multi-step" else 1
    capacity = tuple(draw(st.lists(st.floats(0.25, 10.0), min_size=m, max_size=m)))
    weight = tuple(draw(st.lists(st.floats(0.0, 10.0), min_size=m, max_size=m)))
    problem = RoadProblem(RoadSet(capacity, weight), n, kind, horizon)
    seed = draw(st.integers(0, 2**32 - 1))
    return problem, np.random.default_rng(seed)


@settings(max_examples=40, deadline=None)
@given(problems_and_episodes())
def test_effects_equal_brute_force_counterfactuals(case) -> None:
    problem, rng = case
    sample = random_policy_episodes(problem, 3, rng)
    own = draw_deviations(sample.actions, problem.actions, rng)
    others = draw_deviations(sample.actions, problem.actions, rng)
    fx = deviation_effects(sample.roads, sample.actions, problem, own, others)
    cap, wts = problem.roads.capacity, problem.roads.weight
    m, T = problem.m, problem.horizon
    for e in range(3):
        final = sample.roads[e, :, T].tolist()
        prev = sample.roads[e, :, T - 1].tolist()
        dev_paths, oth_paths = [], []
        for i in range(problem.drivers):
            for store, dev in ((dev_paths, own), (oth_paths, others)):
                acts = sample.actions[e, i].tolist()
                t = int(dev.step[e, i])
                acts[t] = int(dev.action[e, i])
                if problem.kind == "multi-step":
                    path = sample.roads[e, i, : t + 1].tolist()[:-1] + path_ref(int(sample.roads[e, i, t]), acts[t:], m)
                else:
                    path = [int(sample.roads[e, i, 0]), acts[0]]
                store.append(path)
        g = g_of(final, cap, wts)
        for i in range(problem.drivers):
            deviated = final.copy()
            deviated[i] = dev_paths[i][T]
            assert fx.delta_g[e, i] == pytest.approx(g_of(deviated, cap, wts) - g, abs=1e-9)
            world = [p[T] for p in oth_paths]
            world[i] = final[i]
            for s in DEFAULT_SCHEMES:
                before = reward_ref(s, i, final, prev[i], cap, wts)
                after = reward_ref(s, i, deviated, dev_paths[i][T - 1], cap, wts)
                assert fx.own[s][e, i] == pytest.approx(after - before, abs=1e-9)
                assert fx.others[s][e, i] == pytest.approx(reward_ref(s, i, world, prev[i], cap, wts) - before, abs=1e-9)


@settings(max_examples=30, deadline=None)
@given(problems_and_episodes())
def test_global_and_quicr_are_aligned_and_dl_within_a_step(case) -> None:
    problem, rng = case
    sample = random_policy_episodes(problem, 20, rng)
    frame = measure(problem, sample, rng).set_index("scheme")
    if frame.loc["global", "alignment_samples"] == 0:
        return  # nothing moved G (e.g. all weights 0)
    assert frame.loc["global", "alignment"] == 1.0
    assert frame.loc["quicr", "alignment"] == 1.0
    if frame.loc["dl", "alignment_last_step_samples"] > 0:
        assert frame.loc["dl", "alignment_last_step"] == 1.0
    if problem.kind == "single-step":
        assert frame.loc["dl", "alignment"] == 1.0  # every step is the last


def test_default_road_set_with_congestion() -> None:
    # 50 drivers, random play: local is not aligned, dl is not aligned through time,
    # and G is far less sensitive to a driver than quicr.
    problem = RoadProblem(default_roads(50), 50, "multi-step", 8)
    rng = np.random.default_rng(0)
    sample = random_policy_episodes(problem, 50, rng)
    frame = measure(problem, sample, rng).set_index("scheme")
    assert frame.loc["global", "alignment"] == frame.loc["quicr", "alignment"] == 1.0
    assert frame.loc["local", "alignment"] < 0.9
    assert frame.loc["dl", "alignment"] < 0.9
    assert frame.loc["dl", "alignment_last_step"] == 1.0
    assert frame.loc["global", "sensitivity"] < 1.0 < frame.loc["quicr", "sensitivity"]
    assert frame.loc["global", "sensitivity"] * 5 < frame.loc["quicr", "sensitivity"]
    assert frame["alignment_samples"].nunique() == 1 and frame.loc["dl", "alignment_samples"] > 1000


def test_measure_is_deterministic_and_repeats_add_samples() -> None:
    problem = RoadProblem(default_roads(10), 10, "multi-step", 3)
    sample = random_policy_episodes(problem, 5, np.random.default_rng(1))
    a = measure(problem, sample, np.random.default_rng(2))
    b = measure(problem, (sample.roads, sample.actions), np.random.default_rng(2))
    pd.testing.assert_frame_equal(a, b)
    c = measure(problem, sample, np.random.default_rng(2), repeats=3)
    assert c["alignment_samples"].iloc[0] > a["alignment_samples"].iloc[0]


def test_draw_deviations_changes_the_action() -> None:
    actions = np.random.default_rng(0).integers(0, 3, size=(4, 30, 5))
    dev = draw_deviations(actions, 3, np.random.default_rng(1))
    recorded = np.take_along_axis(actions, dev.step[..., None], axis=-1)[..., 0]
    assert dev.step.shape == dev.action.shape == (4, 30)
    assert np.all(dev.action != recorded)
    assert dev.step.min() >= 0 and dev.step.max() < 5
    assert set(np.unique(dev.action)) <= {0, 1, 2}


# --------------------------------------------------------------------------- errors


def test_bad_inputs_raise() -> None:
    with pytest.raises(ConfigError, match="roads must have shape"):
        deviation_effects(HAND_ROADS[:, :2], HAND_ACTIONS, HAND, HAND_OWN)
    with pytest.raises(ConfigError, match="actions must have shape"):
        deviation_effects(HAND_ROADS, HAND_ACTIONS[..., :1], HAND, HAND_OWN)
    with pytest.raises(ConfigError, match="roads must lie"):
        deviation_effects(HAND_ROADS + 5, HAND_ACTIONS, HAND, HAND_OWN)
    with pytest.raises(ConfigError, match="schemes"):
        deviation_effects(HAND_ROADS, HAND_ACTIONS, HAND, HAND_OWN, schemes=("nope",))
    with pytest.raises(ConfigError, match="own deviation steps"):
        deviation_effects(HAND_ROADS, HAND_ACTIONS, HAND, Deviations(HAND_OWN.step + 2, HAND_OWN.action))
    with pytest.raises(ConfigError, match="n_actions"):
        draw_deviations(HAND_ACTIONS, 1, np.random.default_rng(0))
    with pytest.raises(ConfigError, match="repeats"):
        measure(HAND, (HAND_ROADS, HAND_ACTIONS), np.random.default_rng(0), repeats=0)


# --------------------------------------------------------------------------- learned policies

SMALL = RoadProblem(default_roads(12), 12, "multi-step", 3)


def test_sample_learned_episodes_follow_the_model_and_are_deterministic() -> None:
    kwargs = dict(episodes=40, samples=9, seeds=2, seed=5)
    a = sample_learned_episodes(SMALL, "quicr", **kwargs)
    b = sample_learned_episodes(SMALL, "quicr", **kwargs)
    assert isinstance(a, EpisodeSample)
    assert a.roads.shape == (9, 12, 4) and a.actions.shape == (9, 12, 3)
    assert a.trial.tolist() == [0] * 5 + [1] * 4
    assert np.array_equal(a.roads, b.roads) and np.array_equal(a.actions, b.actions)
    for t in range(3):
        assert np.array_equal(a.roads[..., t + 1], SMALL.next_road[a.roads[..., t], a.actions[..., t]])
    assert a.global_reward.shape == a.optimum.shape == (9,)
    assert np.all(a.performance > 0) and np.all(a.performance <= 1 + 1e-12)
    # The play stream is the rng when one is given.
    c = sample_learned_episodes(SMALL, "quicr", rng=np.random.default_rng(0), **kwargs)
    d = sample_learned_episodes(SMALL, "quicr", rng=np.random.default_rng(0), **kwargs)
    assert np.array_equal(c.roads, d.roads) and not np.array_equal(a.roads, c.roads)


def test_learned_alignment_table() -> None:
    frame = learned_alignment(SMALL, ["quicr", "dl"], np.random.default_rng(0), episodes=40, samples=10, seeds=2)
    assert list(frame.columns) == ["algorithm", "performance", *COLUMNS]
    assert frame.shape[0] == 2 * len(DEFAULT_SCHEMES)
    quicr_rows = frame.set_index(["algorithm", "scheme"])
    assert quicr_rows.loc[("quicr", "quicr"), "alignment"] == 1.0
    assert quicr_rows.loc[("dl", "global"), "alignment"] == 1.0
    assert (frame["performance"] > 0).all() and (frame["performance"] <= 1 + 1e-12).all()


# --------------------------------------------------------------------------- alignment through time, seed Fig. 1


def test_alignment_by_step_of_the_hand_case() -> None:
    fx = deviation_effects(HAND_ROADS, HAND_ACTIONS, HAND, HAND_OWN, HAND_OTHERS)
    frame = alignment_by_step(fx, HAND_OWN.step).set_index(["scheme", "step"])
    # Driver 1 deviated at t = 0 (delta G != 0), driver 2 at t = 1; driver 0's deviation changed nothing.
    assert frame.loc[("quicr", 0), "samples"] == 1 and frame.loc[("quicr", 1), "samples"] == 1
    assert frame.loc[("quicr", 0), "alignment"] == frame.loc[("quicr", 1), "alignment"] == 1.0
    assert frame.loc[("local", 0), "alignment"] == 0.0  # driver 1: local gains while G falls
    with pytest.raises(ConfigError, match="step must have shape"):
        alignment_by_step(fx, np.zeros((2, 3), dtype=np.int64))


def test_figure1_example_exactly() -> None:
    # Leaves LL, LR, RL, RR with G = 10, 8, 5, 0; action 0 is "right", as in the seed's grid world.
    frame = figure1_example().set_index("path")
    assert tuple(frame.index) == FIGURE1_LEAVES
    assert frame["G"].tolist() == pytest.approx([10.0, 8.0, 5.0, 0.0], rel=1e-12)
    # d: the absorbing counterfactual pays G(one agent) - G(nobody) = G.
    assert frame["d"].tolist() == pytest.approx([10.0, 8.0, 5.0, 0.0], rel=1e-12)
    # dl: G(leaf) - G(the leaf "right" reaches from the same node): LL 10 - 8, LR 0, RL 5 - 0, RR 0.
    assert frame["dl"].tolist() == pytest.approx([2.0, 0.0, 5.0, 0.0], abs=1e-12)
    # The caption's three statements.
    assert list(frame["d"].rank()) == list(frame["G"].rank())  # d orders the leaves as G does
    assert frame["G"].idxmax() == frame["d"].idxmax() == "left, left"  # go left twice
    assert frame["dl"].idxmax() == "right, left"  # dl: right, then left
    # Within one step dl is aligned: from each intermediate node it prefers the leaf G prefers.
    assert frame.loc["left, left", "dl"] > frame.loc["left, right", "dl"]
    assert frame.loc["right, left", "dl"] > frame.loc["right, right", "dl"]
    # Through time it is not: Q-learning's first-step values choose "right" under dl, "left" under G and d.
    assert frame.loc["right, left", "first_step_value_dl"] > frame.loc["left, left", "first_step_value_dl"]
    assert frame.loc["left, left", "first_step_value_d"] > frame.loc["right, left", "first_step_value_d"]


def test_figure1_example_rejects_bad_rewards() -> None:
    with pytest.raises(ConfigError, match="leaf_reward"):
        figure1_example((1.0, 2.0, 3.0))
    with pytest.raises(ConfigError, match="leaf_reward"):
        figure1_example((1.0, -2.0, 3.0, 0.0))
