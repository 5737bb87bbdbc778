"""The shipped freeway test bed (``sumo_freeway``): a lane layout real roads have, and a run that SUMO teaches."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from quicr_traffic import scenario as sio
from quicr_traffic.sumo.ring import read_ring
from quicr_traffic.sumo.training import run_sumo

NETWORKS = Path(__file__).resolve().parents[2] / "networks"


def test_the_shipped_freeway_has_limits_that_never_fall_to_the_left():
    for drivers in (50, 500):
        info = read_ring(NETWORKS / f"freeway3_n{drivers}.net.xml")
        assert info.speeds == (12.0, 30.0, 30.0)
        assert all(a <= b for a, b in zip(info.speeds, info.speeds[1:]))  # lane 0 is the rightmost
        assert abs(info.lap - 10.0 * drivers) < 0.5 and info.capacity() >= drivers


def test_sumo_freeway_is_taught_by_sumo_and_judged_after_settling():
    s = sio.builtin("sumo_freeway")
    assert (s.sumo.rewards, s.sumo.settle, s.sumo.imperfection, s.sumo.objective) == (
        "measured", True, 0.0, "throughput")
    assert (s.roads.utility, s.sumo.normaliser) == ("neighbours", "best-measured")
    assert s.problem(50).roads.neighbours.reach == 1  # the coupling reaches the next lane, no further
    # The normaliser's search costs a minute; its own test (test_neighbour_calibration) runs it on a small ring.
    short = replace(s, learning=replace(s.learning, episodes=2, seeds=1),
                    options=replace(s.sumo, normaliser="model-optimum"))
    table, _ = run_sumo(short, "quicr", 50, 0)
    assert len(table) == 2
    assert (table[["k_0", "k_1", "k_2"]].sum(axis=1) == 50).all()
    # Throughput is the measured objective, in veh·km/h; the normaliser is SUMO's measurement of
    # the model optimum placed without lane changes.
    np.testing.assert_allclose(table["throughput"], 3.6 * table["measured_utility"], rtol=2e-3)
    assert (table["measured_optimum"] > 0).all() and (table["collisions"] == 0).all()
