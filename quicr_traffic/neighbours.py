"""A lane model that knows its neighbours: lane speed as a function of its own and its neighbours' counts.

On a real multi-lane road the lanes are coupled. Under SUMO's LC2013 rule against
overtaking on the right (``[sumo] overtake_right = false``), a lane cannot run much
faster than a slower lane to its left, so a per-lane table ``v̂_j(k_j)`` is wrong exactly
where one lane empties and its neighbour fills (``docs/sumo-freeway-design.md``). This
module holds the part that needs no SUMO: a speed model

    ``v̂_j(k) = v̂_j(k_{j-r}, …, k_j, …, k_{j+r})``,   ``r`` the coupling's reach in lanes,

fitted to measured ``(allocation, lane speeds)`` samples, and everything the study reads
from it: the system utility ``G(k) = Σ_j w_j k_j v̂_j(k)``, every reward scheme's
counterfactual (:func:`neighbour_rewards`, through the reward layer's
:func:`~quicr_traffic.rewards.counterfactual_rewards`), the exact optimum (a chain
dynamic programme for ``r <= 1``, :func:`chain_optimum`) and the selfish game's
equilibrium (:func:`selfish_equilibrium`, each driver maximising its own lane's speed).

The fit is a **local-linear Gaussian-kernel regression** per lane on the counts of lanes
``j - r .. j + r``: at each query, a weighted least-squares plane through the samples,
weighted by ``exp(-|x_i - x|^2 / 2h^2)``. It assumes only that speed varies smoothly with
the counts; the bandwidth ``h`` (vehicles) and the reach ``r`` are chosen by
leave-one-allocation-out cross-validation (:func:`choose_fit`), never by hand. Predictions
are clipped to ``[0, fastest measured speed of the lane]``, so an allocation outside the
measured region cannot be credited with speeds SUMO never produced.

Shapes: an allocation is int64 ``(m,)``, a batch ``(b, m)``; speeds are m/s.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quicr_traffic.calibration import read_table_csv, table_file_key
from quicr_traffic.errors import ConfigError
from quicr_traffic.rewards import counterfactual_rewards, flow_utility

#: Bandwidths (vehicles) and reaches (lanes) the cross-validation chooses from.
BANDWIDTHS: Final[tuple[float, ...]] = (0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0)
REACHES: Final[tuple[int, ...]] = (0, 1, 2)
#: The driver count :data:`BANDWIDTHS` were set for (``sumo_freeway``'s 50).
BANDWIDTH_DRIVERS: Final = 50
#: Ridge on the local plane's slopes, relative to the kernel mass: keeps the plane defined
#: where the samples around a query are collinear (e.g. all with the same total).
_RIDGE: Final = 1e-3
#: Queries evaluated per block (memory: block x samples x (features + 1) floats).
_BLOCK: Final = 2048
#: Queries of at most this many allocations are remembered per lane. The rewards ask a few
#: allocations per episode, and learners revisit the same ones; big batches (the optimum's
#: programme, cross-validation) would only fill memory.
_MEMO_BATCH: Final = 64


@dataclass(frozen=True, eq=False)
class NeighbourSpeeds:
    """Lane speeds fitted to measured samples, as a function of neighbouring counts.

    Attributes:
        counts: each sample's allocation, int64 ``(s, m)``.
        speeds: each sample's measured mean lane speed, m/s, ``(s, m)``; NaN where the lane was empty.
        reach: lanes on each side whose counts enter a lane's speed, >= 0.
        bandwidth: the kernel's standard deviation, vehicles, > 0.
    """

    counts: NDArray[np.int64]
    speeds: NDArray[np.float64]
    reach: int
    bandwidth: float
    _lane_samples: tuple = field(init=False, repr=False)
    _memo: tuple = field(init=False, repr=False, compare=False)
    digest: str = field(init=False)
    """A hash of the samples and settings: equal models have equal digests (the cache key)."""

    def __post_init__(self) -> None:
        counts = np.asarray(self.counts)
        speeds = np.asarray(self.speeds, dtype=np.float64)
        if counts.ndim != 2 or counts.shape[0] < 1 or counts.shape[1] < 1:
            raise ConfigError(f"counts must have shape (samples, lanes), got {counts.shape}")
        if speeds.shape != counts.shape:
            raise ConfigError(f"speeds must have the shape of counts {counts.shape}, got {speeds.shape}")
        if not np.issubdtype(counts.dtype, np.integer) or (counts < 0).any():
            raise ConfigError("counts must hold whole numbers >= 0")
        occupied = counts > 0
        if not np.all(np.isfinite(speeds[occupied])) or (speeds[occupied] < 0).any():
            raise ConfigError("speeds must be finite and >= 0 on every occupied lane")
        if isinstance(self.reach, bool) or not isinstance(self.reach, (int, np.integer)) or self.reach < 0:
            raise ConfigError(f"reach must be an integer >= 0, got {self.reach!r}")
        if not (isinstance(self.bandwidth, (int, float)) and np.isfinite(self.bandwidth) and self.bandwidth > 0):
            raise ConfigError(f"bandwidth must be a number > 0, got {self.bandwidth!r}")
        for j in range(counts.shape[1]):
            if not occupied[:, j].any():
                raise ConfigError(f"lane {j} has no sample with a vehicle on it")
        counts = counts.astype(np.int64)
        speeds = np.where(occupied, speeds, np.nan)
        for a in (counts, speeds):
            a.setflags(write=False)
        object.__setattr__(self, "counts", counts)
        object.__setattr__(self, "speeds", speeds)
        object.__setattr__(self, "reach", int(self.reach))
        object.__setattr__(self, "bandwidth", float(self.bandwidth))
        # Each lane's samples with a vehicle on it, read by every query (the rewards' hot path).
        object.__setattr__(self, "_lane_samples", tuple(
            (occupied[:, j], counts[occupied[:, j], slice(*self.window(j))].astype(np.float64), speeds[occupied[:, j], j])
            for j in range(counts.shape[1])))
        # Each lane's remembered speeds by window counts: a cache of a pure function, so the
        # frozen model's answers never depend on what was asked before.
        object.__setattr__(self, "_memo", tuple({} for _ in range(counts.shape[1])))
        h = hashlib.sha256(counts.tobytes() + np.nan_to_num(speeds, nan=-1.0).tobytes())
        h.update(f"{self.reach} {self.bandwidth!r}".encode())
        object.__setattr__(self, "digest", h.hexdigest()[:16])

    def __hash__(self) -> int:
        return hash(self.digest)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, NeighbourSpeeds) and other.digest == self.digest

    @property
    def lanes(self) -> int:
        """Number of lanes ``m``."""
        return self.counts.shape[1]

    def window(self, lane: int) -> tuple[int, int]:
        """The lanes ``[lo, hi)`` whose counts enter ``lane``'s speed."""
        return max(0, lane - self.reach), min(self.lanes, lane + self.reach + 1)

    def lane_speed(self, lane: int, features: ArrayLike, *, exclude: NDArray[np.bool_] | None = None) -> NDArray[np.float64]:
        """``v̂_lane`` at the counts of its window.

        Args:
            lane: the lane ``j``.
            features: counts of lanes ``window(j)``, shape ``(b, hi - lo)``.
            exclude: samples to leave out of each query's fit, bool ``(b, s)`` (cross-validation).

        Returns:
            Speeds, m/s, shape ``(b,)``.
        """
        lo, hi = self.window(lane)
        x = np.atleast_2d(np.asarray(features, dtype=np.float64))
        if x.shape[1] != hi - lo:
            raise ValueError(f"lane {lane} reads {hi - lo} counts, got features of shape {x.shape}")
        usable, samples, y = self._lane_samples[lane]
        top = float(y.max())
        out = np.empty(x.shape[0])
        d = hi - lo
        ridge = np.diag([0.0] + [1.0] * d)
        for start in range(0, x.shape[0], _BLOCK):
            q = x[start:start + _BLOCK]
            diff = samples[None, :, :] - q[:, None, :]                                  # (b, s, d)
            w = np.exp(-0.5 * np.sum(diff * diff, axis=2) / self.bandwidth ** 2)       # (b, s)
            if exclude is not None:
                w = np.where(exclude[start:start + _BLOCK][:, usable], 0.0, w)
            z = np.concatenate([np.ones(diff.shape[:2] + (1,)), diff], axis=2)          # (b, s, d + 1)
            zw = z * w[:, :, None]
            a = np.einsum("bsi,bsj->bij", zw, z) + _RIDGE * w.sum(axis=1)[:, None, None] * ridge
            rhs = np.einsum("bsi,s->bi", zw, y)
            mass = w.sum(axis=1)
            ok = mass > 1e-12
            fit = np.full(q.shape[0], np.nan)
            if ok.any():
                fit[ok] = np.linalg.solve(a[ok], rhs[ok][:, :, None])[:, 0, 0]
            # No sample within reach of the kernel: the nearest samples' mean (a constant extrapolation).
            if (~ok).any():
                dist = np.sum(diff[~ok] ** 2, axis=2)
                nearest = dist <= dist.min(axis=1, keepdims=True)
                fit[~ok] = (nearest * y).sum(axis=1) / nearest.sum(axis=1)
            out[start:start + _BLOCK] = np.clip(fit, 0.0, top)
        return out

    def speed(self, k: ArrayLike) -> NDArray[np.float64]:
        """Every lane's ``v̂_j(k)`` for allocations ``k``, shape ``(b, m)`` (or ``(m,)``), m/s."""
        counts = np.asarray(k, dtype=np.int64)
        batch = np.atleast_2d(counts)
        if batch.shape[-1] != self.lanes:
            raise ValueError(f"allocations must have {self.lanes} lanes, got shape {counts.shape}")
        if batch.shape[0] > _MEMO_BATCH:
            out = np.column_stack([self.lane_speed(j, batch[:, slice(*self.window(j))]) for j in range(self.lanes)])
        else:
            out = np.column_stack([self._remembered_speed(j, batch[:, slice(*self.window(j))])
                                   for j in range(self.lanes)])
        return out if counts.ndim == 2 else out[0]

    def _remembered_speed(self, lane: int, features: NDArray[np.int64]) -> NDArray[np.float64]:
        """``lane_speed`` for a few allocations, each window's answer computed once."""
        memo = self._memo[lane]
        keys = [row.tobytes() for row in features]
        missing = {key: i for i, key in enumerate(keys) if key not in memo}
        if missing:
            fresh = self.lane_speed(lane, features[list(missing.values())])
            memo.update(zip(missing, fresh.tolist()))
        return np.array([memo[key] for key in keys])

    def terms(self, k: ArrayLike, weight: ArrayLike) -> NDArray[np.float64]:
        """Each lane's term ``w_j k_j v̂_j(k)``, shape of ``k``."""
        counts = np.asarray(k, dtype=np.int64)
        return flow_utility(counts, self.speed(counts), np.asarray(weight, dtype=np.float64))

    def utility(self, k: ArrayLike, weight: ArrayLike) -> NDArray[np.float64]:
        """``G(k) = Σ_j w_j k_j v̂_j(k)``, shape ``k.shape[:-1]``."""
        return self.terms(k, weight).sum(axis=-1)


