"""Allocations placed on the SUMO ring and measured: the SUMO side of "model against SUMO".

An allocation (drivers per lane, shape ``(m,)``) is inserted on the ring with no
lane changes, driven for ``horizon`` decision intervals (an episode's length),
and its utility ``sum_j w_j sum_{i on lane j} v_i`` is averaged over the final
interval, exactly as an episode's ``measured_utility``. The DP optimum measured
this way is the ``measured_optimum`` of every episode of a (scenario, drivers).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import ArrayLike

from quicr_traffic.rewards import measured_utility
from quicr_traffic.sumo.ring import SumoRing

#: SUMO seeds per measured allocation (its value is their mean).
MEASURE_SEEDS: Final = 4
#: SUMO seeds per allocation in the search for the best measured allocation.
SEARCH_SEEDS: Final = 12
#: Spawn-key component of the measuring seeds, apart from the learners' and episodes' streams.
_MEASURE_STREAM = 0x0971


def measure_seeds(run_seed: int, count: int = MEASURE_SEEDS) -> list[int]:
    """SUMO seeds for measuring allocations, derived from the run seed alone (not the trial)."""
    sequence = np.random.SeedSequence(entropy=int(run_seed), spawn_key=(_MEASURE_STREAM,))
    return [int(x) for x in sequence.generate_state(count, dtype=np.uint32) >> 1]


def measure_allocation(ring: SumoRing, occupancy: ArrayLike, *, horizon: int, weight: ArrayLike,
                       seeds: list[int], settle: bool = False) -> tuple[float, np.ndarray]:
    """Place ``occupancy`` on the ring, drive ``horizon`` intervals, measure the last one.

    Args:
        ring: an open ring with ``sum(occupancy)`` agents.
        occupancy: drivers per lane, shape ``(m,)``.
        horizon: decision intervals to drive, >= 1.
        weight: ``w_j``, shape ``(m,)``.
        seeds: SUMO seeds; one episode each.
        settle: measure one more interval after the ``horizon`` ones (as an episode with
            ``[sumo] settle = true`` is measured); there is no request to cancel here.

    Returns:
        ``(mean measured utility over seeds, per-seed values)``.
    """
    lanes = np.repeat(np.arange(len(occupancy)), np.asarray(occupancy, dtype=np.int64))
    values = []
    for seed in seeds:
        ring.reset(lanes, episode_seed=seed)
        for t in range(horizon):
            ring.step(lanes, measure=t == horizon - 1 and not settle)
        if settle:
            ring.settle()
        values.append(measured_utility(ring.last_flow, weight))
    per_seed = np.asarray(values)
    return float(per_seed.mean()), per_seed


# The measured optimum depends only on the network, the timing, the allocation and
# the seeds, and measuring it costs a few episodes; a worker process that runs
# several runs of one (scenario, drivers) measures it once. The key holds every
# input, so a hit returns exactly what a new measurement would.
_OPTIMUM_CACHE: dict[tuple, float] = {}


def measured_optimum(ring: SumoRing, occupancy: ArrayLike, *, horizon: int, weight: ArrayLike,
                     seeds: list[int], settle: bool = False) -> float:
    """:func:`measure_allocation` of the DP optimum, cached per process on all its inputs."""
    c = ring.config
    key = (ring.ring.digest, c.decision_interval, c.lane_change_duration, c.step_length, c.overtake_right,
           c.imperfection, tuple(int(x) for x in occupancy), int(horizon), tuple(float(w) for w in weight),
           tuple(seeds), settle)
    if key not in _OPTIMUM_CACHE:
        _OPTIMUM_CACHE[key] = measure_allocation(ring, occupancy, horizon=horizon, weight=weight, seeds=seeds,
                                                 settle=settle)[0]
    return _OPTIMUM_CACHE[key]


@dataclass(frozen=True)
class BestMeasured:
    """The best allocation a steepest ascent on SUMO's measured objective found.

    Attributes:
        occupancy: drivers per lane, int64 ``(m,)``.
        value: its mean measured utility over the search's seeds.
        start_value: the start's (the model optimum's) mean measured utility on the same seeds;
            ``value - start_value`` is the model optimum's measured regret.
        steps: moves made.
        measured: allocations measured.
    """

    occupancy: np.ndarray
    value: float
    start_value: float
    steps: int
    measured: int


_BEST_CACHE: dict[tuple, BestMeasured] = {}


def best_measured_allocation(ring: SumoRing, start: ArrayLike, *, horizon: int, weight: ArrayLike,
                             seeds: list[int], settle: bool = False, max_steps: int = 100) -> BestMeasured:
    """Steepest ascent on the measured objective over one-driver moves, from ``start``.

    Every allocation is measured with :func:`measure_allocation` on the same ``seeds`` (common
    random numbers, so that two allocations differ by their traffic, not their seeds). Each step
    measures every allocation one move away and takes the best, until none is better. Cached per
    process on all inputs, as :func:`measured_optimum`.
    """
    c = ring.config
    key = (ring.ring.digest, c.decision_interval, c.lane_change_duration, c.step_length, c.overtake_right,
           c.imperfection, tuple(int(x) for x in start), int(horizon), tuple(float(w) for w in weight),
           tuple(seeds), settle, int(max_steps))
    if key in _BEST_CACHE:
        return _BEST_CACHE[key]
    values: dict[tuple[int, ...], float] = {}

    def value(alloc: tuple[int, ...]) -> float:
        if alloc not in values:
            values[alloc] = measure_allocation(ring, alloc, horizon=horizon, weight=weight, seeds=seeds,
                                               settle=settle)[0]
        return values[alloc]

    current = tuple(int(x) for x in start)
    m = len(current)
    steps = 0
    for steps in range(max_steps + 1):
        moves = [tuple(x - (i == j) + (i == p) for i, x in enumerate(current))
                 for j in range(m) for p in range(m) if j != p and current[j] > 0]
        best = max(moves, key=lambda a: (value(a), a))
        if value(best) <= value(current) or steps == max_steps:
            break
        current = best
    found = BestMeasured(np.array(current, dtype=np.int64), value(current), value(tuple(int(x) for x in start)),
                         steps, len(values))
    _BEST_CACHE[key] = found
    return found

