"""``quicr-traffic calibrate``: measure each ring lane's speed ``v_j(k)`` in SUMO and fit ``v̂_j``.

For every driver count ``n`` of the scenario (each has its own ring, 10 m of lane
per driver) and every lane ``j`` and load ``k`` of a grid over ``1 .. n``, one
SUMO episode per seed is driven:

* ``k`` agents on lane ``j``; the other ``n - k`` on uniformly random other lanes,
  as the start of a real episode spreads them: lanes interact (a lane's drivers
  see their neighbours), so the lane is measured beside loaded lanes;
* no lane changes; the episode lasts ``horizon`` decision intervals, and every
  lane's mean speed is measured over the last one, exactly the window an
  episode's ``measured_utility`` uses. The first ``horizon - 1`` intervals are the
  warm-up (vehicles start standing, evenly spread).

Every lane's ``(k, speed)`` of every episode is a sample, so the other lanes add
samples at low loads. :func:`quicr_traffic.calibration.fit_speed` fits the
non-increasing ``v̂_j(k)``. The outputs in ``--out``:

* ``calibration.csv``: the table ``[roads] calibration`` points to (provenance
  columns: SUMO version, network and its digest, seeds, and the timing measured in:
  a scenario with other decision intervals needs its own calibration);
* ``samples.csv``: every measured sample;
* ``fit.csv``: per (drivers, lane) the R² of ``v̂`` (speed and flow), the free-flow
  and jam speeds, and Underwood's exponential fit ``v_f exp(-k / k_c)`` for comparison;
* ``fundamental_diagram.png``: speed-density and flow-density per lane with the fit.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Final

import numpy as np
import pandas as pd

from quicr_traffic.calibration import TABLE_COLUMNS, fit_speed, underwood_fit
from quicr_traffic.errors import ConfigError
from quicr_traffic.sumo.network import is_ring
from quicr_traffic.sumo.ring import RingInfo, SumoRing

#: Loads measured on every integer up to this many drivers; a grid of about
#: ``GRID_POINTS`` beyond (the fit interpolates between them).
DENSE_UP_TO: Final = 60
GRID_POINTS: Final = 24
#: Spawn-key component of the calibration's seeds.
_CALIBRATION_STREAM = 0xCA1B


@dataclass(frozen=True)
class CalibrationResult:
    """What a calibration wrote.

    Attributes:
        table: the fitted table (``calibration.csv``).
        samples: every measured sample (``samples.csv``).
        fit: fit quality per (drivers, lane) (``fit.csv``).
        files: the paths written.
        seconds: wall time.
    """

    table: pd.DataFrame
    samples: pd.DataFrame
    fit: pd.DataFrame
    files: tuple[Path, ...]
    seconds: float


def load_grid(drivers: int) -> np.ndarray:
    """The loads ``k`` measured for ``drivers`` drivers: all of ``1..n`` up to ``DENSE_UP_TO``, else a grid."""
    if drivers <= DENSE_UP_TO:
        return np.arange(1, drivers + 1)
    grid = np.concatenate([np.arange(1, 7), np.round(np.linspace(1, drivers, GRID_POINTS))])
    return np.unique(grid.astype(np.int64))


def design(drivers: int, lanes: int, seeds: int, run_seed: int) -> list[tuple[int, int, int, np.ndarray]]:
    """The calibration episodes: ``(target lane, k, SUMO seed, lane of each driver)``.

    The other ``n - k`` drivers are spread uniformly at random over the other lanes,
    from a generator seeded by ``(run_seed, drivers)``.
    """
    sequence = np.random.SeedSequence(entropy=int(run_seed), spawn_key=(_CALIBRATION_STREAM, int(drivers)))
    rng = np.random.default_rng(sequence)
    sumo_seeds = (sequence.generate_state(seeds, dtype=np.uint32) >> 1).astype(np.int64)
    episodes = []
    for j in range(lanes):
        others = np.array([i for i in range(lanes) if i != j])
        for k in load_grid(drivers):
            for seed in sumo_seeds:
                alloc = np.concatenate([np.full(k, j), rng.choice(others, size=drivers - k)]) if lanes > 1 else np.full(k, j)
                episodes.append((j, int(k), int(seed), alloc.astype(np.int64)))
    return episodes


def measure_ring(s, n: int, seeds: int, progress: Callable[[int], None] | None = None) -> tuple[list[dict], str, RingInfo]:
    """Drive the calibration episodes of the ``n``-driver ring of ``s``.

    Returns:
        ``(samples, SUMO version, ring geometry)``: one sample row per loaded lane of each episode.
    """
    lanes = len(s.roads.weight)
    horizon = s.episode.horizon
    config = s.sumo.config(n)
    if not is_ring(config.network):
        raise ConfigError(f"calibrate: {str(config.network)!r} is not a ring network (edges 'ab' and 'ba')")
    # No lane changes are requested, so the scenario's lane-change settings do not matter.
    config = replace(config, gui=False)
    plan = design(n, lanes, seeds, s.learning.seed)
    rows = []
    with SumoRing(config, roads=lanes, drivers=n, seed=int(plan[0][2])) as ring:
        version = ring.sumo_version
        info = ring.ring
        for j, k, seed, alloc in plan:
            ring.reset(alloc, episode_seed=seed)
            for t in range(horizon):
                ring.step(alloc, measure=t == horizon - 1)
            counts = np.bincount(alloc, minlength=lanes)
            for lane in np.flatnonzero(counts):
                rows.append({
                    "drivers": n, "target_lane": j, "target_k": k, "seed": seed, "lane": int(lane),
                    "k": int(counts[lane]), "density_per_km": counts[lane] / info.lap * 1000.0,
                    "speed": ring.last_flow[lane] / counts[lane], "flow": ring.last_flow[lane],
                })
            if progress is not None:
                progress(1)
    return rows, version, info


def calibrate(s, out: Path, *, seeds: int = 3, progress: Callable[[int], None] | None = None,
              workers: int = 1) -> CalibrationResult:
    """Calibrate the ring of scenario ``s`` for each of its driver counts and write ``out``.

    Args:
        s: a SUMO ring scenario (its ``[roads]`` utility is not read).
        out: folder for the outputs; created.
        seeds: SUMO seeds per (lane, load), >= 1.
        progress: called with 1 after each calibration episode (with ``workers > 1``, with a
            driver count's episodes when it is done).
        workers: processes measuring driver counts in parallel (libsumo runs one simulation
            per process), >= 1. Every episode reloads SUMO with its own seed, so the outputs
            are the same for any number of workers.

    Raises:
        ConfigError: not a SUMO scenario on a ring network, or ``seeds`` or ``workers < 1``.
    """
    started = time.perf_counter()
    if s.sumo is None:
        raise ConfigError(f"calibrate: scenario {s.name!r} is not a SUMO scenario (model = \"sumo\")")
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ConfigError(f"--seeds: expected an integer >= 1, got {seeds!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"--workers: expected an integer >= 1, got {workers!r}")
    lanes = len(s.roads.weight)
    horizon = s.episode.horizon
    counts = sorted(s.drivers.count)
    for n in counts:
        if not is_ring(s.sumo.config(n).network):
            raise ConfigError(f"calibrate: {str(s.sumo.network_path(n))!r} is not a ring network (edges 'ab' and 'ba')")
    measured: dict[int, tuple[list[dict], str, RingInfo]] = {}
    if workers == 1 or len(counts) == 1:
        for n in counts:
            measured[n] = measure_ring(s, n, seeds, progress)
    else:
        from concurrent.futures import ProcessPoolExecutor, as_completed
        from multiprocessing import get_context

        with ProcessPoolExecutor(min(workers, len(counts)), mp_context=get_context("spawn")) as pool:
            # The largest rings first, so that the smaller ones fill in behind them.
            jobs = {pool.submit(measure_ring, s, n, seeds): n for n in sorted(counts, reverse=True)}
            for job in as_completed(jobs):
                measured[jobs[job]] = job.result()
                if progress is not None:
                    progress(lanes * len(load_grid(jobs[job])) * seeds)
    sample_rows, table_rows, fit_rows = [], [], []
    version = ""
    for n in counts:
        measured_rows, version, info = measured[n]
        sample_rows += measured_rows
        config = s.sumo.config(n)
        plan = design(n, lanes, seeds, s.learning.seed)
        samples = pd.DataFrame(measured_rows)
        seed_text = " ".join(str(x) for x in sorted({p[2] for p in plan}))
        for lane in range(lanes):
            rows = samples[samples["lane"] == lane]
            fit = fit_speed(rows["k"].to_numpy(), rows["speed"].to_numpy(), n)
            v_f, k_c, r2_u = underwood_fit(rows["k"].to_numpy(), rows["speed"].to_numpy())
            fit_rows.append({
                "drivers": n, "lane": lane, "speed_limit": info.speeds[lane], "lap_m": info.lap,
                "samples": len(rows), "r2_speed": fit.r2, "r2_flow": fit.r2_flow,
                "free_speed": fit.speed[1], "full_lane_speed": fit.speed[n],
                "underwood_free_speed": v_f, "underwood_k_c": k_c, "underwood_r2_speed": r2_u,
            })
            for k in range(n + 2):
                table_rows.append({
                    "drivers": n, "lane": lane, "k": k, "speed": fit.speed[k],
                    "speed_mean": fit.mean[k], "samples": int(fit.samples[k]), "r2": fit.r2,
                    "sumo_version": version, "network": config.network.name, "network_digest": info.digest,
                    "seeds": seed_text, "horizon": horizon, "decision_interval": config.decision_interval,
                    "step_length": config.step_length, "imperfection": s.sumo.imperfection,
                    "overtake_right": s.sumo.overtake_right,
                })
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table = pd.DataFrame(table_rows, columns=list(TABLE_COLUMNS))
    samples = pd.DataFrame(sample_rows)
    fit = pd.DataFrame(fit_rows)
    files = (out / "calibration.csv", out / "samples.csv", out / "fit.csv", out / "fundamental_diagram.png")
    table.to_csv(files[0], index=False)
    samples.to_csv(files[1], index=False)
    fit.to_csv(files[2], index=False)
    from quicr_traffic.plots import fundamental_diagram, save

    save(fundamental_diagram(samples, table, fit, title=s.name), files[3].with_suffix(""))
    return CalibrationResult(table=table, samples=samples, fit=fit, files=files, seconds=time.perf_counter() - started)


def episodes_needed(s, seeds: int) -> int:
    """Calibration episodes :func:`calibrate` will drive (for a progress bar)."""
    lanes = len(s.roads.weight)
    return sum(lanes * len(load_grid(n)) * seeds for n in s.drivers.count)