# --------------------------------------------------------------------------- fitting


def allocation_groups(counts: NDArray[np.int64]) -> NDArray[np.int64]:
    """A group id per sample: samples of one allocation (several seeds) share it."""
    _, groups = np.unique(counts, axis=0, return_inverse=True)
    return groups.reshape(-1)


def cross_validated_error(counts: ArrayLike, speeds: ArrayLike, reach: int, bandwidth: float) -> float:
    """Root-mean-square error of each occupied lane's speed predicted without its allocation's samples, m/s."""
    model = NeighbourSpeeds(np.asarray(counts), np.asarray(speeds), reach, bandwidth)
    groups = allocation_groups(model.counts)
    errors = []
    for j in range(model.lanes):
        usable = model.counts[:, j] > 0
        lo, hi = model.window(j)
        exclude = groups[usable][:, None] == groups[None, :]
        predicted = model.lane_speed(j, model.counts[usable, lo:hi], exclude=exclude)
        errors.append(predicted - model.speeds[usable, j])
    return float(np.sqrt(np.mean(np.concatenate(errors) ** 2)))


@dataclass(frozen=True)
class FitChoice:
    """The cross-validation's choice and its table.

    Attributes:
        reach: the chosen reach.
        bandwidth: the chosen bandwidth.
        errors: ``(reach, bandwidth) -> cross-validated RMSE`` (m/s) of every candidate.
    """

    reach: int
    bandwidth: float
    errors: dict[tuple[int, float], float]


