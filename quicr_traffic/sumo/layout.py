"""Where vehicles are placed at the start of an episode (pure numpy, no SUMO)."""

from __future__ import annotations

import numpy as np

#: Minimum distance between the fronts of two vehicles placed on one lane, metres.
#: SUMO's default car is 5 m long and keeps a 2.5 m minimum gap; 10 m leaves room.
SLOT = 10.0


def start_positions(
    lanes: np.ndarray, rng: np.random.Generator, region: float, *, slot: float = SLOT
) -> np.ndarray:
    """Draw a start position on its lane for every vehicle.

    On each lane the ``k`` vehicles get uniformly random positions in
    ``[0, max(region, k * slot))`` with fronts at least ``slot`` apart (the
    gaps-then-shift construction: sort ``k`` uniforms on the free length, add
    ``i * slot`` to the i-th). Positions are SUMO ``departPos`` values, i.e. the
    vehicle's front, measured from the start of the edge.

    Args:
        lanes: Lane index of each vehicle, shape ``(n,)``, ints >= 0.
        rng: Source of randomness; the result is a pure function of its state.
        region: Metres from the edge start over which to spread vehicles, > 0.
        slot: Minimum front-to-front distance on a lane, metres, > 0.

    Returns:
        Positions in metres, shape ``(n,)``, float64, in ``[slot, required_length]``,
        at least ``slot`` apart on each lane.
    """
    lanes = np.asarray(lanes, dtype=np.int64)
    pos = np.empty(lanes.shape[0], dtype=np.float64)
    if lanes.size == 0:
        return pos
    # The vehicle front must be at least one car length in, so start at ``slot``.
    for lane in range(int(lanes.max()) + 1):
        idx = np.flatnonzero(lanes == lane)
        k = idx.size
        if k == 0:
            continue
        free = max(region, k * slot) - k * slot
        offsets = np.sort(rng.uniform(0.0, free, size=k)) if free > 0 else np.zeros(k)
        slots = offsets + slot * (np.arange(k) + 1.0)
        # Random assignment of the vehicles on this lane to the drawn slots.
        pos[idx[rng.permutation(k)]] = slots
    return pos


def required_length(lanes: np.ndarray, region: float, *, slot: float = SLOT) -> float:
    """Metres of edge that :func:`start_positions` uses for ``lanes``.

    Args:
        lanes: Lane index of each vehicle, shape ``(n,)``.
        region: The requested start region, metres.
        slot: Minimum front-to-front distance, metres.

    Returns:
        ``max(region, k_max * slot)`` where ``k_max`` is the fullest lane's count;
        every position is at most this.
    """
    counts = np.bincount(np.asarray(lanes, dtype=np.int64)) if len(lanes) else np.zeros(1, np.int64)
    return max(region, float(counts.max()) * slot)
