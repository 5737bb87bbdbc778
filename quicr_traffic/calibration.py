"""Calibrated road speeds: SUMO's measured ``v_j(k)`` as a table the reward layer reads.

``quicr-traffic calibrate`` (:mod:`quicr_traffic.sumo.calibrate`) measures the
mean speed of each lane of a ring with ``k`` agent vehicles on it. This module
holds the part that needs no SUMO: fitting a curve ``v̂_j(k)`` to those
measurements, writing and reading the calibration table, and checking that a
table fits a scenario. The abstract model can therefore run on a calibrated
table without SUMO installed.

The fit is **isotonic regression**: the non-increasing function of ``k`` closest
in least squares to the measured speeds (pool-adjacent-violators on the
per-``k`` means, weighted by sample counts: :func:`scipy.optimize.isotonic_regression`),
linearly interpolated between the measured ``k``. It assumes only that adding a vehicle to a lane never makes it
faster, which is the fundamental diagram's one law; its R² against the raw
samples is reported per lane. The road utility is then
``f_j(k) = w_j k v̂_j(k)`` (:func:`quicr_traffic.rewards.reward_tables`).

The table file (CSV) has one row per ``(drivers, lane, k)`` for ``k = 0 ..
drivers + 1`` with the fitted ``speed`` and the provenance columns
``sumo_version``, ``network``, ``network_digest``, ``seeds`` and the timing it was
measured in: ``horizon`` decision intervals of ``decision_interval`` seconds
(simulation step ``step_length``), the speed being the mean over the last one. A
SUMO scenario must have the same timing: lane speeds measured over the 8th
10 s interval are not those of one 60 s interval from a standing start. (A table
written before the timing columns existed is read without them, unchecked.) ``k = 0`` and
``k = drivers + 1`` repeat the nearest fitted value: ``f_j(0) = 0`` whatever the
speed, and the ``dl`` counterfactual reads column ``drivers + 1`` only on a
driver's own road, where its value is discarded.
"""

from __future__ import annotations

import functools
import hashlib
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quicr_traffic.errors import ConfigError
from quicr_traffic.safe_io import is_regular, kind

#: Columns of a calibration table file, in order.
TABLE_COLUMNS: Final = ("drivers", "lane", "k", "speed", "speed_mean", "samples", "r2",
                        "sumo_version", "network", "network_digest", "seeds",
                        "horizon", "decision_interval", "step_length", "imperfection", "overtake_right")
#: The timing columns; a table written before they existed has none and is not checked for timing.
TIMING_COLUMNS: Final = ("horizon", "decision_interval", "step_length")
#: How the vehicles drove (Krauss ``sigma`` and the rule against overtaking on the right: both
#: change lane speeds); a table written before these columns existed is not checked for them.
DRIVING_COLUMNS: Final = ("imperfection", "overtake_right")


def isotonic_decreasing(y: ArrayLike, weight: ArrayLike) -> NDArray[np.float64]:
    """Weighted least-squares non-increasing fit of ``y``: SciPy's pool-adjacent-violators.

    Args:
        y: values in order of increasing ``k``, shape ``(p,)``.
        weight: positive weight of each value (e.g. its sample count), shape ``(p,)``.

    Returns:
        The fitted values, shape ``(p,)``, non-increasing. They can differ from the
        hand-written fit the shipped tables were made with in the last bits (up to
        7e-15 m/s); a test shows that no optimum of those tables moves.
    """
    from scipy.optimize import isotonic_regression

    return np.asarray(isotonic_regression(np.asarray(y, dtype=np.float64), weights=np.asarray(weight, dtype=np.float64),
                                          increasing=False).x, dtype=np.float64)


@dataclass(frozen=True)
class SpeedFit:
    """The fitted speed curve of one lane.

    Attributes:
        speed: ``v̂(k)`` for ``k = 0 .. drivers + 1``, m/s, shape ``(drivers + 2,)``.
        mean: measured mean speed per ``k`` (NaN where not measured), same shape.
        samples: measurements per ``k``, same shape.
        r2: coefficient of determination of ``v̂`` against the raw samples.
        r2_flow: the same for flow ``k v̂(k)`` against ``k v``.
    """

    speed: NDArray[np.float64]
    mean: NDArray[np.float64]
    samples: NDArray[np.int64]
    r2: float
    r2_flow: float