def bandwidths_for(drivers: int) -> tuple[float, ...]:
    """The candidate bandwidths (vehicles) for a ring of ``drivers``: :data:`BANDWIDTHS`, scaled by
    ``drivers / 50`` above 50 drivers.

    A calibration measures a few hundred allocations whatever the count, so at ten times the
    drivers its samples lie about ten times further apart in counts, and a kernel of a few
    vehicles would see one sample at a time.
    """
    scale = max(1.0, drivers / BANDWIDTH_DRIVERS)
    return tuple(h * scale for h in BANDWIDTHS)


def choose_fit(counts: ArrayLike, speeds: ArrayLike, *, reaches: tuple[int, ...] = REACHES,
               bandwidths: tuple[float, ...] = BANDWIDTHS) -> FitChoice:
    """The reach and bandwidth with the smallest leave-one-allocation-out error.

    A wider reach is taken only if it lowers the error by more than 2 % of the narrower
    one's: how far the coupling reaches is a measured answer, and a reach that does not
    help is not one.
    """
    lanes = np.asarray(counts).shape[1]
    errors = {(r, h): cross_validated_error(counts, speeds, r, h)
              for r in reaches if r == 0 or r < lanes for h in bandwidths}
    best: tuple[int, float] | None = None
    for r in sorted({r for r, _ in errors}):
        h = min((h for rr, h in errors if rr == r), key=lambda h: errors[(r, h)])
        if best is None or errors[(r, h)] < 0.98 * errors[best]:
            best = (r, h)
    assert best is not None
    return FitChoice(reach=best[0], bandwidth=best[1], errors=errors)


