"""The abstract road model of the seed paper (Sec. 5 multi-step, Sec. 6 single-step).

``m`` roads lie on a line. In the **multi-step** problem every driver starts on a
uniformly random road and, at each of ``T`` decision steps, picks

* ``STAY`` (0): remain on road ``j``;
* ``SHIFT_DOWN`` (1): move to road ``j - 1``;
* ``SHIFT_UP`` (2): move to road ``j + 1``.

A shift off either end of the line leaves the driver where it is. In the
**single-step** problem a driver picks any road once (action ``a`` = road ``a``).

The model is data: a transition table ``next_road[road, action]`` that the
learners index with whole batches of ``(trials, drivers)``. Drivers never block
each other in this model; they are coupled only through the reward.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Final, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quicr_traffic.errors import ConfigError
from quicr_traffic.rewards import reward_tables, table_utility, validate_roads

if TYPE_CHECKING:
    from quicr_traffic.neighbours import NeighbourSpeeds

STAY: Final = 0
SHIFT_DOWN: Final = 1
SHIFT_UP: Final = 2

EpisodeKind = Literal["multi-step", "single-step"]
EPISODE_KINDS: Final[tuple[str, ...]] = ("multi-step", "single-step")

#: The lane domain of the difference-rewards literature; the seed gives no numbers.
DEFAULT_CAPACITY: Final[tuple[float, ...]] = (167, 83, 33, 17, 9, 17, 33, 83, 167)
DEFAULT_WEIGHT: Final[tuple[float, ...]] = (1, 5, 10, 1, 5, 10, 1, 5, 10)
#: Driver count at which DEFAULT_CAPACITY holds; capacities scale by drivers / this.
REFERENCE_DRIVERS: Final = 500


@dataclass(frozen=True)
class RoadSet:
    """Capacities and weights of ``m`` roads.

    Attributes:
        capacity: ideal capacity ``c_j`` of each road, vehicles, > 0.
        weight: benefit weight ``w_j`` of each road, >= 0.
    """

    capacity: tuple[float, ...]
    weight: tuple[float, ...]
    speed: tuple[tuple[float, ...], ...] | None = None
    """A calibrated speed table ``v̂_j(x)``, m/s, for ``x = 0 .. drivers + 1`` per road
    (:mod:`quicr_traffic.calibration`); ``None`` uses the exponential ``exp(-x / c_j)``."""
    neighbours: NeighbourSpeeds | None = None
    """Lane speeds measured beside their neighbours (:mod:`quicr_traffic.neighbours`):
    ``G(k) = Σ_j w_j k_j v̂_j(k)`` with each ``v̂_j`` reading its neighbours' counts too. Such a
    road set has no per-lane tables (:meth:`tables` refuses); its rewards come from
    :func:`quicr_traffic.neighbours.neighbour_rewards`."""

    def __post_init__(self) -> None:
        cap, wts = validate_roads(self.capacity, self.weight)
        object.__setattr__(self, "capacity", tuple(float(c) for c in cap))
        object.__setattr__(self, "weight", tuple(float(w) for w in wts))
        if self.speed is not None:
            table = np.asarray(self.speed, dtype=np.float64)
            if table.ndim != 2 or table.shape[0] != wts.size or table.shape[1] < 2:
                raise ConfigError(f"speed must be a table of shape ({wts.size}, counts), got shape {table.shape}")
            if not np.all(np.isfinite(table)) or np.any(table < 0):
                raise ConfigError("speed must hold finite speeds >= 0")
            object.__setattr__(self, "speed", tuple(tuple(float(v) for v in row) for row in table))
        if self.neighbours is not None:
            from quicr_traffic.neighbours import NeighbourSpeeds

            if not isinstance(self.neighbours, NeighbourSpeeds) or self.neighbours.lanes != wts.size:
                raise ConfigError(f"neighbours must be a NeighbourSpeeds of {wts.size} lanes")

    @property
    def roads(self) -> int:
        """Number of roads ``m``."""
        return len(self.capacity)

    @property
    def calibrated(self) -> bool:
        """Whether the road utility reads calibrated speeds (a per-lane table or the neighbour model)."""
        return self.speed is not None or self.neighbours is not None

    @property
    def speed_table(self) -> NDArray[np.float64] | None:
        """The calibrated speed table as an array ``(m, counts)``, or None on the exponential utility.

        Pass it as ``speed=`` to every function that takes ``(capacity, weight)`` (the optimum,
        the equilibria, the reward tables): without it they compute the exponential formula,
        whose capacities mean nothing on a calibrated road set.
        """
        return None if self.speed is None else np.asarray(self.speed, dtype=np.float64)

    def scaled(self, drivers: int, reference: int = REFERENCE_DRIVERS) -> RoadSet:
        """Capacities multiplied by ``drivers / reference`` (the seed's scaling, Sec. 5.2)."""
        _check_positive_int("drivers", drivers)
        _check_positive_int("reference", reference)
        return RoadSet(tuple(c * drivers / reference for c in self.capacity), self.weight, self.speed, self.neighbours)

    def tables(self, max_count: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """:func:`quicr_traffic.rewards.reward_tables` of this road set, shape ``(m, max_count + 2)`` each.

        Raises:
            ConfigError: a neighbour-aware road set, whose lane terms are not per-lane tables.
        """
        if self.neighbours is not None:
            raise ConfigError('utility = "neighbours": a lane\'s speed reads its neighbours\' counts, so there are '
                              "no per-lane reward tables; this part of quicr-traffic reads per-lane tables only "
                              "(SUMO runs, their rewards and optimum read the neighbour model)")
        cap, wts = self.arrays()
        return reward_tables(max_count, cap, wts, speed=self.speed_table)

    def utility(self, k: ArrayLike) -> NDArray[np.float64]:
        """``G(k)`` for occupancy ``k`` of shape ``(..., m)``, from this road set's table or neighbour model."""
        counts = np.asarray(k, dtype=np.int64)
        if self.neighbours is not None:
            return self.neighbours.utility(counts, self.arrays()[1])
        return table_utility(counts, self.tables(int(counts.max(initial=0)))[0])

    def arrays(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(capacity, weight)`` as float64 arrays of shape ``(m,)``."""
        return np.asarray(self.capacity, dtype=np.float64), np.asarray(self.weight, dtype=np.float64)


def default_roads(drivers: int) -> RoadSet:
    """The default 9-road set with capacities scaled to ``drivers``."""
    return RoadSet(DEFAULT_CAPACITY, DEFAULT_WEIGHT).scaled(drivers)


@dataclass(frozen=True)
class RoadProblem:
    """One congestion problem: a road set, a driver count and an episode shape.

    Attributes:
        roads: the road set (already scaled to ``drivers`` if wanted).
        drivers: number of drivers ``n >= 1``.
        kind: ``"multi-step"`` (seed Sec. 5) or ``"single-step"`` (Sec. 6).
        horizon: decision steps per episode ``T >= 1``; a single-step problem has ``T = 1``.
    """

    roads: RoadSet
    drivers: int
    kind: EpisodeKind = "multi-step"
    horizon: int = 8
    _next_road: NDArray[np.int64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.roads, RoadSet):
            raise ConfigError(f"roads must be a RoadSet, got {type(self.roads).__name__}")
        _check_positive_int("drivers", self.drivers)
        if self.kind not in EPISODE_KINDS:
            raise ConfigError(f"kind must be one of {', '.join(EPISODE_KINDS)}; got {self.kind!r}")
        _check_positive_int("horizon", self.horizon)
        if self.kind == "single-step" and self.horizon != 1:
            raise ConfigError(f"horizon must be 1 for a single-step problem, got {self.horizon}")
        if self.roads.speed is not None and len(self.roads.speed[0]) < self.drivers + 2:
            raise ConfigError(
                f"the calibrated speed table covers counts 0..{len(self.roads.speed[0]) - 1}, "
                f"not 0..{self.drivers + 1} for {self.drivers} drivers"
            )
        table = transition_table(self.roads.roads, self.kind)
        table.setflags(write=False)
        object.__setattr__(self, "_next_road", table)

    @property
    def m(self) -> int:
        """Number of roads."""
        return self.roads.roads

    @property
    def actions(self) -> int:
        """Actions per state: 3 in the multi-step problem, ``m`` in the single-step one."""
        return self._next_road.shape[1]

    @property
    def observes_road(self) -> bool:
        """Whether the learner's state includes its own road (multi-step) or is a single state."""
        return self.kind == "multi-step"

    @property
    def states(self) -> int:
        """Road-states per time step in a Q-table: ``m`` (multi-step) or 1 (single-step)."""
        return self.m if self.observes_road else 1

    @property
    def next_road(self) -> NDArray[np.int64]:
        """Read-only transition table, shape ``(m, actions)``."""
        return self._next_road

    @property
    def all_reachable(self) -> bool:
        """Whether every road is reachable from every start within the horizon."""
        return self.kind == "single-step" or self.horizon >= self.m - 1


def transition_table(roads: int, kind: EpisodeKind) -> NDArray[np.int64]:
    """``next_road[j, a]`` of the abstract model.

    Args:
        roads: number of roads ``m >= 1``.
        kind: ``"multi-step"`` (actions stay / down / up, clipped at the ends)
            or ``"single-step"`` (action ``a`` picks road ``a``).

    Returns:
        int64 array of shape ``(m, 3)`` or ``(m, m)``.
    """
    _check_positive_int("roads", roads)
    j = np.arange(roads, dtype=np.int64)
    if kind == "multi-step":
        return shift(j[:, None], np.array([STAY, SHIFT_DOWN, SHIFT_UP])[None, :], roads)
    if kind == "single-step":
        return np.broadcast_to(j[None, :], (roads, roads)).copy()
    raise ConfigError(f"kind must be one of {', '.join(EPISODE_KINDS)}; got {kind!r}")


def shift(road: ArrayLike, action: ArrayLike, roads: int) -> NDArray[np.int64]:
    """Apply multi-step actions; a shift off either end of the line is a stay.

    Args:
        road: current road per driver, any shape, ints in ``[0, roads)``.
        action: ``STAY``, ``SHIFT_DOWN`` or ``SHIFT_UP``, broadcastable with ``road``.
        roads: number of roads ``m``.

    Returns:
        Next road, int64, the broadcast shape.
    """
    road = np.asarray(road, dtype=np.int64)
    action = np.asarray(action, dtype=np.int64)
    if np.any((action < 0) | (action > 2)):
        raise ConfigError(f"action must be 0 (stay), 1 (down) or 2 (up); got {np.unique(action).tolist()}")
    if road.size and (road.min() < 0 or road.max() >= roads):
        raise ConfigError(f"road indices must lie in [0, {roads}); got {np.unique(road).tolist()}")
    delta = np.where(action == SHIFT_DOWN, -1, np.where(action == SHIFT_UP, 1, 0))
    target = road + delta
    return np.where((target < 0) | (target >= roads), road, target)


def start_roads(u: ArrayLike, roads: int) -> NDArray[np.int64]:
    """Uniform start roads from uniform draws ``u`` in ``[0, 1)``: ``floor(u * m)``."""
    u = np.asarray(u, dtype=np.float64)
    return np.minimum((u * roads).astype(np.int64), roads - 1)


def _check_positive_int(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ConfigError(f"{name} must be an integer >= 1, got {value!r}")