def fit_speed(k: ArrayLike, speed: ArrayLike, drivers: int) -> SpeedFit:
    """Fit ``v̂(k)`` on ``0 .. drivers + 1`` to measured ``(k, speed)`` samples of one lane.

    Args:
        k: vehicle count of each sample, ints in ``[1, drivers]``, shape ``(s,)``.
        speed: the lane's measured mean speed in that sample, m/s, shape ``(s,)``.
        drivers: the largest count the table must cover.

    Raises:
        ConfigError: no samples, or counts outside ``[1, drivers]``.
    """
    k = np.asarray(k, dtype=np.int64)
    v = np.asarray(speed, dtype=np.float64)
    if k.size == 0:
        raise ConfigError("fit_speed: no samples")
    if k.min() < 1 or k.max() > drivers:
        raise ConfigError(f"fit_speed: counts must lie in [1, {drivers}], got {int(k.min())}..{int(k.max())}")
    samples = np.bincount(k, minlength=drivers + 2)
    sums = np.bincount(k, weights=v, minlength=drivers + 2)
    measured = np.flatnonzero(samples)
    mean = np.full(drivers + 2, np.nan)
    mean[measured] = sums[measured] / samples[measured]
    fitted = isotonic_decreasing(mean[measured], samples[measured])
    grid = np.arange(drivers + 2)
    # Interpolate between measured counts; hold the end values beyond them.
    table = np.interp(grid, measured, fitted)
    resid = v - table[k]
    r2 = _r2(v, resid)
    r2_flow = _r2(k * v, k * resid)
    return SpeedFit(speed=table, mean=mean, samples=samples, r2=r2, r2_flow=r2_flow)


def _r2(y: NDArray[np.float64], resid: NDArray[np.float64]) -> float:
    total = float(np.sum((y - y.mean()) ** 2))
    return 1.0 - float(np.sum(resid**2)) / total if total > 0 else float("nan")


def underwood_fit(k: ArrayLike, speed: ArrayLike) -> tuple[float, float, float]:
    """Least-squares fit of Underwood's ``v = v_f exp(-k / k_c)`` (the seed's model) in log space.

    Returns:
        ``(v_f, k_c, r2)`` with ``r2`` of the fitted speeds against the samples (in m/s);
        ``k_c`` is ``inf`` when speed does not fall with ``k``.
    """
    k = np.asarray(k, dtype=np.float64)
    v = np.asarray(speed, dtype=np.float64)
    keep = v > 0
    slope, intercept = np.polyfit(k[keep], np.log(v[keep]), 1)
    v_f = float(np.exp(intercept))
    k_c = float(-1.0 / slope) if slope < 0 else float("inf")
    return v_f, k_c, _r2(v, v - v_f * np.exp(-k / k_c))


# --------------------------------------------------------------------------- the table file