# --------------------------------------------------------------------------- the study's functions


def neighbour_rewards(code: int, road: ArrayLike, prev_road: ArrayLike, k: ArrayLike, model: NeighbourSpeeds,
                      weight: ArrayLike) -> NDArray[np.float64]:
    """Rewards of one trial's drivers on the neighbour-aware model.

    The same differences as every other source of utilities
    (:func:`~quicr_traffic.rewards.counterfactual_rewards`): ``G(k)``, the lanes' terms, the
    drivers' own ``w_j v̂_j(k)``, ``G(k - e_j)`` for each occupied lane and ``G(k - e_j + e_p)``
    for each lane pair a driver moved between. Only the lanes within the reach of ``j`` (and
    ``p``) change, but the whole ``G`` is evaluated: ``m`` is small.

    Args:
        code: ``SCHEME_CODES[scheme]``.
        road, prev_road: each driver's lane at the rewarded step and one step earlier, ``(n,)``.
        k: lane counts at the rewarded step, ``(m,)``.
        model: the fitted speeds.
        weight: ``w_j``, ``(m,)`` (ones for the throughput objective).

    Returns:
        float64 rewards, shape ``(n,)``.
    """
    road = np.asarray(road, dtype=np.int64)
    prev_road = np.asarray(prev_road, dtype=np.int64)
    k = np.asarray(k, dtype=np.int64)
    weight = np.asarray(weight, dtype=np.float64)
    m = k.shape[0]
    queries = [k]
    removed_at, moved_at = {}, {}
    if code == 2:
        for j in np.unique(road).tolist():
            removed_at[j] = len(queries)
            queries.append(k - np.eye(m, dtype=np.int64)[j])
    elif code == 3:
        for j, p in sorted({(int(a), int(b)) for a, b in zip(road, prev_road) if a != b}):
            moved_at[(j, p)] = len(queries)
            queries.append(k - np.eye(m, dtype=np.int64)[j] + np.eye(m, dtype=np.int64)[p])
    batch = np.stack(queries)
    speeds = model.speed(batch)
    terms = flow_utility(batch, speeds, weight)
    g = terms.sum(axis=1)
    removed = np.full(m, np.nan)
    for j, i in removed_at.items():
        removed[j] = g[i]
    moved = np.full((m, m), np.nan)
    for (j, p), i in moved_at.items():
        moved[j, p] = g[i]
    own = flow_utility(1, speeds[0], weight)[road]  # a driver's own term: its lane's weighted speed
    return counterfactual_rewards(code, road, prev_road, float(g[0]), terms[0], own, removed, moved)


