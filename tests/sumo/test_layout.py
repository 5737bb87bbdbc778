"""Unit and property tests of the start placement (pure numpy)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from quicr_traffic.sumo.layout import SLOT, required_length, start_positions


@settings(max_examples=60, deadline=None)
@given(
    lanes=st.lists(st.integers(0, 8), min_size=1, max_size=300),
    seed=st.integers(0, 2**31 - 1),
    region=st.floats(1.0, 3000.0),
)
def test_positions_are_spaced_and_inside_the_region(lanes: list[int], seed: int, region: float) -> None:
    lanes_arr = np.array(lanes)
    pos = start_positions(lanes_arr, np.random.default_rng(seed), region)
    top = required_length(lanes_arr, region)
    assert pos.shape == lanes_arr.shape
    assert np.all(pos >= SLOT - 1e-9) and np.all(pos <= top + 1e-9)
    for lane in np.unique(lanes_arr):
        p = np.sort(pos[lanes_arr == lane])
        assert np.all(np.diff(p) >= SLOT - 1e-9)


def test_positions_are_a_function_of_the_seed() -> None:
    lanes = np.array([0, 0, 1, 2, 2, 2])
    a = start_positions(lanes, np.random.default_rng(5), 500.0)
    b = start_positions(lanes, np.random.default_rng(5), 500.0)
    c = start_positions(lanes, np.random.default_rng(6), 500.0)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_required_length_grows_with_the_fullest_lane() -> None:
    assert required_length(np.array([0, 1, 1]), 1000.0) == 1000.0
    assert required_length(np.zeros(200, dtype=int), 1000.0) == 200 * SLOT
