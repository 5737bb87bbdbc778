"""``quicr-traffic calibrate --neighbours``: measure lane speeds beside their neighbours and fit the coupled model.

The per-lane calibration (:mod:`quicr_traffic.sumo.calibrate`) measures a lane beside
randomly loaded neighbours, which is right on random placements and wrong where the
learners go. This one measures **whole allocations**: each is placed on the ring with no
lane changes, driven for the scenario's ``horizon`` intervals and measured over the
settled interval after them (``[sumo] settle = true``), exactly as an episode is measured.
Allocations of ``n - 1`` drivers are measured too, as episodes of their own: they are the
counts QUICR's counterfactual ``G(k - e_j)`` asks the model about. Every allocation has SUMO
seeds of its own, so that a seed's placement effect is noise the fit averages out rather
than a bias every allocation shares (measured: with the same 2 seeds everywhere, the model
ran 3 % below fresh seeds). Two rounds:

1. ``uniform`` allocations drawn uniformly from every allocation of ``n`` drivers (and half
   as many of ``n - 1``);
2. fitted on round 1 (:func:`quicr_traffic.neighbours.choose_fit`), the ``near``
   allocations closest to the model's optimum and to its selfish equilibrium, where the
   learners go (and half as many of ``n - 1``).

The model is then fitted on both rounds; its file (``neighbours.csv``) holds every sample,
the chosen reach and bandwidth and the provenance (SUMO version, network digest, timing,
``imperfection`` and ``overtake_right``), so loading it rebuilds the same model bit for bit.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from quicr_traffic.errors import ConfigError
from quicr_traffic.rewards import objective_weights
from quicr_traffic.neighbours import (
    FitChoice,
    NeighbourSpeeds,
    bandwidths_for,
    choose_fit,
    compositions,
    neighbour_optimum,
    selfish_equilibrium,
)
from quicr_traffic.sumo.network import is_ring
from quicr_traffic.sumo.ring import SumoRing

#: Spawn-key component of the neighbour calibration's draws and SUMO seeds.
_NEIGHBOUR_STREAM = 0xC0C1


@dataclass(frozen=True)
class NeighbourCalibration:
    """What :func:`calibrate_neighbours` measured and fitted.

    Attributes:
        samples: one row per measured (allocation, seed, replay), with ``count_j`` and ``speed_j``.
        choice: the cross-validation's reach, bandwidth and error table.
        model: the fitted speeds.
        files: the paths written.
        seconds: wall time.
    """

    samples: pd.DataFrame
    choice: FitChoice
    model: NeighbourSpeeds
    files: tuple[Path, ...]
    seconds: float


def measure_allocations(config, allocations: np.ndarray, seeds: np.ndarray, *, horizon: int,
                        replays: bool = False, progress: Callable[[int], None] | None = None) -> list[dict]:
    """Drive each allocation on the ring for each of its seeds; measure the settled interval.

    Args:
        config: the ring's :class:`~quicr_traffic.sumo.SumoConfig`.
        allocations: drivers per lane, int64 ``(a, m)``, each summing to the same ``n``.
        seeds: SUMO seeds, ``(a, r)`` (each allocation its own) or ``(r,)`` (the same for all).
        horizon: decision intervals before the settled one.
        replays: also replay the interval from its saved state with one vehicle of each
            occupied lane removed (the measured counterfactual's ``G(k - e_j)``).
        progress: called with 1 after each (allocation, seed).

    Returns:
        One dict per measured interval: ``seed``, ``sumo_version``, ``kind`` (``"factual"`` or
        ``"removed"``), ``count_j`` and ``speed_j`` (m/s; NaN on an empty lane).
    """
    allocations = np.asarray(allocations, dtype=np.int64)
    m = allocations.shape[1]
    n = int(allocations[0].sum())
    seeds = np.asarray(seeds, dtype=np.int64)
    per_allocation = seeds if seeds.ndim == 2 else np.broadcast_to(seeds, (len(allocations), seeds.size))
    rows: list[dict] = []

    def row(seed: int, kind: str, counts: np.ndarray, flow: np.ndarray) -> dict:
        speeds = np.where(counts > 0, flow / np.maximum(counts, 1), np.nan)
        out = {"seed": seed, "kind": kind, "sumo_version": version}
        out.update({f"count_{j}": int(counts[j]) for j in range(m)})
        out.update({f"speed_{j}": float(speeds[j]) for j in range(m)})
        return out

    with SumoRing(config, roads=m, drivers=n, seed=int(per_allocation[0, 0])) as ring:
        version = ring.sumo_version
        for alloc, alloc_seeds in zip(allocations, per_allocation):
            lanes = np.repeat(np.arange(m), alloc)
            for seed in alloc_seeds.tolist():
                ring.reset(lanes, episode_seed=int(seed))
                for _ in range(horizon):
                    ring.step(lanes)
                ring.settle(save_state=replays)
                rows.append(row(int(seed), "factual", alloc, ring.last_flow.copy()))
                if replays:
                    for j in np.flatnonzero(alloc).tolist():
                        flow = ring.replay(remove=int(np.flatnonzero(lanes == j)[0]))
                        rows.append(row(int(seed), "removed", alloc - np.eye(m, dtype=np.int64)[j], flow))
                if progress is not None:
                    progress(1)
    return rows


def measure_in_parallel(config, allocations: np.ndarray, seeds: np.ndarray, *, horizon: int, workers: int,
                        progress: Callable[[int], None] | None = None) -> list[dict]:
    """:func:`measure_allocations` (no replays) over ``workers`` processes (libsumo: one simulation
    each), rows in the allocations' order. Allocations of different totals each get their ring."""
    allocations = np.asarray(allocations, dtype=np.int64)
    seeds = np.asarray(seeds, dtype=np.int64)
    totals = allocations.sum(axis=1)
    jobs = []  # (allocation indices) per job: split each total's allocations over the workers
    for total in np.unique(totals):
        where = np.flatnonzero(totals == total)
        jobs += [part for part in np.array_split(where, min(workers, len(where))) if part.size]
    if workers == 1:
        rows = []
        for part in jobs:
            rows += measure_allocations(config, allocations[part], seeds[part], horizon=horizon, progress=progress)
        return rows
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
        futures = [pool.submit(measure_allocations, config, allocations[part], seeds[part], horizon=horizon)
                   for part in jobs]
        rows = []
        for future, part in zip(futures, jobs):
            rows += future.result()
            if progress is not None:
                progress(len(part) * seeds.shape[1])
    return rows


def fit_samples(samples: pd.DataFrame, lanes: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``(counts, speeds)`` arrays of a samples table, shapes ``(s, m)``."""
    counts = samples[[f"count_{j}" for j in range(lanes)]].to_numpy(dtype=np.int64)
    speeds = samples[[f"speed_{j}" for j in range(lanes)]].to_numpy(dtype=np.float64)
    return counts, speeds


def nearest_allocations(drivers: int, lanes: int, centres: list[np.ndarray], count: int,
                        exclude: set[tuple[int, ...]]) -> np.ndarray:
    """The ``count`` allocations of ``drivers`` closest (L1) to any of ``centres``, not in ``exclude``;
    ties in lexical order."""
    every = compositions(drivers, lanes)
    distance = np.min([np.abs(every - c).sum(axis=1) for c in centres], axis=0)
    order = np.lexsort((*(every[:, j] for j in reversed(range(lanes))), distance))
    picked = [every[i] for i in order if tuple(every[i].tolist()) not in exclude]
    return np.array(picked[:count], dtype=np.int64).reshape(-1, lanes)


def calibrate_neighbours(s, out: Path, *, drivers: int, uniform: int = 150, near: int = 90, seeds: int = 3,
                         workers: int = 1, progress: Callable[[int], None] | None = None) -> NeighbourCalibration:
    """Measure and fit the neighbour-aware speeds of the ``drivers``-driver ring of ``s``; write ``out``.

    Allocations of ``n`` drivers and, half as many, of ``n - 1`` (the counts of QUICR's
    counterfactual ``G(k - e_j)``, each measured as an episode of its own) are measured, each on
    ``seeds`` SUMO seeds of its own: a seed's placement effect is then noise the fit averages
    over, not a bias shared by every allocation.

    Args:
        s: a SUMO ring scenario with ``[sumo] settle = true``.
        out: folder for ``neighbours.csv`` (samples and fit) and ``neighbours-fit.csv``
            (the cross-validation table); created.
        drivers: the driver count (its ring network).
        uniform: allocations of ``n`` drivers in round 1, drawn uniformly without replacement
            (and ``uniform // 2`` of ``n - 1``).
        near: allocations of ``n`` in round 2, closest to the round-1 model's optimum and selfish
            equilibrium (and ``near // 2`` of ``n - 1``).
        seeds: SUMO seeds per allocation.
        workers: processes measuring in parallel.
        progress: called with the number of (allocation, seed) episodes done.

    Raises:
        ConfigError: not a SUMO ring scenario with ``settle = true``, or a count < 1.
    """
    started = time.perf_counter()
    if s.sumo is None:
        raise ConfigError(f"calibrate --neighbours: scenario {s.name!r} is not a SUMO scenario (model = \"sumo\")")
    if not s.sumo.settle:
        raise ConfigError("calibrate --neighbours: needs [sumo] settle = true (episodes are measured on the "
                          "settled interval)")
    for name, value in (("uniform", uniform), ("near", near), ("seeds", seeds), ("workers", workers)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ConfigError(f"--{name}: expected an integer >= 1, got {value!r}")
    if drivers < 2:
        raise ConfigError(f"calibrate --neighbours: needs at least 2 drivers, got {drivers}")
    config = replace(s.sumo.config(drivers), gui=False)
    if not is_ring(config.network):
        raise ConfigError(f"calibrate --neighbours: {str(config.network)!r} is not a ring network (edges 'ab' and 'ba')")
    m = len(s.roads.weight)
    sequence = np.random.SeedSequence(entropy=int(s.learning.seed), spawn_key=(_NEIGHBOUR_STREAM, int(drivers)))
    rng = np.random.default_rng(sequence)
    horizon = s.episode.horizon

    def draw_seeds(count: int) -> np.ndarray:
        return rng.integers(0, 2**31, size=(count, seeds), dtype=np.int64)

    def uniform_draw(total: int, count: int) -> np.ndarray:
        every = compositions(total, m)
        return every[np.sort(rng.choice(len(every), size=min(count, len(every)), replace=False))]

    first = np.concatenate([uniform_draw(drivers, uniform), uniform_draw(drivers - 1, max(1, uniform // 2))])
    first_seeds = draw_seeds(len(first))
    rows = measure_in_parallel(config, first, first_seeds, horizon=horizon, workers=workers, progress=progress)
    for r in rows:
        r["round"] = "uniform"
    weight = objective_weights(s.roads.weight, s.sumo.objective)
    counts, speeds = fit_samples(pd.DataFrame(rows), m)
    choice = choose_fit(counts, speeds, bandwidths=bandwidths_for(drivers))
    model = NeighbourSpeeds(counts, speeds, choice.reach, choice.bandwidth)
    best = neighbour_optimum(model, drivers, weight).occupancy
    equilibrium = selfish_equilibrium(model, np.full(m, drivers // m) + (np.arange(m) < drivers % m), weight)
    seen = {tuple(a.tolist()) for a in first}
    centres_less = [c - np.eye(m, dtype=np.int64)[int(np.argmax(c))] for c in (best, equilibrium)]
    second = np.concatenate([nearest_allocations(drivers, m, [best, equilibrium], near, seen),
                             nearest_allocations(drivers - 1, m, centres_less, max(1, near // 2), seen)])
    more = measure_in_parallel(config, second, draw_seeds(len(second)), horizon=horizon, workers=workers,
                               progress=progress)
    for r in more:
        r["round"] = "near"
    samples = pd.DataFrame(rows + more)
    counts, speeds = fit_samples(samples, m)
    choice = choose_fit(counts, speeds, bandwidths=bandwidths_for(drivers))
    model = NeighbourSpeeds(counts, speeds, choice.reach, choice.bandwidth)
    from quicr_traffic.calibration import network_digest
    from quicr_traffic.sumo.ring import read_ring

    provenance = {
        "drivers": drivers, "reach": choice.reach, "bandwidth": choice.bandwidth,
        "network": config.network.name, "network_digest": network_digest(config.network),
        "seeds": f"{seeds} per allocation, drawn from run seed {s.learning.seed}",
        "horizon": horizon, "decision_interval": config.decision_interval,
        "step_length": config.step_length, "imperfection": s.sumo.imperfection,
        "overtake_right": s.sumo.overtake_right, "lap_m": read_ring(config.network).lap,
    }
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table = samples.assign(**provenance)
    fit = pd.DataFrame([{"reach": r, "bandwidth": h, "cv_rmse": e, "chosen": (r, h) == (choice.reach, choice.bandwidth)}
                        for (r, h), e in sorted(choice.errors.items())])
    files = (out / "neighbours.csv", out / "neighbours-fit.csv")
    table.to_csv(files[0], index=False)
    fit.to_csv(files[1], index=False)
    return NeighbourCalibration(samples=table, choice=choice, model=model, files=files,
                                seconds=time.perf_counter() - started)


def episodes_needed(uniform: int, near: int, seeds: int) -> int:
    """The (allocation, seed) episodes :func:`calibrate_neighbours` drives (for a progress bar)."""
    return (uniform + max(1, uniform // 2) + near + max(1, near // 2)) * seeds