class NeighbourRewardFunction:
    """:func:`neighbour_rewards` as a learner's reward function (the signature of
    :data:`~quicr_traffic.rewards.RewardFunction`; the per-lane tables it is passed are unused).

    Args:
        model: the fitted speeds.
        code: ``SCHEME_CODES[scheme]``.
        weight: ``w_j``, ``(m,)``.
    """

    def __init__(self, model: NeighbourSpeeds, code: int, weight: ArrayLike) -> None:
        self.model, self.code, self.weight = model, int(code), np.asarray(weight, dtype=np.float64)

    def __call__(self, road, prev_road, k, utility=None, share=None) -> NDArray[np.float64]:
        return neighbour_rewards(self.code, road, prev_road, k, self.model, self.weight)


@dataclass(frozen=True)
class NeighbourOptimum:
    """The best allocation of ``n`` drivers on the model.

    Attributes:
        value: its ``G``.
        occupancy: the allocation, int64 ``(m,)``, sums to ``n``.
    """

    value: float
    occupancy: NDArray[np.int64]


def compositions(drivers: int, lanes: int) -> NDArray[np.int64]:
    """Every allocation of ``drivers`` to ``lanes`` lanes, int64 ``(C(n + m - 1, m - 1), m)``."""
    if lanes == 1:
        return np.array([[drivers]], dtype=np.int64)
    rows = [(*rest, drivers - sum(rest)) for rest in itertools.product(range(drivers + 1), repeat=lanes - 1)
            if sum(rest) <= drivers]
    return np.array(rows, dtype=np.int64)


def brute_force_optimum(model: NeighbourSpeeds, drivers: int, weight: ArrayLike) -> NeighbourOptimum:
    """The optimum by evaluating every allocation (exact for any reach; ``O(n^(m-1))``)."""
    every = compositions(drivers, model.lanes)
    g = model.utility(every, weight)
    best = int(np.argmax(g))
    return NeighbourOptimum(float(g[best]), every[best])


def chain_optimum(model: NeighbourSpeeds, drivers: int, weight: ArrayLike) -> NeighbourOptimum:
    """The exact optimum of a chain-coupled model (reach <= 1) by dynamic programming.

    Lane ``j``'s term ``t_j(k_{j-1}, k_j, k_{j+1})`` depends on three consecutive counts, so
    the programme runs over the lanes with the state ``(drivers placed, k_{j-1}, k_j)`` and
    adds ``t_j`` when ``k_{j+1}`` is chosen: ``O(m n^4)`` time, ``O(m n^3)`` memory.

    Raises:
        ConfigError: a reach above 1 (use :func:`brute_force_optimum`).
    """
    if model.reach > 1:
        raise ConfigError(f"chain_optimum needs reach <= 1, the model has reach {model.reach}")
    n, m = int(drivers), model.lanes
    weight = np.asarray(weight, dtype=np.float64)
    if m == 1:
        k = np.array([n], dtype=np.int64)
        return NeighbourOptimum(float(model.utility(k, weight)), k)
    grid = np.arange(n + 1)
    a, b, c = np.meshgrid(grid, grid, grid, indexing="ij")
    inside = a + b + c <= n
    term = []  # t_j[a, b, c] with a = k_{j-1}, b = k_j, c = k_{j+1} (-inf outside the simplex)
    for j in range(m):
        lo, hi = model.window(j)
        cols = [x for x, lane in zip((a, b, c), (j - 1, j, j + 1)) if lo <= lane < hi]
        t = np.full(a.shape, -np.inf)
        t[inside] = weight[j] * b[inside] * model.lane_speed(j, np.column_stack([x[inside] for x in cols]))
        term.append(t)
    # value[u, a, b]: best sum of terms 0..j-1 with u drivers on lanes 0..j, k_{j-1} = a, k_j = b.
    value = np.full((n + 1, n + 1, n + 1), -np.inf)
    value[grid, 0, grid] = 0.0
    choice = []
    for j in range(m - 1):
        new = np.full_like(value, -np.inf)
        arg = np.zeros(value.shape, dtype=np.int64)
        for cc in range(n + 1):
            cand = value + term[j][None, :, :, cc]                 # (u, a, b)
            best_a = np.argmax(cand, axis=1)                        # (u, b)
            best = np.take_along_axis(cand, best_a[:, None, :], axis=1)[:, 0, :]
            u = np.arange(n + 1 - cc)
            new[u + cc, :, cc] = best[u, :]
            arg[u + cc, :, cc] = best_a[u, :]
        value = new
        choice.append(arg)
    final = value[n] + term[m - 1][:, :, 0]                         # (a, b)
    a_end, b_end = np.unravel_index(int(np.argmax(final)), final.shape)
    k = np.zeros(m, dtype=np.int64)
    k[m - 1], k[m - 2] = b_end, a_end
    u = n
    for j in range(m - 2, 0, -1):
        prev = choice[j][u, k[j], k[j + 1]]
        u -= k[j + 1]
        k[j - 1] = prev
    return NeighbourOptimum(float(model.utility(k, weight)), k)


