"""Learning-curve statistics: what "final", "peak" and "episodes to 90 %" mean.

One definition each, used by ``quicr-traffic run``'s summary
(:func:`quicr_traffic.tables.summarize`, ``summary.csv``) and by the report
(``analysis/curves.py``, whose ``DEFINITIONS`` state them in words), so the
two cannot print different numbers under one name.

A curve matrix holds performance (``G/G*``) per ``(seed, episode)``, shape
``(seeds, episodes)``.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

#: Fraction of a run's episodes whose mean is its "final" performance.
FINAL_FRACTION: Final = 0.1
#: Level of "episodes to 90 %", in units of G*.
LEVEL: Final = 0.9


def window_size(episodes: int) -> int:
    """The smoothing window W: 2 % of the episodes, at least 5."""
    return max(5, episodes // 50)


def trailing(curve: ArrayLike, window: int) -> NDArray[np.float64]:
    """Trailing running mean over ``window`` episodes (the first ``window - 1`` use what exists so far)."""
    return pd.Series(np.asarray(curve, dtype=float)).rolling(window, min_periods=1).mean().to_numpy()


def final_per_seed(matrix: NDArray[np.float64], fraction: float = FINAL_FRACTION) -> NDArray[np.float64]:
    """Each seed's mean over the last ``fraction`` of its episodes (at least one), shape ``(seeds,)``."""
    n = matrix.shape[1]
    return matrix[:, n - max(1, int(round(fraction * n))):].mean(axis=1)


def peak(matrix: NDArray[np.float64]) -> tuple[float, int]:
    """``(peak, peak episode)``: the maximum of the seed-averaged curve after trailing smoothing
    over :func:`window_size` episodes, and the last episode of the window where it occurs."""
    smooth = trailing(matrix.mean(axis=0), window_size(matrix.shape[1]))
    episode = int(np.argmax(smooth))
    return float(smooth[episode]), episode


def episodes_to_level(matrix: NDArray[np.float64], level: float = LEVEL) -> NDArray[np.float64]:
    """Per seed: the first episode whose trailing W-episode mean reaches ``level``; ``inf`` if never (censored)."""
    window = window_size(matrix.shape[1])
    out = np.full(matrix.shape[0], math.inf)
    for i, row in enumerate(trailing_rows(matrix, window)):
        hit = np.flatnonzero(row >= level)
        if hit.size:
            out[i] = float(hit[0])
    return out


def trailing_rows(matrix: ArrayLike, window: int) -> NDArray[np.float64]:
    """:func:`trailing` of every row of a ``(seeds, episodes)`` matrix, in one pandas call (the same
    running mean per column of the transposed frame, bit for bit)."""
    rows = np.asarray(matrix, dtype=float)
    return pd.DataFrame(rows.T).rolling(window, min_periods=1).mean().to_numpy().T


def censored_median(values: ArrayLike) -> float:
    """Median of right-censored times (``inf`` = censored at the budget): ``inf`` when half or more are censored.

    With every censoring time at the budget (above every observed time) the
    Kaplan-Meier median is the plain median of the sample with censored values
    sorted last, which is this.
    """
    ordered = np.sort(np.asarray(values, dtype=float))
    return float(np.median(ordered))  # an infinite middle value makes the median infinite


def median_text(median: float, budget: int) -> str:
    """A censored median of episodes to a level as printed: ``56``, or ``> 2000`` when it is beyond the budget."""
    return f"> {budget}" if math.isinf(median) else f"{median:.0f}"
