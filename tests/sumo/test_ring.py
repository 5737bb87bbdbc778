"""The congestible SUMO ring: geometry, lane semantics across the junctions, measured flow (real libsumo)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from quicr_traffic.errors import ConfigError
from quicr_traffic.rewards import measured_utility
from quicr_traffic.sumo import SumoConfig
from quicr_traffic.sumo.measure import measure_allocation
from quicr_traffic.sumo.network import is_ring
from quicr_traffic.sumo.ring import EDGE_MARGIN, SumoRing, read_ring, ring_positions

NETWORKS = Path(__file__).resolve().parents[2] / "networks"
RING50 = NETWORKS / "ring9_n50.net.xml"


def ring_config(**kw) -> SumoConfig:
    return SumoConfig(network=RING50, route=("ab", "ba"), **kw)


@pytest.mark.parametrize("drivers", [40, 50, 100, 200, 300, 400, 500])
def test_shipped_rings_have_ten_metres_per_driver_and_keep_lane_indices(drivers: int) -> None:
    info = read_ring(NETWORKS / f"ring9_n{drivers}.net.xml")  # raises if a junction changed a lane index
    assert info.lap == pytest.approx(10.0 * drivers, abs=0.2)
    assert info.speeds == (12, 20, 30, 12, 20, 30, 12, 20, 30)
    # The most crowded lane a learner can produce (every driver on it) fits.
    assert info.capacity() >= drivers
    # Both edges and the two junctions carry lane i as lane i.
    assert sorted(info.lane_index.values()) == sorted(list(range(9)) * 4)
    assert is_ring(NETWORKS / f"ring9_n{drivers}.net.xml")
    assert not is_ring(NETWORKS / "highway9.net.xml")


def test_ring_positions_keep_the_minimum_spacing_per_lane() -> None:
    lanes = np.array([0] * 60 + [1] * 3)
    pos = ring_positions(lanes, np.random.default_rng(1), usable=485.0)
    for lane in (0, 1):
        p = np.sort(pos[lanes == lane])
        gaps = np.diff(np.append(p, p[0] + 485.0))
        assert gaps.min() >= 7.6 - 1e-9
    assert pos.min() >= 0 and pos.max() < 485.0


def test_the_ring_refuses_a_highway_background_traffic_and_too_many_drivers() -> None:
    with pytest.raises(ConfigError, match="not a ring"):
        SumoRing(SumoConfig(network=NETWORKS / "highway9.net.xml"), roads=9, drivers=5, seed=1)
    with pytest.raises(ConfigError, match="background_vehicles"):
        SumoRing(ring_config(background_vehicles=2), roads=9, drivers=5, seed=1)
    with pytest.raises(ConfigError, match="do not fit on one lane"):
        SumoRing(ring_config(), roads=9, drivers=500, seed=1)


def test_a_vehicle_crossing_the_junction_keeps_its_lane_index() -> None:
    # One agent 3 m before the end of edge ab on lane 4, one far away: after one
    # 10 s interval it has crossed junction b onto edge ba, still on lane 4.
    with SumoRing(ring_config(), roads=9, drivers=2, seed=1) as ring:
        first = ring.ring.edge_lengths[0] - EDGE_MARGIN
        ring.reset(np.array([4, 0]), episode_seed=2, start_positions=np.array([first - 3.0, 100.0]))
        api = ring.sumo
        assert api.vehicle.getRoadID("agent0") == "ab"
        crossed = False
        for _ in range(3):
            result = ring.step(np.array([4, 0]))
            assert result.lanes[0] == 4 and result.missing == 0
            crossed |= api.vehicle.getRoadID("agent0") == "ba"
            assert api.vehicle.getLaneIndex("agent0") == 4
        assert crossed


def test_a_refused_change_leaves_the_driver_on_its_old_lane() -> None:
    # Lane 3 is jammed (62 standing vehicles on 485 m: gaps under 3 m, less than a car
    # plus two minimum gaps), so the request of the agent on lane 4 is refused.
    lanes = np.array([3] * 62 + [4])
    with SumoRing(ring_config(lane_change_duration=5.0), roads=9, drivers=63, seed=1) as ring:
        ring.reset(lanes, episode_seed=4)
        target = lanes.copy()
        target[-1] = 3
        result = ring.step(target)
        assert (result.requested, result.completed) == (1, 0)
        assert result.lanes[-1] == 4
        assert ring.sumo.vehicle.getLaneIndex("agent62") == 4
        np.testing.assert_array_equal(result.occupancy, np.bincount(lanes, minlength=9))


def test_measured_utility_is_the_weighted_sum_of_sumos_vehicle_speeds() -> None:
    # With a 1 s interval of one 1 s step, the lane flow is one snapshot: it must equal
    # the per-vehicle speeds SUMO reports, summed per lane and weighted.
    weight = np.array([1, 5, 10, 1, 5, 10, 1, 5, 10], dtype=float)
    lanes = np.array([0, 0, 2, 2, 2, 5, 8, 8, 8, 8, 1, 7])
    with SumoRing(ring_config(decision_interval=1.0, lane_change_duration=1.0), roads=9, drivers=12, seed=1) as ring:
        ring.reset(lanes, episode_seed=9)
        for _ in range(15):  # let speeds differ from the standing start
            ring.step(lanes)
        ring.step(lanes, measure=True)
        api = ring.sumo
        speeds = np.array([api.vehicle.getSpeed(v) for v in ring.agent_ids])
        on = np.array([api.vehicle.getLaneIndex(v) for v in ring.agent_ids])
    expected = float(np.sum(weight[on] * speeds))
    assert speeds.min() > 0
    assert measured_utility(ring.last_flow, weight) == pytest.approx(expected, rel=1e-12)
    np.testing.assert_allclose(ring.last_flow, np.bincount(on, weights=speeds, minlength=9), rtol=1e-12)


def test_ring_episodes_are_deterministic_for_a_seed() -> None:
    weight = np.ones(9)
    occ = np.array([10, 0, 20, 0, 5, 5, 0, 0, 10])
    with SumoRing(ring_config(), roads=9, drivers=50, seed=1) as ring:
        a, per_a = measure_allocation(ring, occ, horizon=3, weight=weight, seeds=[5, 6])
        b, per_b = measure_allocation(ring, occ, horizon=3, weight=weight, seeds=[5, 6])
        _, per_c = measure_allocation(ring, occ, horizon=3, weight=weight, seeds=[7])
    assert a == b and per_a.tolist() == per_b.tolist()
    assert per_c[0] != per_a[0]


def test_lanes_read_per_vehicle_match_sumos_lane_membership_across_junctions() -> None:
    # The ring reads each vehicle's lane index; SUMO's own lists of the vehicles on every
    # lane of the ring (both edges and the junction lanes) must give the same roads.
    rng = np.random.default_rng(3)
    with SumoRing(ring_config(lane_change_duration=5.0), roads=9, drivers=50, seed=1) as ring:
        lanes = ring.reset(rng.integers(0, 9, 50), episode_seed=11)
        api = ring.sumo
        for _ in range(12):
            lanes = ring.step(np.clip(lanes + rng.integers(-1, 2, 50), 0, 8)).lanes
            expected = np.full(50, -1)
            for lane_id, j in ring.ring.lane_index.items():
                for v in api.lane.getLastStepVehicleIDs(lane_id):
                    expected[ring.agent_ids.index(v)] = j
            np.testing.assert_array_equal(lanes, expected)
        # Nothing is subscribed per lane: SUMO would refresh it after every simulation step.
        assert api.lane.getAllSubscriptionResults() == {}
