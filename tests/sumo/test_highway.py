"""Integration tests of SumoHighway against real SUMO (libsumo; one test uses TraCI).

libsumo allows one simulation per process: each test opens its highway in a
``with`` block and closes it before the next test.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from quicr_traffic.errors import SimulatorError
from quicr_traffic.sumo import SumoConfig, SumoHighway, lane_requests


def test_stay_right_left_are_realized_on_highway3(highway3: Path) -> None:
    cfg = SumoConfig(network=highway3)
    with SumoHighway(cfg, roads=3, drivers=3, seed=1) as hw:
        lanes = hw.reset(np.array([0, 1, 2]), episode_seed=11, start_positions=np.array([100.0, 400.0, 700.0]))
        np.testing.assert_array_equal(lanes, [0, 1, 2])
        assert lanes.dtype == np.int64

        # lane 0 stays (right edge), lane 1 -> 2 (left), lane 2 -> 1 (right)
        r = hw.step(np.array([0, 2, 1]))
        np.testing.assert_array_equal(r.lanes, [0, 2, 1])
        assert (r.requested, r.completed, r.missing) == (2, 2, 0)
        np.testing.assert_array_equal(r.occupancy, [1, 1, 1])

        # lane 0 -> 1 (left), lane 2 stays (left edge), lane 1 -> 0 (right)
        r = hw.step(np.array([1, 2, 0]))
        np.testing.assert_array_equal(r.lanes, [1, 2, 0])
        assert (r.requested, r.completed) == (2, 2)

        # everyone stays: nothing requested, nothing moves
        r = hw.step(np.array([1, 2, 0]))
        np.testing.assert_array_equal(r.lanes, [1, 2, 0])
        assert (r.requested, r.completed) == (0, 0)
        assert r.lanes.dtype == np.int64 and r.occupancy.dtype == np.int64


def test_every_lane_shifts_right_then_left_on_highway9(highway9: Path) -> None:
    start = np.arange(9)
    with SumoHighway(SumoConfig(network=highway9), roads=9, drivers=9, seed=2) as hw:
        # Vehicles far apart along the edge, one per lane.
        lanes = hw.reset(start, episode_seed=3, start_positions=100.0 + 150.0 * start)
        np.testing.assert_array_equal(lanes, start)
        r = hw.step(np.maximum(lanes - 1, 0))
        np.testing.assert_array_equal(r.lanes, [0, 0, 1, 2, 3, 4, 5, 6, 7])
        assert (r.requested, r.completed) == (8, 8)
        np.testing.assert_array_equal(r.occupancy, [2, 1, 1, 1, 1, 1, 1, 1, 0])
        r = hw.step(np.minimum(r.lanes + 1, 8))
        np.testing.assert_array_equal(r.lanes, [1, 1, 2, 3, 4, 5, 6, 7, 8])
        assert (r.requested, r.completed) == (9, 9)


def _column_scenario(hw: SumoHighway, *, with_column: bool) -> tuple[int, int, int]:
    """Agent 0 on the fast lane 2 asks for lane 1; optionally lane 1 holds a dense column.

    Returns:
        (requested, completed, lane of agent 0) after one decision step.
    """
    n = hw.drivers
    lanes = np.array([2] + [1] * (n - 1))
    # 80 vehicles 8 m apart (5 m cars, 2.5 m min gap) from 40 m to 672 m on lane 1;
    # without the column they are parked on lane 0 instead.
    if not with_column:
        lanes[1:] = 0
    pos = np.concatenate([[200.0], 40.0 + 8.0 * np.arange(n - 1)])
    hw.reset(lanes, episode_seed=3, start_positions=pos)
    target = lanes.copy()
    target[0] = 1
    r = hw.step(target)
    return r.requested, r.completed, int(r.lanes[0])


def test_a_blocked_change_is_requested_but_not_completed(highway3: Path) -> None:
    cfg = SumoConfig(network=highway3, decision_interval=5.0, lane_change_duration=3.0)
    with SumoHighway(cfg, roads=3, drivers=81, seed=1) as hw:
        assert _column_scenario(hw, with_column=True) == (1, 0, 2)
        # Control: the same request with lane 1 empty succeeds.
        assert _column_scenario(hw, with_column=False) == (1, 1, 1)


def test_occupancy_matches_sumo_lane_counts(highway9: Path) -> None:
    drivers = 120
    rng = np.random.default_rng(7)
    with SumoHighway(SumoConfig(network=highway9), roads=9, drivers=drivers, seed=3) as hw:
        lanes = hw.reset(rng.integers(0, 9, drivers), episode_seed=5)
        sumo = hw.sumo
        for _ in range(4):
            target = np.clip(lanes + rng.integers(-1, 2, drivers), 0, 8)
            r = hw.step(target)
            lanes = r.lanes
            reported = [sumo.lane.getLastStepVehicleNumber(lane) for lane in hw.lane_ids]
            np.testing.assert_array_equal(r.occupancy, reported)
            assert r.occupancy.sum() == drivers and r.occupancy.shape == (9,)
            # Spot check a few lanes against SUMO's per-vehicle getter too.
            for i in (0, 50, 119):
                assert sumo.vehicle.getLaneIndex(hw.agent_ids[i]) == lanes[i]
            assert 0 <= r.completed <= r.requested


def _rollout(network: Path, *, use_traci: bool = False) -> list[object]:
    drivers = 40
    cfg = SumoConfig(network=network, background_vehicles=15)
    out: list[object] = []
    with SumoHighway(cfg, roads=9, drivers=drivers, seed=21, use_traci=use_traci) as hw:
        for episode in range(2):
            rng = np.random.default_rng(100 + episode)
            lanes = hw.reset(rng.integers(0, 9, drivers), episode_seed=1000 + episode)
            out.append(lanes)
            for _ in range(5):
                r = hw.step(np.clip(lanes + rng.integers(-1, 2, drivers), 0, 8))
                lanes = r.lanes
                out += [r.lanes, r.occupancy, r.requested, r.completed]
            out.append(hw.episode_measures())
    return out


def _assert_same(a: list[object], b: list[object]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b):
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y)
        else:
            assert x == y


def test_same_seed_same_targets_same_results(highway9: Path) -> None:
    first = _rollout(highway9)
    second = _rollout(highway9)
    _assert_same(first, second)
    measures = first[-1]
    assert isinstance(measures, dict) and measures["mean_speed"] > 0 and measures["elapsed"] == 50.0


def test_traci_backend_matches_libsumo(highway9: Path) -> None:
    _assert_same(_rollout(highway9), _rollout(highway9, use_traci=True))


def test_second_libsumo_highway_is_refused_while_one_is_open(highway3: Path) -> None:
    cfg = SumoConfig(network=highway3)
    with SumoHighway(cfg, roads=3, drivers=3, seed=1) as first:
        first.reset(np.array([0, 1, 2]), episode_seed=1)
        first.step(np.array([0, 1, 2]))
        with pytest.raises(SimulatorError, match="already open"):
            SumoHighway(cfg, roads=3, drivers=3, seed=1)
        # The refused attempt did not wipe the running simulation.
        assert first.sumo.simulation.getTime() == 11.0
        assert first.sumo.vehicle.getIDCount() == 3
        first.step(np.array([0, 1, 2]))
    assert first.closed
    first.close()  # idempotent
    with SumoHighway(cfg, roads=3, drivers=3, seed=1) as again:
        np.testing.assert_array_equal(again.reset(np.array([2, 1, 0]), episode_seed=1), [2, 1, 0])


def test_reset_reuses_the_running_simulation(highway9: Path) -> None:
    drivers = 200
    rng = np.random.default_rng(0)
    with SumoHighway(SumoConfig(network=highway9), roads=9, drivers=drivers, seed=4) as hw:
        sumo = hw.sumo
        durations = []
        for episode in range(4):
            t = time.perf_counter()
            lanes = hw.reset(rng.integers(0, 9, drivers), episode_seed=episode)
            durations.append(time.perf_counter() - t)
            # Time restarts at 0 (plus the one insertion step); only this episode's vehicles.
            assert sumo.simulation.getTime() == 1.0
            assert sumo.vehicle.getIDCount() == drivers
            assert hw.episode_measures()["elapsed"] == 0.0
            for _ in range(3):
                lanes = hw.step(np.clip(lanes + rng.integers(-1, 2, drivers), 0, 8)).lanes
            assert sumo.simulation.getTime() == 31.0
        assert hw.sumo is sumo
        # A fresh process start would cost far more; load + insertion is a few ms.
        assert float(np.median(durations)) < 0.25, durations


def test_vehicle_leaving_keeps_its_last_lane_and_is_counted(highway3: Path) -> None:
    cfg = SumoConfig(network=highway3, decision_interval=5.0)
    with SumoHighway(cfg, roads=3, drivers=2, seed=1) as hw:
        # Agent 0 starts 40 m before the end of the 3000 m edge on the 30 m/s lane.
        hw.reset(np.array([2, 0]), episode_seed=1, start_positions=np.array([2960.0, 100.0]))
        r = hw.step(np.array([2, 0]))
        np.testing.assert_array_equal(r.lanes, [2, 0])
        assert r.missing == 1
        np.testing.assert_array_equal(r.occupancy, [1, 0, 1])
        # A request for a vanished agent is not sent and not counted.
        r = hw.step(np.array([1, 1]))
        np.testing.assert_array_equal(r.lanes, [2, 1])
        assert (r.requested, r.completed, r.missing) == (1, 1, 1)
        m = hw.episode_measures()
        assert m["arrived"] == 1 and m["missing"] == 1
        assert m["collisions"] == 0 and m["teleports"] == 0


def test_sumo_failure_becomes_simulator_error_and_closes(highway3: Path) -> None:
    cfg = SumoConfig(network=highway3)
    hw = SumoHighway(cfg, roads=3, drivers=3, seed=1)
    try:
        hw.reset(np.array([0, 1, 2]), episode_seed=1)
        hw.sumo.close()  # pull the simulation away behind the backend's back
        with pytest.raises(SimulatorError, match="failed during step"):
            hw.step(np.array([0, 1, 2]))
        assert hw.closed
        with pytest.raises(SimulatorError, match="closed"):
            hw.reset(np.array([0, 1, 2]), episode_seed=1)
    finally:
        hw.close()
    # The guard was released: a new highway opens.
    with SumoHighway(cfg, roads=3, drivers=3, seed=1) as hw2:
        hw2.reset(np.array([0, 1, 2]), episode_seed=1)


def test_step_before_reset_is_an_error(highway3: Path) -> None:
    with SumoHighway(SumoConfig(network=highway3), roads=3, drivers=3, seed=1) as hw:
        with pytest.raises(SimulatorError, match="reset"):
            hw.step(np.array([0, 1, 2]))


def test_background_vehicles_are_not_counted_as_agents(highway9: Path) -> None:
    drivers, background = 30, 40
    cfg = SumoConfig(network=highway9, background_vehicles=background)
    rng = np.random.default_rng(9)
    with SumoHighway(cfg, roads=9, drivers=drivers, seed=5) as hw:
        lanes = hw.reset(rng.integers(0, 9, drivers), episode_seed=8)
        assert hw.sumo.vehicle.getIDCount() == drivers + background
        for _ in range(3):
            r = hw.step(np.clip(lanes + rng.integers(-1, 2, drivers), 0, 8))
            lanes = r.lanes
            on_lane = np.array([hw.sumo.lane.getLastStepVehicleNumber(lane) for lane in hw.lane_ids])
            assert r.occupancy.sum() == drivers
            assert np.all(r.occupancy <= on_lane) and on_lane.sum() == drivers + background
            # Background vehicles keep SUMO's own lane-change mode; agents have 512.
            assert hw.sumo.vehicle.getLaneChangeMode("bg0") != 512
            assert hw.sumo.vehicle.getLaneChangeMode("agent0") == 512


def test_sumo_binaries_are_found() -> None:
    from quicr_traffic.sumo._deps import sumo_binary

    for name in ("sumo", "sumo-gui"):
        assert Path(sumo_binary(name)).is_file()


# ---------------------------------------------------------------------------- lane requests


def test_lane_requests_by_hand() -> None:
    before = np.array([0, 1, 2, 1, 1, 2])
    target = np.array([1, 1, 2, 0, 1, 1])
    present = np.array([True, True, True, True, False, False])
    pending = np.array([True, True, False, True, True, True])
    change, cancel = lane_requests(before, target, present, pending)
    # Agents 0 and 3 change; agent 1 stays with an active request; agent 2 stays with none;
    # agents 4 and 5 are gone.
    np.testing.assert_array_equal(change, [0, 3])
    np.testing.assert_array_equal(cancel, [1])


@given(
    st.lists(st.tuples(st.integers(0, 4), st.integers(0, 4), st.booleans(), st.booleans()), min_size=1, max_size=40)
)
def test_lane_requests_never_leave_a_staying_driver_with_an_active_request(rows) -> None:
    before, target, present, pending = (np.array(column) for column in zip(*rows))
    change, cancel = lane_requests(before, target, present, pending)
    assert set(change.tolist()).isdisjoint(cancel.tolist())
    stays = np.flatnonzero((before == target) & present & pending)
    np.testing.assert_array_equal(cancel, stays)
    np.testing.assert_array_equal(change, np.flatnonzero((before != target) & present))


def test_a_refused_change_is_not_executed_after_the_driver_chose_to_stay(highway3: Path) -> None:
    # A request lasts 40 s, four decisions of 10 s. Agent 0 on lane 2 asks for lane 1,
    # where a dense column drives beside it: refused. At the next decision the column
    # moves to lane 0 and agent 0 stays. Before the fix the old request then put it on lane 1.
    cfg = SumoConfig(network=highway3, decision_interval=10.0, lane_change_duration=40.0)
    n = 81
    start = np.array([2] + [1] * (n - 1))
    pos = np.concatenate([[200.0], 40.0 + 8.0 * np.arange(n - 1)])
    with SumoHighway(cfg, roads=3, drivers=n, seed=1) as hw:
        for again, expected in ((False, 2), (True, 1)):
            hw.reset(start, episode_seed=3, start_positions=pos)
            target = start.copy()
            target[0] = 1
            r = hw.step(target)
            assert (r.requested, r.completed, int(r.lanes[0])) == (1, 0, 2)
            column_leaves = np.zeros(n, dtype=np.int64)
            column_leaves[0] = 1 if again else 2
            r = hw.step(column_leaves)
            # Staying means staying; asking again (the control) does move it.
            assert int(r.lanes[0]) == expected
            assert np.count_nonzero(r.lanes[1:] == 0) > 60


# ---------------------------------------------------------------------------- routes and rings


def test_a_multi_edge_route_keeps_every_vehicle_on_its_road(nets, tmp_path: Path) -> None:
    net = nets.straight(tmp_path, lengths=(400.0, 300.0, 2500.0))
    cfg = SumoConfig(network=net, route=("e0", "e1", "e2"), start_region=900.0)
    drivers = 40
    rng = np.random.default_rng(4)
    with SumoHighway(cfg, roads=3, drivers=drivers, seed=2) as hw:
        lanes = hw.reset(rng.integers(0, 3, drivers), episode_seed=5)
        starts = hw.positions()
        # Vehicles start on all three edges (the region reaches into e2).
        edges = {hw.sumo.vehicle.getRoadID(v) for v in hw.agent_ids}
        assert edges == {"e0", "e1", "e2"}
        for _ in range(6):
            r = hw.step(np.clip(lanes + rng.integers(-1, 2, drivers), 0, 2))
            lanes = r.lanes
            assert r.missing == 0 and r.occupancy.sum() == drivers
            for i in (0, 17, 39):
                assert hw.sumo.vehicle.getLaneIndex(hw.agent_ids[i]) == lanes[i]
        moved = hw.positions() - starts
        # 60 s at 12 to 30 m/s: everyone drove on, across the junctions.
        assert np.all(moved > 300.0) and np.all(moved < 60 * 30 * 1.3)
        assert hw.episode_measures()["arrived"] == 0


def test_a_ring_is_driven_in_a_loop_and_nobody_leaves(nets, tmp_path: Path) -> None:
    net = nets.ring(tmp_path, length=600.0)
    cfg = SumoConfig(network=net, route=("ab", "ba"), start_region=600.0)
    drivers = 45
    rng = np.random.default_rng(8)
    with SumoHighway(cfg, roads=3, drivers=drivers, seed=3) as hw:
        assert hw.route.closed
        lanes = hw.reset(np.repeat([0, 1, 2], 15), episode_seed=9)
        for _ in range(12):
            r = hw.step(np.clip(lanes + rng.integers(-1, 2, drivers), 0, 2))
            lanes = r.lanes
            assert r.missing == 0 and r.occupancy.sum() == drivers
        pos = hw.positions()
        assert np.all((pos >= 0) & (pos < hw.route.length))
        m = hw.episode_measures()
        # 120 s on a 568 m loop: the fast vehicles went round several times.
        assert m["mean_speed"] * 120 > hw.route.length
        assert m["arrived"] == 0 and m["missing"] == 0 and m["teleports"] == 0


def test_same_seed_same_rollout_on_a_multi_edge_route_and_a_ring(nets, tmp_path: Path) -> None:
    routes = (
        (nets.straight(tmp_path / "s", lengths=(400.0, 300.0, 2500.0)), ("e0", "e1", "e2")),
        (nets.ring(tmp_path / "r", length=600.0), ("ab", "ba")),
    )

    def rollout(network: Path, route: tuple[str, ...]) -> list[object]:
        cfg = SumoConfig(network=network, route=route, start_region=600.0, background_vehicles=6,
                         lane_change_duration=25.0)
        out: list[object] = []
        rng = np.random.default_rng(3)
        with SumoHighway(cfg, roads=3, drivers=24, seed=7) as hw:
            for episode in range(2):
                lanes = hw.reset(rng.integers(0, 3, 24), episode_seed=50 + episode)
                for _ in range(4):
                    r = hw.step(np.clip(lanes + rng.integers(-1, 2, 24), 0, 2))
                    lanes = r.lanes
                    out += [r.lanes, r.requested, r.completed, hw.positions()]
                out.append(hw.episode_measures())
        return out

    for network, route in routes:
        _assert_same(rollout(network, route), rollout(network, route))