def network_digest(network: str | Path) -> str:
    """SHA-256 (first 16 hex digits) of a ``.net.xml`` without its comments.

    netconvert writes the build time into a comment, so a rebuilt but otherwise
    identical network keeps its digest.
    """
    text = Path(network).read_text(encoding="utf-8")
    body = re.sub(r"<!--.*?-->", "", text, flags=re.S)
    return hashlib.sha256(body.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Calibration:
    """A calibration table read from its CSV.

    Attributes:
        path: the file.
        lanes: number of lanes ``m``.
        speeds: drivers -> ``v̂_j(k)``, shape ``(m, drivers + 2)``, m/s.
        digests: drivers -> network digest the table was measured on.
        networks: drivers -> network file name.
        sumo_version: SUMO's version string.
        seeds: the SUMO seeds, as written (``"0 1 2"``).
        timing: ``(horizon, decision_interval, step_length)`` the speeds were measured with
            (``None`` for a table without the timing columns).
        driving: ``(imperfection, overtake_right)`` the vehicles drove with (``None`` for a
            table without those columns).
    """

    path: Path
    lanes: int
    speeds: dict[int, NDArray[np.float64]]
    digests: dict[int, str]
    networks: dict[int, str]
    sumo_version: str
    seeds: str
    timing: tuple[int, float, float] | None
    driving: tuple[float, bool] | None = None

    @property
    def drivers(self) -> tuple[int, ...]:
        """The calibrated driver counts, ascending."""
        return tuple(sorted(self.speeds))

    def speed_table(self, drivers: int) -> NDArray[np.float64]:
        """``v̂_j(k)`` for ``k = 0 .. drivers + 1``, shape ``(m, drivers + 2)``.

        Raises:
            ConfigError: ``drivers`` was not calibrated.
        """
        if drivers not in self.speeds:
            raise ConfigError(
                f"calibration {str(self.path)!r} covers drivers {list(self.drivers)}, not {drivers}; "
                "run quicr-traffic calibrate on this scenario"
            )
        return self.speeds[drivers]

    def check(self, lanes: int, drivers: tuple[int, ...], digests: dict[int, str] | None = None,
              timing: tuple[int, float, float] | None = None, driving: tuple[float, bool] | None = None) -> None:
        """Check the table against a scenario: lane count, driver counts, (SUMO) networks, timing and driving.

        Args:
            timing: the SUMO scenario's ``(horizon, decision_interval, step_length)``;
                ``None`` (the abstract model) skips the check.
            driving: the SUMO scenario's ``(imperfection, overtake_right)``; ``None`` skips it.

        Raises:
            ConfigError: one line naming what does not match.
        """
        where = f"calibration {str(self.path)!r}"
        if lanes != self.lanes:
            raise ConfigError(f"{where} has {self.lanes} lanes, the scenario {lanes} roads")
        missing = [n for n in drivers if n not in self.speeds]
        if missing:
            raise ConfigError(f"{where} covers drivers {list(self.drivers)}, not {missing}; recalibrate")
        for n, digest in (digests or {}).items():
            if self.digests[n] != digest:
                raise ConfigError(
                    f"{where} was measured on network {self.networks[n]!r} (digest {self.digests[n]}), "
                    f"not on the scenario's network for {n} drivers (digest {digest}); recalibrate"
                )
        if timing is not None and self.timing is not None and (
                (int(timing[0]), float(timing[1]), float(timing[2])) != self.timing):
            h, d, st = self.timing
            raise ConfigError(
                f"{where} was measured over {h} decision interval(s) of {d:g} s (step {st:g} s), the scenario "
                f"runs {timing[0]} of {timing[1]:g} s (step {timing[2]:g} s); calibrate this scenario"
            )
        if driving is not None and self.driving is not None and (
                (float(driving[0]), bool(driving[1])) != self.driving):
            sigma, right = self.driving
            raise ConfigError(
                f"{where} was measured with imperfection {sigma:g}, overtake_right {str(right).lower()}; the "
                f"scenario has {float(driving[0]):g}, {str(bool(driving[1])).lower()}; calibrate this scenario"
            )


def load_calibration(path: str | Path) -> Calibration:
    """Read and check a calibration table file (cached per path and modification time).

    Raises:
        ConfigError: a one-line message when the file is missing, is not a
            calibration table, or is incomplete.
    """
    return _load(*table_file_key(path, "calibration file", "quicr-traffic calibrate"))


def table_file_key(path: str | Path, what: str, maker: str) -> tuple[Path, int, int]:
    """``(resolved path, mtime, size)`` of a table file, the cache key of its reader.

    Raises:
        ConfigError: the file is missing, or is a folder, a FIFO (read forever) or a device
            (never ends); the message names ``what`` and the command that makes one (``maker``).
    """
    path = Path(path)
    try:
        stat = path.stat()
    except OSError:
        raise ConfigError(f"{what} {str(path)!r} not found; create it with {maker}") from None
    if not is_regular(path):
        raise ConfigError(f"{what} {str(path)!r} {kind(path)}, not a table of {maker}")
    return path.resolve(), stat.st_mtime_ns, stat.st_size


def read_table_csv(path: Path, where: str):
    """A table file as a DataFrame, or a one-line error naming ``where``."""
    import pandas as pd  # pandas only where a table is read

    try:
        return pd.read_csv(path)
    except Exception as exc:  # pandas raises many types on a malformed file
        raise ConfigError(f"{where} is not a readable CSV ({type(exc).__name__}: {exc})") from None


@functools.lru_cache(maxsize=16)
def _load(path: Path, mtime: int, size: int) -> Calibration:
    import pandas as pd

    where = f"calibration file {str(path)!r}"
    table = read_table_csv(path, where)
    missing = [c for c in TABLE_COLUMNS if c not in table.columns and c not in TIMING_COLUMNS + DRIVING_COLUMNS]
    if missing:
        raise ConfigError(f"{where} lacks the column(s) {missing}; expected a table written by quicr-traffic calibrate")
    if table.empty:
        raise ConfigError(f"{where} holds no rows")
    speed = pd.to_numeric(table["speed"], errors="coerce")
    if speed.isna().any() or not np.all(np.isfinite(speed)) or (speed < 0).any():
        raise ConfigError(f"{where}: column 'speed' must hold finite speeds >= 0 m/s")
    timed = all(c in table.columns for c in TIMING_COLUMNS)
    for column in ("drivers", "lane", "k") + (("horizon",) if timed else ()):
        values = pd.to_numeric(table[column], errors="coerce")
        if values.isna().any() or (values != values.round()).any() or (values < 0).any():
            raise ConfigError(f"{where}: column {column!r} must hold whole numbers >= 0")
        table[column] = values.astype(np.int64)
    if (table["k"] > table["drivers"] + 1).any() or (table["drivers"] < 1).any():
        raise ConfigError(f"{where}: every row needs drivers >= 1 and k in 0..drivers + 1")
    timings = {(int(h), float(d), float(st)) for h, d, st in
               zip(table["horizon"], pd.to_numeric(table["decision_interval"], errors="coerce"),
                   pd.to_numeric(table["step_length"], errors="coerce"))} if timed else {None}
    if timed and (len(timings) != 1 or not all(np.isfinite(x) and x > 0 for x in next(iter(timings)))):
        raise ConfigError(f"{where}: columns horizon, decision_interval and step_length must hold one timing > 0")
    driving = None
    if all(c in table.columns for c in DRIVING_COLUMNS):
        sigma = pd.to_numeric(table["imperfection"], errors="coerce")
        right = table["overtake_right"].astype(str).str.lower()
        if sigma.isna().any() or sigma.nunique() != 1 or not 0 <= float(sigma.iloc[0]) <= 1 \
                or right.nunique() != 1 or right.iloc[0] not in ("true", "false"):
            raise ConfigError(f"{where}: columns imperfection and overtake_right must hold one value each "
                              "(a number in [0, 1]; true or false)")
        driving = (float(sigma.iloc[0]), right.iloc[0] == "true")
    lanes = int(table["lane"].max()) + 1
    speeds, digests, networks = {}, {}, {}
    for n, rows in table.groupby("drivers"):
        n = int(n)
        grid = np.full((lanes, n + 2), np.nan)
        grid[rows["lane"].to_numpy(dtype=np.int64), rows["k"].to_numpy(dtype=np.int64)] = rows["speed"].to_numpy()
        if np.isnan(grid).any() or len(rows) != lanes * (n + 2):
            raise ConfigError(f"{where}: drivers {n} must have one row per lane 0..{lanes - 1} and k 0..{n + 1}")
        grid.setflags(write=False)
        speeds[n] = grid
        digests[n] = str(rows["network_digest"].iloc[0])
        networks[n] = str(rows["network"].iloc[0])
    return Calibration(path=path, lanes=lanes, speeds=speeds, digests=digests, networks=networks,
                       sumo_version=str(table["sumo_version"].iloc[0]), seeds=str(table["seeds"].iloc[0]),
                       timing=next(iter(timings)), driving=driving)
