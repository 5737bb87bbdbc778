"""Exact maximum of the system utility, used to normalise performance to 1.0.

``max sum_j f_j(k_j)`` over integer allocations with ``sum_j k_j = n``. Greedy
allocation is wrong because ``f_j`` is convex beyond ``k = 2 c_j``, so this is a
dynamic programme over roads, ``O(m n^2)`` time. Its memory is ``O(m n)``: the
``(n+1) x (n+1)`` candidate table of one road is never held at once, but built a
block of rows at a time (at 20,000 drivers the whole table would take 3.2 GB per copy).

When the horizon is shorter than the line (``T < m - 1``) a driver can only
reach roads within ``T`` of where it started. An order-preserving assignment
(drivers sorted by start, roads in order) is then without loss of generality —
swapping two crossed drivers keeps both within reach, because every driver's
reach has the same width — so each road takes a contiguous block of the sorted
drivers and the same DP applies, with a feasibility mask per block.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quicr_traffic.errors import ConfigError
from quicr_traffic.rewards import reward_tables, table_utility, validate_roads


@dataclass(frozen=True)
class Optimum:
    """An optimal allocation.

    Attributes:
        value: the maximal ``G``.
        occupancy: an allocation attaining it, shape ``(m,)``, sums to ``n``.
    """

    value: float
    occupancy: NDArray[np.int64]


class EpisodeOptimum:
    """``G*`` of each episode of a road problem, as performance's denominator.

    When every road is reachable within the horizon the optimum is one number,
    computed once; otherwise it depends on where the drivers started.

    Args:
        problem: a :class:`quicr_traffic.road.RoadProblem`.
    """

    def __init__(self, problem):
        if problem.roads.neighbours is not None and not problem.all_reachable:
            raise ConfigError('utility = "neighbours": the optimum of drivers who cannot reach every lane is not '
                              f"implemented; use a horizon >= {problem.m - 1}")
        self.problem = problem
        self.capacity, self.weight = problem.roads.arrays()
        self.speed = None if problem.roads.speed is None else np.asarray(problem.roads.speed)
        self.allocation = _unconstrained_optimum(problem) if problem.all_reachable else None
        self.constant = None if self.allocation is None else self.allocation.value

    def __call__(self, start_road: ArrayLike) -> float:
        """``G*`` for drivers starting on ``start_road``, shape ``(n,)``."""
        if self.constant is not None:
            return self.constant
        return optimal_allocation_reachable(
            start_road, self.problem.horizon, self.capacity, self.weight, speed=self.speed
        ).value


@functools.lru_cache(maxsize=64)
def _unconstrained_optimum_of(roads, drivers: int) -> Optimum:
    capacity, weight = roads.arrays()
    if roads.neighbours is not None:
        from quicr_traffic.neighbours import neighbour_optimum

        best = neighbour_optimum(roads.neighbours, drivers, weight)
        return Optimum(best.value, best.occupancy)
    return optimal_allocation(drivers, capacity, weight, speed=None if roads.speed is None else np.asarray(roads.speed))


def _unconstrained_optimum(problem) -> Optimum:
    """:func:`optimal_allocation` of a problem, computed once per process, road set and driver count.

    The DP is ``O(m n^2)`` (0.1 s at 500 drivers, as long as ten million agent-steps
    of the kernel), and every task of a study on the same roads needs the same number.
    A road set is a frozen dataclass of tuples, so it is its own cache key.
    """
    return _unconstrained_optimum_of(problem.roads, int(problem.drivers))


def optimal_allocation(drivers: int, capacity: ArrayLike, weight: ArrayLike, *, speed: ArrayLike | None = None) -> Optimum:
    """Exact optimum when every driver may use every road.

    Args:
        drivers: ``n >= 1``.
        capacity: ``c_j``, shape ``(m,)``.
        weight: ``w_j``, shape ``(m,)``.
        speed: a calibrated speed table (see :func:`quicr_traffic.rewards.reward_tables`).
    """
    if isinstance(drivers, bool) or not isinstance(drivers, (int, np.integer)) or drivers < 1:
        raise ConfigError(f"drivers must be an integer >= 1, got {drivers!r}")
    return _block_dp(drivers, capacity, weight, block_ok=None, speed=speed)


def optimal_allocation_reachable(
    start_road: ArrayLike, horizon: int, capacity: ArrayLike, weight: ArrayLike, *, speed: ArrayLike | None = None
) -> Optimum:
    """Exact optimum when each driver can end at most ``horizon`` roads from its start.

    Args:
        start_road: start road of each driver, shape ``(n,)``.
        horizon: decision steps ``T >= 1``; one road per step at most.
        capacity: ``c_j``, shape ``(m,)``.
        weight: ``w_j``, shape ``(m,)``.
        speed: a calibrated speed table (see :func:`quicr_traffic.rewards.reward_tables`).
    """
    cap, wts = validate_roads(capacity, weight)
    m = cap.size
    starts = np.sort(np.asarray(start_road, dtype=np.int64).ravel())
    if starts.size < 1:
        raise ConfigError("start_road must hold at least one driver")
    if starts.min() < 0 or starts.max() >= m:
        raise ConfigError(f"start_road indices must lie in [0, {m})")
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ConfigError(f"horizon must be an integer >= 1, got {horizon!r}")
    if horizon >= m - 1:
        return _block_dp(starts.size, cap, wts, block_ok=None, speed=speed)

    unconstrained = _block_dp(starts.size, cap, wts, block_ok=None, speed=speed)
    if allocation_reachable(unconstrained.occupancy, starts, horizon):
        return unconstrained

    def block_ok(road: int) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        # Drivers p..q-1 (sorted by start) may all end on `road` when first_ok[p] and last_ok[q]
        # (or the block is empty, p == q).
        first_ok = np.append(starts >= road - horizon, True)  # index p: driver p is the block's first
        last_ok = np.insert(starts <= road + horizon, 0, True)  # index q: driver q-1 is the block's last
        return first_ok, last_ok

    return _block_dp(starts.size, cap, wts, block_ok=block_ok, speed=speed)


def allocation_reachable(occupancy: ArrayLike, start_road: ArrayLike, horizon: int) -> bool:
    """Whether drivers starting at ``start_road`` can realise ``occupancy`` within ``horizon`` moves."""
    starts = np.sort(np.asarray(start_road, dtype=np.int64).ravel())
    target = np.repeat(np.arange(len(occupancy)), np.asarray(occupancy, dtype=np.int64))
    if target.size != starts.size:
        return False
    return bool(np.all(np.abs(target - starts) <= horizon))


#: Candidate-table cells the DP builds at once (8 MB per float64 temporary).
_BLOCK_CELLS = 1 << 20


def _block_dp(drivers, capacity, weight, block_ok, speed=None) -> Optimum:
    cap, wts = validate_roads(capacity, weight)
    m = cap.size
    n = int(drivers)
    # The reward layer's own table of f_j(0..n): the learners read the same one.
    utility = reward_tables(n, cap, wts, speed=speed)[0]
    counts = np.arange(n + 1)
    rows = max(1, _BLOCK_CELLS // (n + 1))
    best = np.where(counts == 0, 0.0, -np.inf)  # best[p]: value of placing p drivers so far
    choice = np.zeros((m, n + 1), dtype=np.int64)
    for j in range(m):
        f = utility[j, : n + 1]  # f_j(0..n), the reward layer's table
        ok = block_ok(j) if block_ok is not None else None
        new_best = np.empty(n + 1)
        for lo in range(0, n + 1, rows):
            q = counts[lo : lo + rows]
            # take[q, p] = q - p drivers go on this road, having placed p on the earlier roads.
            take = q[:, None] - counts[None, :]
            cand = np.where(take >= 0, best[None, :] + f[np.clip(take, 0, n)], -np.inf)
            if ok is not None:
                first_ok, last_ok = ok
                allowed = (first_ok[None, :] & last_ok[q][:, None]) | (take == 0)
                cand = np.where(allowed, cand, -np.inf)
            choice[j, lo : lo + rows] = np.argmax(cand, axis=1)
            new_best[lo : lo + rows] = cand[np.arange(q.size), choice[j, lo : lo + rows]]
        best = new_best
    if not np.isfinite(best[n]):
        raise ConfigError("no feasible allocation: some driver cannot reach any road")
    alloc = np.zeros(m, dtype=np.int64)
    q = n
    for j in range(m - 1, -1, -1):
        p = choice[j, q]
        alloc[j] = q - p
        q = p
    return Optimum(value=float(table_utility(alloc, utility)), occupancy=alloc)