def neighbour_optimum(model: NeighbourSpeeds, drivers: int, weight: ArrayLike) -> NeighbourOptimum:
    """The exact optimum: every allocation on up to 3 lanes, else the chain programme (reach <= 1).

    On 3 lanes there are only ``C(n + 2, 2)`` allocations (1,326 at 50 drivers), fewer model
    evaluations than the programme's ``(n + 1)^3`` lane terms (measured: 47 s for the programme
    against under a second at 50 drivers, 2,025 samples); both are exact.

    Raises:
        ConfigError: a reach above 1 on more than 3 lanes (no exact method of feasible cost).
    """
    if model.lanes <= 3:
        return brute_force_optimum(model, drivers, weight)
    if model.reach <= 1:
        return chain_optimum(model, drivers, weight)
    raise ConfigError(f"no exact optimum for reach {model.reach} on {model.lanes} lanes")


def selfish_equilibrium(model: NeighbourSpeeds, start: ArrayLike, weight: ArrayLike | None = None, *,
                        tol: float = 1e-9, max_moves: int = 100_000) -> NDArray[np.int64]:
    """Best-response dynamics of the selfish game from ``start``: each driver maximises its own payoff.

    A driver's payoff is its lane's ``w_j v̂_j(k)`` (``weight=None``: its speed). At each
    step the one move with the largest gain ``w_p v̂_p(k - e_j + e_p) - w_j v̂_j(k)`` is made
    (ties: lowest ``(j, p)``), until no move gains more than ``tol``: a pure Nash
    equilibrium of the model.

    Raises:
        ConfigError: no equilibrium within ``max_moves`` moves (a cycle).
    """
    k = np.asarray(start, dtype=np.int64).copy()
    m = model.lanes
    w = np.ones(m) if weight is None else np.asarray(weight, dtype=np.float64)
    pairs = [(j, p) for j in range(m) for p in range(m) if j != p]
    eye = np.eye(m, dtype=np.int64)
    for _ in range(max_moves):
        now = w * model.speed(k)
        options = [(j, p) for j, p in pairs if k[j] > 0]
        if not options:
            return k
        after = model.speed(np.stack([k - eye[j] + eye[p] for j, p in options]))
        gains = np.array([w[p] * after[i, p] - now[j] for i, (j, p) in enumerate(options)])
        best = int(np.argmax(gains))
        if gains[best] <= tol:
            return k
        j, p = options[best]
        k = k - eye[j] + eye[p]
    raise ConfigError(f"best-response dynamics from {np.asarray(start).tolist()} found no equilibrium "
                      f"within {max_moves} moves")


# --------------------------------------------------------------------------- the table file

#: Provenance columns of a neighbour calibration file (one value each), beside ``count_j``/``speed_j``.
PROVENANCE: Final[tuple[str, ...]] = (
    "drivers", "reach", "bandwidth", "sumo_version", "network", "network_digest", "seeds", "horizon",
    "decision_interval", "step_length", "imperfection", "overtake_right",
)


