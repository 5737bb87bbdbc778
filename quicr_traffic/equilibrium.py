"""Pure Nash equilibria of the single-step reward games, and the price of anarchy.

The game: ``n`` identical drivers each pick one of ``m`` roads and are paid by a
reward scheme of :mod:`quicr_traffic.rewards`. For every scheme, one driver's
payoff depends on the occupancy through a **payoff table** ``P[j, x]``, the
payoff of a driver on road ``j`` shared by ``x`` drivers (:func:`payoff_table`):

==============  =======================================  ==================================
scheme          ``P[j, x]``                              why
==============  =======================================  ==================================
``per_driver``  ``w_j exp(-x / c_j)``                    the selfish share
``local``       ``f_j(x)``                               the whole road's utility
``quicr``       ``f_j(x) - f_j(x - 1)``                  the driver's marginal contribution
``global``      ``f_j(x) - f_j(x - 1)``                  a move changes ``G`` by the marginals
``dl``          ``f_j(x) - f_j(x - 1)``                  see below
==============  =======================================  ==================================

Each is then a singleton congestion game, hence a potential game (Rosenthal
1973) with potential ``Phi(k) = sum_j sum_{x=1..k_j} P[j, x]``, and a driver
moving from road ``a`` to road ``b`` changes ``Phi`` by exactly its own payoff
gain ``P[b, k_b + 1] - P[a, k_a]``. Best-response dynamics that only make
strictly profitable moves therefore increase ``Phi`` strictly, visit no state
twice, and stop at a pure Nash equilibrium.

Under ``global`` every driver is paid ``G``, and a move changes ``G`` by exactly
the marginal difference above; under ``quicr`` the potential telescopes to
``Phi = G``. Under ``dl`` a driver that stays is paid 0 and one that moved from
``a`` to ``b`` is paid ``G(k') - G(k)``: the one-shot deviation gains are again
``G``'s. So the three aligned schemes share their equilibria, the local maxima
of ``G`` under single-driver moves; they differ in how learnable the reward is
(sensitivity), not in where they may rest. ``local`` and ``per_driver`` are the
two selfish games: the Tragedy of the Commons lives there.

Drivers on the same road are interchangeable, so everything works on occupancy
counts ``k`` of shape ``(m,)``; one iteration scans all ``m x m`` moves.

The equilibrium is compared with the cooperative optimum ``G*`` of
:func:`quicr_traffic.optimum.optimal_allocation` (``G`` is a maximisation):
``price of anarchy = G* / G(worst equilibrium)`` and
``price of stability = G* / G(best equilibrium)``, both ``>= 1``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quicr_traffic.errors import ConfigError, QuicrError
from quicr_traffic.optimum import optimal_allocation
from quicr_traffic.rewards import SCHEMES, reward_tables, table_utility, validate_roads


class NoEquilibriumError(QuicrError, RuntimeError):
    """Best-response dynamics hit their iteration cap before reaching an equilibrium."""


@dataclass(frozen=True)
class Equilibrium:
    """The end point of one run of best-response dynamics, and how it got there.

    Attributes:
        occupancy: drivers per road at the equilibrium, int64, shape ``(m,)``.
        value: its system utility ``G``.
        utility_trace: ``G`` at the start and after each move, shape ``(iterations + 1,)``.
        potential_trace: Rosenthal potential at the same points, shape ``(iterations + 1,)``;
            strictly increasing.
        moves: ``(from_road, to_road)`` of each move, int64, shape ``(iterations, 2)``.
        iterations: number of moves made (0 when the start was already an equilibrium).
    """

    occupancy: NDArray[np.int64]
    value: float
    utility_trace: NDArray[np.float64]
    potential_trace: NDArray[np.float64]
    moves: NDArray[np.int64]
    iterations: int


@dataclass(frozen=True)
class EquilibriumSpread:
    """Equilibria reached from several random starts, against the optimum.

    The worst and best are over the equilibria *found*: the true price of
    anarchy is at least :attr:`price_of_anarchy`, the true price of stability
    at most :attr:`price_of_stability`.

    Attributes:
        equilibria: one :class:`Equilibrium` per start.
        values: ``G`` of each, shape ``(starts,)``.
        worst: lowest equilibrium ``G`` found.
        best: highest equilibrium ``G`` found.
        optimum: the cooperative optimum ``G*``.
        price_of_anarchy: ``G* / worst``.
        price_of_stability: ``G* / best``.
    """

    equilibria: tuple[Equilibrium, ...]
    values: NDArray[np.float64]
    worst: float
    best: float
    optimum: float
    price_of_anarchy: float
    price_of_stability: float

    @property
    def worst_equilibrium(self) -> Equilibrium:
        """The equilibrium of lowest ``G`` (the first such start on ties)."""
        return self.equilibria[int(np.argmin(self.values))]

    @property
    def best_equilibrium(self) -> Equilibrium:
        """The equilibrium of highest ``G`` (the first such start on ties)."""
        return self.equilibria[int(np.argmax(self.values))]

    @property
    def trajectories(self) -> list[NDArray[np.float64]]:
        """``G`` at the start and after each move, one array per start (for a convergence plot)."""
        return [eq.utility_trace for eq in self.equilibria]

    @property
    def iterations(self) -> NDArray[np.int64]:
        """Moves each run made, shape ``(starts,)``."""
        return np.array([eq.iterations for eq in self.equilibria], dtype=np.int64)


# --------------------------------------------------------------------------- the game


def payoff_table(scheme: str, utility: NDArray[np.float64], share: NDArray[np.float64]) -> NDArray[np.float64]:
    """The payoff ``P[j, x]`` of one driver on road ``j`` shared by ``x`` drivers, under ``scheme``.

    Args:
        scheme: one of :data:`quicr_traffic.rewards.SCHEMES`.
        utility, share: the tables of :func:`quicr_traffic.rewards.reward_tables`, shape ``(m, X)``.

    Returns:
        Shape ``(m, X)``; column 0 (no driver) is 0 for the marginal schemes.
    """
    if scheme not in SCHEMES:
        raise ConfigError(f"scheme must be one of {', '.join(SCHEMES)}; got {scheme!r}")
    if scheme == "per_driver":
        return share
    if scheme == "local":
        return utility
    marginal = np.zeros_like(utility)
    marginal[:, 1:] = utility[:, 1:] - utility[:, :-1]
    return marginal


def rosenthal_potential(k: ArrayLike, share: NDArray[np.float64]) -> float:
    """Rosenthal potential ``Phi(k) = sum_j sum_{x=1..k_j} share[j, x]``.

    Args:
        k: occupancy, ints, shape ``(m,)``.
        share: a payoff table (:func:`payoff_table`; e.g. the per-driver share of :func:`quicr_traffic.rewards.reward_tables`),
            shape ``(m, X)`` with ``X > max_j k_j``.

    Returns:
        The potential (same units as the per-driver payoff, summed over drivers).
    """
    counts = np.asarray(k, dtype=np.int64)
    # Column x of the cumulative table holds sum_{y=1..x} share[j, y]; column 0 is 0.
    cumulative = np.concatenate([np.zeros((share.shape[0], 1)), np.cumsum(share[:, 1:], axis=1)], axis=1)
    return float(cumulative[np.arange(counts.size), counts].sum())


def deviation_gains(k: ArrayLike, share: NDArray[np.float64]) -> NDArray[np.float64]:
    """Payoff gain of one driver moving between roads, for every pair of roads.

    Args:
        k: occupancy, ints, shape ``(m,)``.
        share: a payoff table (:func:`payoff_table`), shape ``(m, X)`` with ``X >= max_j k_j + 2``
            (``reward_tables(n, ...)`` suffices).

    Returns:
        ``gain[a, b] = share[b, k_b + 1] - share[a, k_a]``, shape ``(m, m)``; ``-inf``
        on the diagonal and on rows of empty roads (no driver there to move).
    """
    counts = np.asarray(k, dtype=np.int64)
    if counts.shape != (share.shape[0],) or counts.min() < 0 or counts.max() + 2 > share.shape[1]:
        raise ConfigError(f"k must be counts for the {share.shape[0]} roads below {share.shape[1] - 1}, got {counts!r}")
    roads = np.arange(counts.size)
    payoff_now = share[roads, counts]
    payoff_after = share[roads, counts + 1]  # a driver who joins road b is its (k_b + 1)-th
    gain = payoff_after[None, :] - payoff_now[:, None]
    gain[counts == 0, :] = -np.inf
    gain[roads, roads] = -np.inf
    return gain


def is_nash(k: ArrayLike, share: NDArray[np.float64], tol: float = 0.0) -> bool:
    """Whether no driver gains more than ``tol`` by moving to another road."""
    return bool(deviation_gains(k, share).max() <= tol)


def random_occupancy(drivers: int, roads: int, rng: np.random.Generator) -> NDArray[np.int64]:
    """Occupancy of ``drivers`` who each pick one of ``roads`` uniformly at random.

    Returns:
        int64, shape ``(roads,)``, sums to ``drivers``.
    """
    _check_positive_int("drivers", drivers)
    _check_positive_int("roads", roads)
    return np.bincount(rng.integers(0, roads, size=drivers), minlength=roads).astype(np.int64)


# --------------------------------------------------------------------------- dynamics


def best_response_dynamics(
    start: ArrayLike,
    capacity: ArrayLike,
    weight: ArrayLike,
    *,
    tol: float = 0.0,
    max_iterations: int | None = None,
    scheme: str = "per_driver",
    speed: ArrayLike | None = None,
) -> Equilibrium:
    """Move one driver at a time along its best strictly profitable deviation, until none is left.

    Each iteration makes the single move of largest gain over all ``(from, to)``
    road pairs; ties go to the lowest ``from`` road, then the lowest ``to`` road.
    Cost ``O(m^2)`` per iteration.

    Args:
        start: starting occupancy, non-negative ints, shape ``(m,)``; ``n = sum(start) >= 1``.
        capacity: ``c_j``, shape ``(m,)``, > 0.
        weight: ``w_j``, shape ``(m,)``, >= 0.
        tol: a move counts as profitable only if its gain exceeds ``tol`` (>= 0).
        max_iterations: cap on moves; default ``100 * n * m + 1000``, far above
            what the dynamics need on any game we run.
        scheme: the reward game (:func:`payoff_table`); ``per_driver`` is the selfish
            per-vehicle share.
        speed: a calibrated speed table (SUMO's ``v̂_j(k)``, see
            :func:`quicr_traffic.rewards.reward_tables`): the selfish payoff is then
            ``w_j v̂_j(k_j)``, a driver's own weighted speed.

    Returns:
        The :class:`Equilibrium` reached.

    Raises:
        ConfigError: for a bad road set, start or argument.
        NoEquilibriumError: if the cap is reached first.
    """
    cap, wts = validate_roads(capacity, weight)
    k = np.asarray(start)
    if k.shape != cap.shape or not np.issubdtype(k.dtype, np.integer) or np.any(k < 0) or k.sum() < 1:
        raise ConfigError(
            f"start must be non-negative integer counts of shape {cap.shape} with at least one driver, got {k!r}"
        )
    if not np.isfinite(tol) or tol < 0:
        raise ConfigError(f"tol must be finite and >= 0, got {tol!r}")
    k = k.astype(np.int64).copy()
    n, m = int(k.sum()), cap.size
    cap_iterations = 100 * n * m + 1000 if max_iterations is None else max_iterations
    if isinstance(cap_iterations, bool) or not isinstance(cap_iterations, (int, np.integer)) or cap_iterations < 0:
        raise ConfigError(f"max_iterations must be an integer >= 0, got {max_iterations!r}")
    utility, share = reward_tables(n, cap, wts, speed=speed)
    share = payoff_table(scheme, utility, share)

    utilities = [float(table_utility(k, utility))]
    potentials = [rosenthal_potential(k, share)]
    moves: list[tuple[int, int]] = []
    while True:
        gain = deviation_gains(k, share)
        best = int(np.argmax(gain))  # row-major: lowest from-road, then lowest to-road
        if gain.flat[best] <= tol:
            break
        if len(moves) >= cap_iterations:
            raise NoEquilibriumError(
                f"best-response dynamics made {len(moves)} moves (max_iterations={cap_iterations}) "
                f"without reaching an equilibrium; last occupancy {k.tolist()}"
            )
        a, b = divmod(best, m)
        k[a] -= 1
        k[b] += 1
        moves.append((a, b))
        utilities.append(float(table_utility(k, utility)))
        potentials.append(rosenthal_potential(k, share))
    return Equilibrium(
        occupancy=k,
        value=utilities[-1],
        utility_trace=np.asarray(utilities),
        potential_trace=np.asarray(potentials),
        moves=np.asarray(moves, dtype=np.int64).reshape(-1, 2),
        iterations=len(moves),
    )


def price_of_anarchy(optimum_value: float, equilibrium_value: float) -> float:
    """``G* / G(equilibrium)`` for the maximisation of ``G``; >= 1.

    Pass the worst equilibrium for the price of anarchy, the best for the
    price of stability.

    Raises:
        ConfigError: if either value is not finite, the equilibrium value is not
            positive, or it exceeds the optimum (beyond rounding).
    """
    opt, eq = float(optimum_value), float(equilibrium_value)
    if not (np.isfinite(opt) and np.isfinite(eq)) or eq <= 0:
        raise ConfigError(f"values must be finite with equilibrium_value > 0, got {opt!r} and {eq!r}")
    if eq > opt * (1 + 1e-12):
        raise ConfigError(f"equilibrium_value {eq!r} exceeds optimum_value {opt!r}: not an optimum")
    return max(opt / eq, 1.0)


def equilibria_from_random_starts(
    drivers: int,
    capacity: ArrayLike,
    weight: ArrayLike,
    rng: np.random.Generator,
    *,
    starts: int = 32,
    tol: float = 0.0,
    scheme: str = "per_driver",
    speed: ArrayLike | None = None,
) -> EquilibriumSpread:
    """Run best-response dynamics from ``starts`` uniform random allocations.

    Args:
        drivers: ``n >= 1``.
        capacity, weight: the road set, shape ``(m,)``.
        rng: source of the random starts (:func:`random_occupancy`).
        starts: number of runs ``>= 1``.
        tol, scheme, speed: as :func:`best_response_dynamics` (``speed``: a calibrated road set's
            table, which the optimum then reads too).

    Returns:
        An :class:`EquilibriumSpread` with the worst and best equilibrium found,
        the optimum and the price of anarchy / stability.
    """
    _check_positive_int("starts", starts)
    cap, wts = validate_roads(capacity, weight)
    runs = tuple(
        best_response_dynamics(random_occupancy(drivers, cap.size, rng), cap, wts, tol=tol, scheme=scheme,
                               speed=speed)
        for _ in range(starts)
    )
    values = np.array([run.value for run in runs])
    worst, best = float(values.min()), float(values.max())
    optimum = optimal_allocation(drivers, cap, wts, speed=speed).value
    return EquilibriumSpread(
        equilibria=runs,
        values=values,
        worst=worst,
        best=best,
        optimum=optimum,
        price_of_anarchy=price_of_anarchy(optimum, worst),
        price_of_stability=price_of_anarchy(optimum, best),
    )


def _check_positive_int(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ConfigError(f"{name} must be an integer >= 1, got {value!r}")
