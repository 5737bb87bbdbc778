"""The reward layer: the one place where road-occupancy counts become rewards.

Everything here is a pure function of occupancy. It does not know whether the
counts came from the abstract road model or from SUMO lanes; both call these
functions, so there is exactly one copy of every reward formula.

Notation (seed paper Sec. 5, with the per-road weight of its text):

* ``k_j``  drivers on road ``j``; ``c_j > 0`` capacity; ``w_j >= 0`` weight.
* ``f_j(k) = w_j * k * v_j(k)``, the road's utility term: its weighted flow. The
  speed ``v_j`` is Underwood's ``exp(-k / c_j)`` (the seed's term, ``utility =
  "exponential"``) or SUMO's measured ``v̂_j(k)`` (``utility = "calibrated"``,
  :mod:`quicr_traffic.calibration`); both enter the same tables.
* ``G(k) = sum_j f_j(k_j)``, the system utility (seed eq. 13 when all w_j = 1).

The four learners of the paper differ only in the reward they are given:

==============  ===============================================  ==============
scheme          reward of a driver on road j (previous road p)    seed
==============  ===============================================  ==============
``global``      ``G(k)``                                          eq. 14
``local``       ``f_j(k_j)``                                      Sec. 5.1
``quicr``       ``G(k) - G(k - e_j) = f_j(k_j) - f_j(k_j - 1)``   eq. 4
``dl``          ``G(k) - G(k - e_j + e_p)``                       eq. 10
``per_driver``  ``w_j * exp(-k_j / c_j)`` (selfish share)         --
==============  ===============================================  ==============

Each counterfactual touches one or two roads, so all n rewards cost O(n + m):
the reward layer evaluates per-road tables of size m (or m x m for ``dl``) and
gathers them by each driver's road; ``G`` is never recomputed per driver.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Final, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quicr_traffic.errors import ConfigError

Scheme = Literal["global", "local", "quicr", "dl", "per_driver"]
SCHEMES: Final[tuple[str, ...]] = ("global", "local", "quicr", "dl", "per_driver")
#: The grid world's schemes (:func:`token_rewards`): the road model's but ``per_driver``, and ``quicr_episode``,
#: QUICR with the agent in the absorbing state for the whole episode. The road model has no such scheme: it pays
#: only at the last step, where removing a driver for the episode and for that step give the same counterfactual.
GRID_SCHEMES: Final[tuple[str, ...]] = ("global", "local", "quicr", "dl", "quicr_episode")


# --------------------------------------------------------------------------- validation


def validate_roads(capacity: ArrayLike, weight: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Check a road set and return it as float arrays.

    Args:
        capacity: ideal capacity ``c_j`` per road, shape ``(m,)``, vehicles; every entry > 0.
        weight: benefit weight ``w_j`` per road, shape ``(m,)``; every entry >= 0.

    Returns:
        ``(capacity, weight)`` as 1-D float64 arrays.

    Raises:
        ConfigError: naming the argument, when a value is out of range or the lengths differ.
    """
    cap = np.asarray(capacity, dtype=np.float64)
    wts = np.asarray(weight, dtype=np.float64)
    if cap.ndim != 1 or cap.size == 0:
        raise ConfigError(f"capacity must be a non-empty 1-D sequence, got shape {cap.shape}")
    if wts.ndim != 1:
        raise ConfigError(f"weight must be a 1-D sequence, got shape {wts.shape}")
    if cap.shape != wts.shape:
        raise ConfigError(f"capacity and weight must have the same length, got {cap.size} and {wts.size}")
    if not np.all(np.isfinite(cap)) or np.any(cap <= 0):
        raise ConfigError(f"capacity must be finite and > 0 on every road, got {cap.tolist()}")
    if not np.all(np.isfinite(wts)) or np.any(wts < 0):
        raise ConfigError(f"weight must be finite and >= 0 on every road, got {wts.tolist()}")
    return cap, wts