@dataclass(frozen=True, eq=False)
class NeighbourTable:
    """A neighbour calibration file (``quicr-traffic calibrate --neighbours``) and its model.

    Attributes:
        path: the file.
        model: the fitted speeds, rebuilt from the file's samples, reach and bandwidth.
        drivers: the driver count it was measured for.
        provenance: every :data:`PROVENANCE` column's value.
    """

    path: Path
    model: NeighbourSpeeds
    drivers: int
    provenance: dict

    def check(self, lanes: int, drivers: tuple[int, ...], digest: str, timing: tuple[int, float, float],
              imperfection: float, overtake_right: bool) -> None:
        """Check the table against a SUMO scenario.

        Raises:
            ConfigError: one line naming what does not match.
        """
        where = f"neighbour calibration {str(self.path)!r}"
        p = self.provenance
        if lanes != self.model.lanes:
            raise ConfigError(f"{where} has {self.model.lanes} lanes, the scenario {lanes} roads")
        if tuple(drivers) != (self.drivers,):
            raise ConfigError(f"{where} was measured for {self.drivers} drivers, the scenario runs {list(drivers)}")
        if p["network_digest"] != digest:
            raise ConfigError(f"{where} was measured on network {p['network']!r} (digest {p['network_digest']}), "
                              f"not on the scenario's (digest {digest}); recalibrate")
        measured = (int(p["horizon"]), float(p["decision_interval"]), float(p["step_length"]))
        if measured != (int(timing[0]), float(timing[1]), float(timing[2])):
            raise ConfigError(f"{where} was measured over {measured[0]} interval(s) of {measured[1]:g} s "
                              f"(step {measured[2]:g} s), the scenario runs {timing[0]} of {timing[1]:g} s "
                              f"(step {timing[2]:g} s); recalibrate")
        if float(p["imperfection"]) != float(imperfection) or bool(p["overtake_right"]) != bool(overtake_right):
            raise ConfigError(f"{where} was measured with imperfection {p['imperfection']:g}, overtake_right "
                              f"{str(bool(p['overtake_right'])).lower()}; the scenario has {imperfection:g}, "
                              f"{str(bool(overtake_right)).lower()}; recalibrate")


def load_neighbours(path: str | Path) -> NeighbourTable:
    """Read a neighbour calibration file (cached per path and modification time).

    Raises:
        ConfigError: a one-line message when the file is missing, is a per-lane table (made
            without neighbour terms) or is malformed.
    """
    return _load_neighbours(*table_file_key(path, "neighbour calibration",
                                            "quicr-traffic calibrate SCENARIO --neighbours"))


@functools.lru_cache(maxsize=8)
def _load_neighbours(path: Path, mtime: int, size: int) -> NeighbourTable:
    where = f"neighbour calibration {str(path)!r}"
    table = read_table_csv(path, where)
    if "count_0" not in table.columns and {"lane", "k", "speed"} <= set(table.columns):
        raise ConfigError(f"{where} is a per-lane table, made without neighbour terms; utility = \"neighbours\" "
                          "needs quicr-traffic calibrate SCENARIO --neighbours")
    missing = [c for c in PROVENANCE + ("count_0", "speed_0") if c not in table.columns]
    if missing or table.empty:
        raise ConfigError(f"{where} lacks the column(s) {missing or 'rows'}; expected a file of "
                          "quicr-traffic calibrate --neighbours")
    lanes = 0
    while f"count_{lanes}" in table.columns and f"speed_{lanes}" in table.columns:
        lanes += 1
    provenance = {}
    for column in PROVENANCE:
        values = table[column].unique()
        if len(values) != 1:
            raise ConfigError(f"{where}: column {column!r} must hold one value, got {len(values)}")
        provenance[column] = values[0].item() if hasattr(values[0], "item") else values[0]
    counts = table[[f"count_{j}" for j in range(lanes)]].to_numpy()
    speeds = table[[f"speed_{j}" for j in range(lanes)]].to_numpy(dtype=np.float64)
    if not np.issubdtype(counts.dtype, np.integer):
        raise ConfigError(f"{where}: the count_j columns must hold whole numbers")
    try:
        model = NeighbourSpeeds(counts.astype(np.int64), speeds, int(provenance["reach"]),
                                float(provenance["bandwidth"]))
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return NeighbourTable(path=path, model=model, drivers=int(provenance["drivers"]), provenance=provenance)