def _validate_road_index(name: str, road: ArrayLike, roads: int) -> NDArray[np.int64]:
    arr = np.asarray(road)
    if arr.ndim == 0:
        raise ConfigError(f"{name} must be an array of road indices of shape (..., n), got a scalar")
    if arr.shape[-1] < 1:
        raise ConfigError(f"{name} must hold at least one driver, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer):
        raise ConfigError(f"{name} must hold integer road indices, got dtype {arr.dtype}")
    if arr.size and (arr.min() < 0 or arr.max() >= roads):
        bad = arr[(arr < 0) | (arr >= roads)].ravel()[0]
        raise ConfigError(f"{name} holds road index {int(bad)}, outside [0, {roads})")
    return arr.astype(np.int64, copy=False)


def _validate_scheme(scheme: str) -> str:
    if scheme not in SCHEMES:
        raise ConfigError(f"scheme must be one of {', '.join(SCHEMES)} (the env also takes the CLI's q for global); "
                          f"got {scheme!r}")
    return scheme


# --------------------------------------------------------------------------- the formulas
#
# ``flow_utility`` (with ``exponential_speed`` for the seed's term) and
# ``per_driver_share`` are the only places where reward formulas are written. Counts are integers in ``0..n``, so the learners
# evaluate them once into dense tables over counts (``reward_tables``), and the
# counterfactual rules read those tables in ``driver_rewards``. That function
# uses only indexing, a loop and ``np.where``: numpy runs it vectorised over
# drivers, and the compiled kernel (``quicr_traffic._kernels``) compiles this
# very function with numba. Both engines therefore add the very same floats.

#: Integer codes of the schemes, as the compiled kernels take them (the grid-only ``quicr_episode`` after the rest).
SCHEME_CODES: Final[dict[str, int]] = {name: code for code, name in enumerate((*SCHEMES, "quicr_episode"))}


def exponential_speed(k, capacity):
    """``exp(-k / c_j)``: Underwood's speed-density model, speed relative to free flow."""
    return np.exp(-k / capacity)


def flow_utility(k, speed, weight):
    """``w_j * k * v_j``: a road's weighted flow, ``k`` vehicles at mean speed ``v_j``.

    The one road-utility formula. With ``v_j = exp(-k / c_j)`` it is the seed's
    term; with a SUMO-calibrated ``v̂_j(k)`` (m/s) it is vehicle-metres per
    second; with a lane's measured mean speed it is what SUMO measured.
    """
    return weight * k * speed


def road_utility(k, capacity, weight):
    """``f_j(k) = w_j * k * exp(-k / c_j)`` elementwise (scalars or broadcastable arrays)."""
    return flow_utility(k, exponential_speed(k, capacity), weight)


def per_driver_share(k, capacity, weight):
    """``w_j * exp(-k / c_j)``: one driver's share ``f_j(k) / k`` of its road, the selfish payoff."""
    return weight * exponential_speed(k, capacity)


def reward_tables(
    max_count: int, capacity: ArrayLike, weight: ArrayLike, *, speed: ArrayLike | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``f_j`` and the per-driver share tabulated over integer counts.

    Args:
        max_count: the largest occupancy that can occur (the driver count ``n``).
        capacity: ``c_j``, shape ``(m,)`` (unused when ``speed`` is given).
        weight: ``w_j``, shape ``(m,)``.
        speed: a calibrated speed table ``v̂_j(x)`` for ``x = 0 ..``, shape
            ``(m, >= max_count + 2)`` (:mod:`quicr_traffic.calibration`); the
            default is the exponential ``exp(-x / c_j)``.

    Returns:
        ``(utility, share)``, each shape ``(m, max_count + 2)``: entry ``[j, x]`` is
        ``f_j(x) = w_j x v_j(x)`` resp. the driver's share ``w_j v_j(x)``. Column
        ``max_count + 1`` serves the ``dl`` counterfactual that adds a driver to a road.
    """
    wts = np.asarray(weight, dtype=np.float64)[:, None]
    x = np.arange(max_count + 2, dtype=np.float64)[None, :]
    if speed is None:
        cap = np.asarray(capacity, dtype=np.float64)[:, None]
        return np.ascontiguousarray(road_utility(x, cap, wts)), np.ascontiguousarray(per_driver_share(x, cap, wts))
    v = np.asarray(speed, dtype=np.float64)
    if v.ndim != 2 or v.shape[0] != wts.shape[0] or v.shape[1] < max_count + 2:
        raise ConfigError(f"speed table of shape {v.shape} does not cover {wts.shape[0]} roads and counts 0..{max_count + 1}")
    v = v[:, : max_count + 2]
    return np.ascontiguousarray(flow_utility(x, v, wts)), np.ascontiguousarray(wts * v)


def table_utility(k: ArrayLike, utility: NDArray[np.float64]) -> NDArray[np.float64]:
    """``G(k) = sum_j f_j(k_j)`` read from a utility table of :func:`reward_tables`.

    Args:
        k: occupancy, int, shape ``(..., m)``.
        utility: ``f_j(x)``, shape ``(m, X)`` with ``X > max k``.

    Returns:
        ``G``, shape ``(...)``.
    """
    counts = np.asarray(k, dtype=np.int64)
    return utility[np.arange(utility.shape[0]), counts].sum(axis=-1)


def measured_utility(lane_flow: ArrayLike, weight: ArrayLike) -> float:
    """``sum_j w_j sum_{i on lane j} v_i``: the system utility SUMO measured.

    Args:
        lane_flow: each lane's sum of vehicle speeds (``k_j`` times its mean speed),
            averaged over an interval, shape ``(m,)``, vehicle-m/s.
        weight: ``w_j``, shape ``(m,)``.
    """
    return float(np.sum(flow_utility(1.0, np.asarray(lane_flow, dtype=np.float64), np.asarray(weight, dtype=np.float64))))


def measured_terms(lane_flow: ArrayLike, weight: ArrayLike, objective: str) -> NDArray[np.float64]:
    """Each lane's term of SUMO's measured objective, shape ``(m,)``.

    Args:
        lane_flow: each lane's sum of vehicle speeds over the measured interval, veh·m/s, ``(m,)``.
        weight: ``w_j``, ``(m,)``.
        objective: ``weighted`` (``w_j F_j``, the seed-style utility :func:`measured_utility`
            sums) or ``throughput`` (``F_j``: travel, veh·m/s).
    """
    return flow_utility(1.0, np.asarray(lane_flow, dtype=np.float64), objective_weights(weight, objective))


def objective_weights(weight: ArrayLike, objective: str) -> NDArray[np.float64]:
    """The lane weights SUMO's measured objective reads: ``w_j`` (``weighted``) or ones (``throughput``)."""
    w = np.asarray(weight, dtype=np.float64)
    if objective == "throughput":
        return np.ones_like(w)
    if objective == "weighted":
        return w
    raise ConfigError(f"objective must be weighted or throughput; got {objective!r}")


def counterfactual_rewards(code, road, prev_road, factual, lane_term, own_term, removed, moved):
    """Rewards of one trial's drivers from measured utilities: :func:`driver_rewards` with
    measurements in place of the tables.

    The schemes are the same differences; only where the numbers come from changes. With the
    model's own values (``factual = G(k)``, ``lane_term = f_j(k_j)``, ``own_term`` the share,
    ``removed[j] = G(k - e_j)``, ``moved[j, p] = G(k - e_j + e_p)``) the result is exactly
    :func:`driver_rewards`' (a test holds them to it).

    Args:
        code: ``SCHEME_CODES[scheme]``.
        road: each driver's lane in the measured interval, int64, ``(n,)``.
        prev_road: its lane one decision earlier (``dl``'s counterfactual lane), ``(n,)``.
        factual: the measured system utility ``G``.
        lane_term: each lane's measured term, ``(m,)`` (``local``).
        own_term: each driver's own measured term, ``(n,)`` (``per_driver``).
        removed: ``G`` re-measured with one vehicle of lane ``j`` removed, ``(m,)`` (``quicr``;
            only the lanes in ``road`` are read).
        moved: ``G`` re-measured with one vehicle moved from lane ``j`` to lane ``p``,
            ``(m, m)`` (``dl``; only the pairs ``(road, prev_road)`` with ``road != prev_road``).

    Returns:
        float64 rewards, shape ``(n,)``.
    """
    road = np.asarray(road, dtype=np.int64)
    if code == 0:
        return np.full(road.shape[0], float(factual))
    if code == 1:
        return np.asarray(lane_term, dtype=np.float64)[road]
    if code == 4:
        return np.asarray(own_term, dtype=np.float64).copy()
    if code == 2:
        return factual - np.asarray(removed, dtype=np.float64)[road]
    prev_road = np.asarray(prev_road, dtype=np.int64)
    stayed = road == prev_road
    # Pairs of drivers who stayed are never measured (NaN); their reward is 0 by definition.
    gain = factual - np.asarray(moved, dtype=np.float64)[road, prev_road]
    return np.where(stayed, 0.0, gain)


def driver_rewards(code, road, prev_road, k, utility, share):
    """Rewards of one trial's drivers from the tabulated formulas.

    Args:
        code: ``SCHEME_CODES[scheme]``.
        road: each driver's road at the rewarded step, int64, shape ``(n,)``.
        prev_road: its road one step earlier (read by ``dl`` only), shape ``(n,)``.
        k: drivers per road at the rewarded step, int64, shape ``(m,)``.
        utility, share: the tables of :func:`reward_tables`, shape ``(m, X)``.

    Returns:
        float64 rewards, shape ``(n,)``.
    """
    width = utility.shape[1]
    flat = utility.ravel()
    if code == 0:  # global: G(k), summed in road order
        total = 0.0
        for j in range(k.shape[0]):
            total += flat[j * width + k[j]]
        return np.full(road.shape[0], total)
    # The other schemes read each road's table entries at that road's own count: m values for
    # n drivers (n >> m). They are gathered once per road and then indexed by the drivers' roads,
    # because per-driver arithmetic would allocate a dozen n-long temporaries per step.
    roads = k.shape[0]
    at_count = np.arange(roads) * width + k
    term = flat[at_count]
    if code == 1:  # local: f_j(k_j)
        return term[road]
    if code == 4:  # per_driver: w_j exp(-k_j / c_j)
        return share.ravel()[at_count][road]
    # G(k) - G(k - e_j): removing the driver changes only its own road's term. An empty road's
    # entry is never read (no driver is on it); clamping keeps its index inside the table.
    leave = term - flat[np.maximum(at_count - 1, 0)]
    if code == 2:  # quicr
        return leave[road]
    # dl: G(k) - G(k - e_j + e_p), tabulated over (j, p); a driver who stayed (p == j) changes nothing.
    join = flat[at_count + 1] - term
    moved = leave.reshape(roads, 1) - join.reshape(1, roads)
    for j in range(roads):
        moved[j, j] = 0.0
    return moved.ravel()[road * roads + prev_road]


# --------------------------------------------------------------------------- utility


def utility_terms(k: ArrayLike, capacity: ArrayLike, weight: ArrayLike) -> NDArray[np.float64]:
    """Per-road utility ``f_j(k_j)``.

    Args:
        k: occupancy, shape ``(..., m)``; counts (may be any real, e.g. ``k - 1``).
        capacity: ``c_j``, shape ``(m,)``.
        weight: ``w_j``, shape ``(m,)``.

    Returns:
        ``f``, shape ``(..., m)``.

    Raises:
        ConfigError: ``capacity`` and ``weight`` are not of one length ``m``, or ``k``'s last axis is not ``m``
            (numpy would stretch a length-1 road set over every road, silently).
    """
    counts = np.asarray(k, dtype=np.float64)
    cap = np.asarray(capacity, dtype=np.float64)
    wts = np.asarray(weight, dtype=np.float64)
    if cap.ndim != 1 or cap.shape != wts.shape:
        raise ConfigError(f"capacity and weight must be 1-D of one length, got shapes {cap.shape} and {wts.shape}")
    if counts.ndim == 0 or counts.shape[-1] != cap.size:
        raise ConfigError(f"k must have {cap.size} roads on its last axis (the length of capacity), got shape {counts.shape}")
    return road_utility(counts, cap, wts)


def system_utility(k: ArrayLike, capacity: ArrayLike, weight: ArrayLike) -> NDArray[np.float64]:
    """System utility ``G(k) = sum_j f_j(k_j)``.

    Args:
        k: occupancy, shape ``(..., m)``.
        capacity: ``c_j``, shape ``(m,)``.
        weight: ``w_j``, shape ``(m,)``.

    Returns:
        ``G``, shape ``(...)`` (a 0-d array for a single state).
    """
    return utility_terms(k, capacity, weight).sum(axis=-1)


def occupancy(road: ArrayLike, roads: int) -> NDArray[np.int64]:
    """Count drivers per road.

    Args:
        road: road index of every driver, shape ``(..., n)``, ints in ``[0, roads)``.
        roads: number of roads ``m``.

    Returns:
        ``k``, shape ``(..., m)``, int64.
    """
    road = np.asarray(road, dtype=np.int64)
    lead = road.shape[:-1]
    flat = road.reshape(-1, road.shape[-1])
    # One bincount over offset indices counts every batch row at once.
    offsets = (np.arange(flat.shape[0], dtype=np.int64) * roads)[:, None]
    counts = np.bincount((flat + offsets).ravel(), minlength=flat.shape[0] * roads)
    return counts.reshape(*lead, roads)


# --------------------------------------------------------------------------- agent rewards


def agent_rewards(
    scheme: str,
    road: ArrayLike,
    prev_road: ArrayLike | None,
    capacity: Sequence[float] | ArrayLike,
    weight: Sequence[float] | ArrayLike,
    *,
    k: ArrayLike | None = None,
    tables: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    validate: bool = True,
) -> NDArray[np.float64]:
    """Reward of every driver at the rewarded (final) step, for one scheme.

    Each counterfactual touches one or two roads and ``G`` is summed once per
    trial, so with ``tables`` given the cost is O(n + m) per trial; without,
    tabulating the formulas adds O(m * max_j k_j).

    Args:
        scheme: one of ``global``, ``local``, ``quicr``, ``dl``, ``per_driver``.
        road: each driver's road at the rewarded step, shape ``(..., n)``; leading
            axes are batches of independent trials.
        prev_road: each driver's road one step earlier, same shape as ``road``; the
            ``dl`` counterfactual puts the driver back there ("action 0 = stay").
            Only ``dl`` reads it; may be ``None`` for the other schemes.
        capacity: ``c_j``, length ``m``, > 0.
        weight: ``w_j``, length ``m``, >= 0.
        k: occupancy of ``road`` if the caller already has it, shape ``(..., m)``;
            otherwise it is counted here. SUMO passes the counts it read.
        tables: :func:`reward_tables` for at least ``max_j k_j`` drivers, when the
            caller reuses them across episodes (the learners do).
        validate: check arguments (skip only for inputs already checked).

    Returns:
        Rewards, float64, shape ``(..., n)``.

    Raises:
        ConfigError: for an unknown scheme, a bad road set, or road indices out of range.
    """
    if validate:
        _validate_scheme(scheme)
        cap, wts = validate_roads(capacity, weight)
        road = _validate_road_index("road", road, cap.size)
        if prev_road is not None:
            prev_road = _validate_road_index("prev_road", prev_road, cap.size)
            if prev_road.shape != road.shape:
                raise ConfigError(f"prev_road shape {prev_road.shape} differs from road shape {road.shape}")
        elif scheme == "dl":
            raise ConfigError("prev_road is required for the 'dl' scheme")
    else:
        cap = np.asarray(capacity, dtype=np.float64)
        wts = np.asarray(weight, dtype=np.float64)
        road = np.asarray(road, dtype=np.int64)
    m = cap.size
    if k is None:
        counts = occupancy(road, m)
    else:
        given = np.asarray(k)
        counts = np.rint(given).astype(np.int64)
        if validate:
            if given.shape != road.shape[:-1] + (m,):
                raise ConfigError(f"k must have shape {road.shape[:-1] + (m,)}, got {given.shape}")
            if not np.array_equal(counts, given):
                raise ConfigError("k must hold whole vehicle counts")
            if not np.array_equal(counts, occupancy(road, m)):
                raise ConfigError(f"k = {given.tolist()} does not count the drivers' roads (road)")
    prev = road if prev_road is None else np.asarray(prev_road, dtype=np.int64)
    if tables is None:
        tables = reward_tables(int(counts.max(initial=0)), cap, wts)
    utility, share = tables
    if validate and (utility.shape != share.shape or utility.shape[0] != m or utility.shape[1] < counts.max(initial=0) + 2):
        raise ConfigError(f"tables of shape {utility.shape} do not cover {m} roads and counts up to {counts.max(initial=0)}")
    code = SCHEME_CODES[scheme]
    rows = [
        driver_rewards(code, r, p, c, utility, share)
        for r, p, c in zip(road.reshape(-1, road.shape[-1]), prev.reshape(-1, road.shape[-1]), counts.reshape(-1, m))
    ]
    return np.stack(rows).reshape(road.shape) if rows else np.zeros(road.shape)


def step_rewards(
    scheme: str,
    road: ArrayLike,
    prev_road: ArrayLike | None,
    capacity: Sequence[float] | ArrayLike,
    weight: Sequence[float] | ArrayLike,
    *,
    step: int,
    horizon: int,
    k: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Rewards at decision step ``step`` of an episode of ``horizon`` steps.

    The seed's traffic problem pays the system reward only at the last step
    (Sec. 5), so every scheme, counterfactual ones included, yields 0 before it:
    a counterfactual of a zero reward is zero. A single-step problem is
    ``horizon=1``, whose one step is the last.

    Args:
        scheme, road, prev_road, capacity, weight, k: as :func:`agent_rewards`.
        step: 0-based index of the step whose move produced ``road``.
        horizon: number of decision steps ``T >= 1``.

    Returns:
        Shape ``(..., n)``.
    """
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ConfigError(f"horizon must be an integer >= 1, got {horizon!r}")
    if isinstance(step, bool) or not isinstance(step, (int, np.integer)) or not 0 <= step < horizon:
        raise ConfigError(f"step must be an integer in [0, {horizon}), got {step!r}")
    rewards = agent_rewards(scheme, road, prev_road, capacity, weight, k=k)  # validates at every step
    return rewards if step == horizon - 1 else np.zeros_like(rewards)


# --------------------------------------------------------------------------- user-defined schemes

#: A reward scheme as a function, with the contract of :func:`driver_rewards` minus the code:
#: ``fn(road, prev_road, k, utility, share) -> rewards`` where ``road``/``prev_road`` are the
#: drivers' roads at and one step before the rewarded step (int64, shape ``(n,)``), ``k`` the
#: occupancy (int64, shape ``(m,)``), ``utility[j, x] = f_j(x)`` and ``share[j, x] = f_j(x) / x``
#: the tables of :func:`reward_tables` (shape ``(m, n + 2)``); it returns float64 rewards of shape
#: ``(n,)``. It must be pure: the learners call it once per episode and trial.
RewardFunction = Callable[
    [NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]],
    NDArray[np.float64],
]


def scheme_function(scheme: str) -> RewardFunction:
    """A built-in scheme as a :data:`RewardFunction` (``driver_rewards`` with its code bound)."""
    code = SCHEME_CODES[_validate_scheme(scheme)]

    def rewards(road, prev_road, k, utility, share):
        return driver_rewards(code, road, prev_road, k, utility, share)

    rewards.__name__ = rewards.__qualname__ = scheme
    return rewards


#: The counterfactual roads of :func:`dl_counterfactual`: what "the state action 0 would have
#: reached" (seed eq. 10) is taken to be.
DL_COUNTERFACTUALS: Final[tuple[str, ...]] = ("previous", "road")


def dl_counterfactual(kind: str = "previous", road: int = 0) -> RewardFunction:
    """The ``dl`` reward of seed eq. 10 with an explicit counterfactual road ``cl``.

    ``dl_i = G(k) - G(k - e_j + e_cl)``: the driver is moved from its road ``j``
    to ``cl`` (0 if ``j == cl``). Which road ``cl`` is, is a modelling choice the
    seed leaves open in the single-step problem:

    * ``"previous"``: the road one step earlier. In the multi-step problem that
      is where action 0 (stay) leads, the seed's Sec. 5.1 reading and the
      built-in ``dl`` scheme. In the single-step problem (``T = 1``) it is the
      driver's random start road, which the learner never observes.
    * ``"road"``: the fixed road ``road`` for every driver. ``road = 0`` is the
      literal single-step eq. 10: action ``a`` picks road ``a``, so action 0 is road 0.

    The formula is the built-in scheme's (``driver_rewards`` with the ``dl`` code);
    only the road handed to it as "previous" changes.

    Args:
        kind: one of :data:`DL_COUNTERFACTUALS`.
        road: the fixed counterfactual road for ``kind = "road"``, ``>= 0`` (checked
            against the road count when called).

    Returns:
        A :data:`RewardFunction` named ``dl`` (previous) or ``dl_road<road>``.
    """
    if kind not in DL_COUNTERFACTUALS:
        raise ConfigError(f"kind must be one of {', '.join(DL_COUNTERFACTUALS)}; got {kind!r}")
    if kind == "previous":
        return scheme_function("dl")
    if isinstance(road, bool) or not isinstance(road, (int, np.integer)) or road < 0:
        raise ConfigError(f"road must be an integer >= 0, got {road!r}")
    code, fixed = SCHEME_CODES["dl"], int(road)

    def rewards(driver_road, prev_road, k, utility, share):
        if fixed >= k.shape[0]:
            raise ConfigError(f"road must be below the {k.shape[0]} roads, got {fixed}")
        return driver_rewards(code, driver_road, np.full_like(driver_road, fixed), k, utility, share)

    rewards.__name__ = rewards.__qualname__ = f"dl_road{fixed}"
    return rewards


def resolve_reward(reward: str | RewardFunction) -> tuple[str, RewardFunction]:
    """``(name, function)`` of a scheme name or a user-defined :data:`RewardFunction`.

    A user function is wrapped so that its output is checked: float rewards of shape ``(n,)``.

    Raises:
        ConfigError: an unknown name, something that is neither a name nor callable, or
            (when called) a function returning the wrong shape.
    """
    if isinstance(reward, str):
        return reward, scheme_function(reward)
    if not callable(reward):
        raise ConfigError(f"reward must be a scheme name ({', '.join(SCHEMES)}) or a function, got {reward!r}")
    name = getattr(reward, "__name__", type(reward).__name__)

    def checked(road, prev_road, k, utility, share):
        out = np.asarray(reward(road, prev_road, k, utility, share), dtype=np.float64)
        if out.shape != road.shape:
            raise ConfigError(f"reward function {name!r} returned shape {out.shape}, expected {road.shape}")
        return out

    checked.__name__ = checked.__qualname__ = name
    return name, checked


# --------------------------------------------------------------------------- the grid world's token rewards
#
# The seed's grid world (Sec. 4, eq. 11) pays for tokens: each square holds a
# token of value V_x in [0, 1], and only its first observation in an episode
# pays. The model (quicr_traffic.gridworld) tracks what is still unobserved as
# ``remaining[x]`` (V_x, or 0.0 once observed), so four of the five schemes below
# are functions of one step's outcome only (``quicr_episode`` also reads one int
# per square, ``sole``, below). Like ``driver_rewards`` they use only indexing,
# loops and ``np.where``: numpy runs them vectorised over agents and the grid
# kernel (quicr_traffic._grid_kernels) compiles these very functions.
#
# ``quicr``'s and ``dl``'s counterfactuals act on the current step only; the
# observation history stays the factual one (the absorbing state observes
# nothing, so removing agent i at step t cannot change which tokens were
# observed before t). ``quicr_episode`` is the other reading of the seed's
# r_t(s_t - s_{t,i} + c): agent i in the absorbing state for the whole episode,
# so the counterfactual's token history is the other agents' alone (below).
#
# How a first observation pays is the model's ``[grid] token_pay`` (the
# ``per_agent`` argument below). By default (``once``, this project's reading of
# "rewards are only received on the first observation of the token") a token
# pays its value once, however many agents observe it at that step:
#
#   global  r_t = sum of remaining[x] over the distinct occupied squares x
#   local   remaining[x_i]: the token the agent itself observes, in full,
#           even when other agents observe the same token at the same step
#   quicr   r_t - r_t(agent i in the absorbing state)
#           = remaining[x_i] if agent i is alone on x_i, else 0
#   dl      r_t - r_t(agent i on c_i), c_i the square "action 0" (move right)
#           would have reached from its previous square
#           = [quicr term] - remaining[c_i] * (nobody is on c_i), or 0 if c_i == x_i
#
# Consequence: two agents entering an unobserved token's square at the same
# step pay it once in r_t, twice under local, and zero times under quicr
# (each one's removal leaves the token observed by the other).
#
# ``per_agent`` is eq. 11 read literally, r_t = sum_i sum_j V_j I(s_{t,i} = L_j):
# a token first observed at step t pays its value once per agent on it then, so
#
#   global  r_t = sum of count[x] * remaining[x] over the occupied squares x
#   local   remaining[x_i], as above
#   quicr   remaining[x_i]: removing agent i removes exactly its own term, so
#           QUICR's reward is local Q's
#   dl      remaining[x_i] - remaining[c_i], or 0 if c_i == x_i
#
# ``quicr_episode``: r_t(s_t) - r_t^{-i}, where r_t^{-i} is the step-t system
# reward of the world in which agent i observed nothing at any step. Summed over
# an episode it is G - G_{-i}, the episode's difference reward. The two worlds
# differ only on the tokens that i alone first observed: in the other world such
# a token is first observed at the first later step at which another agent
# stands on it, by the agents there then (or never). So agent i gets
#
#   at step t   quicr's reward (above, under either pay), and
#   minus       V_x for each token x it alone first observed before t that
#               another agent stands on at t for the first time since; with
#               ``per_agent``, V_x times the number of those agents (each of
#               them would have been paid it then)
#
# O(n) per step with one int per square of state, ``sole[x]``: the agent that
# alone first observed x while no other agent has stood on it since, else -1
# (unobserved, first observed by several at once, or charged already).
# :func:`track_sole_observers` is the one place that state changes.


def token_step_value(occupied, remaining, count, per_agent):
    """``r_t``: the value of the tokens first observed at this step.

    Args:
        occupied: the distinct squares occupied after the step, int64, shape
            ``(o,)``, in order of their first agent (the sum runs in this order).
        remaining: value of each square's token if still unobserved before this
            step, else 0.0, float64, shape ``(S,)``.
        count: agents on each square after the step, int64, shape ``(S,)`` (read
            only with ``per_agent``).
        per_agent: eq. 11 read literally: a token pays once per agent on it
            (``[grid] token_pay = "per_agent"``); false, once (the default).
    """
    total = 0.0
    for j in range(occupied.shape[0]):
        if per_agent:
            total += count[occupied[j]] * remaining[occupied[j]]
        else:
            total += remaining[occupied[j]]
    return total


def token_rewards(code, square, counterfactual, count, occupied, remaining, per_agent, sole, values):
    """Rewards of one step's agents in the token grid world, in O(n).

    Args:
        code: ``SCHEME_CODES`` of one of :data:`GRID_SCHEMES`.
        square: each agent's square after the step, int64, shape ``(n,)``.
        counterfactual: the square action 0 would have reached from the agent's
            previous square (read by ``dl`` only), int64, shape ``(n,)``.
        count: agents on each square after the step, int64, shape ``(S,)``.
        occupied: distinct occupied squares, as :func:`token_step_value`.
        remaining: as :func:`token_step_value`.
        per_agent: as :func:`token_step_value`.
        sole: the sole first observer of each square's token with no other
            agent on it since, else -1, as of the step before, int64, shape
            ``(S,)`` (:func:`track_sole_observers`; read by ``quicr_episode`` only).
        values: the token values ``V_x``, float64, shape ``(S,)`` (read by
            ``quicr_episode`` only).

    Returns:
        float64 rewards, shape ``(n,)``.
    """
    if code == 0:  # global
        return np.full(square.shape[0], token_step_value(occupied, remaining, count, per_agent))
    own = remaining[square]
    if code == 1:  # local
        return own
    if per_agent:
        # Every agent on a token is paid, so removing agent i loses its own term and no other.
        leave = own
    else:
        # Removing agent i loses its token only if nobody else observes it too.
        leave = np.where(count[square] == 1, own, 0.0)
    if code == 2:  # quicr
        return leave
    if code == 5:  # quicr_episode: quicr's reward, less what the world without agent k pays others now
        out = leave.copy()
        for j in range(occupied.shape[0]):
            x = occupied[j]
            k = sole[x]
            if k >= 0:
                others = count[x] - (1 if square[k] == x else 0)
                if others > 0:
                    out[k] -= values[x] * others if per_agent else values[x]
        return out
    if per_agent:
        # dl: agent i on c_i instead would be paid that token whoever else is there.
        join = remaining[counterfactual]
    else:
        # dl: agent i on c_i instead gains that token only if nobody is there.
        join = np.where(count[counterfactual] == 0, remaining[counterfactual], 0.0)
    return np.where(counterfactual == square, 0.0, leave - join)


def track_sole_observers(sole, square, count, occupied, remaining):
    """Advance ``quicr_episode``'s per-token state by one step, in place, in O(n).

    Call it after :func:`token_rewards` and before the step's tokens are marked
    observed. A token whose sole first observer another agent now stands beside
    (or in place of) has been charged and settles to -1; a token first observed
    at this step by one agent alone records that agent.

    Args:
        sole: as :func:`token_rewards`, shape ``(S,)``; updated in place.
        square, count, occupied, remaining: this step's, as :func:`token_rewards`.
    """
    for j in range(occupied.shape[0]):
        x = occupied[j]
        k = sole[x]
        if k >= 0 and count[x] - (1 if square[k] == x else 0) > 0:
            sole[x] = -1
    for i in range(square.shape[0]):
        x = square[i]
        if count[x] == 1 and remaining[x] > 0:
            sole[x] = i
