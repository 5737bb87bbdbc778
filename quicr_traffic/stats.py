"""Inferential statistics for comparing learners over seeds.

Seeds share common random numbers: trial ``i`` of every algorithm sees the same
start roads and draws (:func:`quicr_traffic.learners.trial_seeds`). Comparisons
are therefore **paired** by seed: the unit of evidence is the per-seed
difference ``d_i = a_i - b_i``.

* :func:`sign_flip_test`: the paired randomisation test. Under the null that
  the labels of each pair are exchangeable, every ``d_i`` is as likely to have
  the opposite sign. Exact (all ``2**n`` flips) for ``n <= 16`` seeds, Monte
  Carlo otherwise; two-sided. It gives :func:`scipy.stats.permutation_test`'s
  exact p-values, and stays hand-written for the reasons in its docstring.
* :func:`bootstrap_ci`: a percentile bootstrap confidence interval of a
  statistic (default: the mean) over seeds, :func:`scipy.stats.bootstrap`.
* :func:`paired_comparison`: both for one pair of learners, as a record.

Both draw from a fixed seed by default, so a report's numbers are reproducible.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quicr_traffic.errors import ConfigError

#: Largest sample for which the sign-flip test enumerates every flip.
EXACT_LIMIT: Final = 16


def _sample(name: str, values: ArrayLike) -> NDArray[np.float64]:
    x = np.asarray(values, dtype=np.float64)
    if x.ndim != 1 or x.size < 2:
        raise ConfigError(f"{name} must be a 1-D sample of at least 2 values, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ConfigError(f"{name} must be finite, got {x.tolist()}")
    return x


def sign_flip_test(
    differences: ArrayLike, *, resamples: int = 100_000, rng: np.random.Generator | None = None
) -> float:
    """Two-sided p-value of the paired sign-flip test that the mean difference is 0.

    Args:
        differences: per-seed paired differences ``d_i``, shape ``(n,)``, ``n >= 2``.
        resamples: random flips when ``n > EXACT_LIMIT``.
        rng: source of those flips (default: a fixed seed, so reports are reproducible).

    Returns:
        ``P(|mean(s * d)| >= |mean(d)|)`` over sign vectors ``s``; the observed
        assignment counts, so the p-value is never 0.

    Where its p-values are defined alike this is :func:`scipy.stats.permutation_test`
    with ``permutation_type="samples"`` (a test checks them equal), but it stays
    hand-written, for three reasons a test each shows: ties within rounding count
    as extreme here with an absolute tolerance (SciPy's is relative to the observed
    mean, so a mean of 0 up to float noise gets p < 1); by Monte Carlo this p is
    ``(extreme + 1) / (resamples + 1)``, SciPy's twice a tail, whose floor of
    ``2e-05`` would move the report's pinned ``p = 1e-05``; and it is about 30 times
    faster at 16 seeds.
    """
    d = _sample("differences", differences)
    observed = abs(d.mean())
    # Ties within rounding count as extreme: equal means must not be split by float noise.
    tol = 1e-12 * max(1.0, float(np.abs(d).max()))
    n = d.size
    if n <= EXACT_LIMIT:
        signs = 1 - 2 * ((np.arange(2**n)[:, None] >> np.arange(n)[None, :]) & 1)
        means = np.abs(signs @ d) / n
        return float(np.mean(means >= observed - tol))
    rng = rng if rng is not None else np.random.default_rng(0)
    signs = rng.choice(np.array([-1.0, 1.0]), size=(resamples, n))
    means = np.abs(signs @ d) / n
    return float((np.sum(means >= observed - tol) + 1) / (resamples + 1))


def _mean(x: NDArray[np.float64], axis: int = -1) -> NDArray[np.float64]:
    return np.mean(x, axis=axis)


def bootstrap_ci(
    values: ArrayLike,
    *,
    statistic: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None,
    level: float = 0.95,
    resamples: int = 10_000,
    rng: np.random.Generator | None = None,
) -> tuple[float, float]:
    """Percentile bootstrap confidence interval of a statistic over seeds.

    Args:
        values: one value per seed, shape ``(n,)``, ``n >= 2``.
        statistic: maps resamples of shape ``(resamples, n)`` to shape ``(resamples,)``;
            default the mean over axis 1.
        level: confidence level in ``(0, 1)``.
        resamples: bootstrap resamples.
        rng: source of the resamples (default: a fixed seed).

    Returns:
        ``(low, high)``.
    """
    x = _sample("values", values)
    if not 0.0 < level < 1.0:
        raise ConfigError(f"level must be in (0, 1), got {level!r}")
    rng = rng if rng is not None else np.random.default_rng(0)
    # SciPy's percentile bootstrap step by step: the same index draws and the same quantile arithmetic, so the
    # interval is bit-identical to ``scipy.stats.bootstrap(..., method="percentile")`` (a test compares them), at
    # under half its cost (its input checks, broadcasting and full sort), paid some 10,000 times per report.
    resampled = x[rng.integers(0, x.size, (resamples, x.size), dtype=np.int64)]
    theta = _mean(resampled) if statistic is None else statistic(np.atleast_2d(resampled))
    alpha = (1.0 - level) / 2
    low, high = _linear_quantiles(np.asarray(theta, dtype=np.float64), np.array([alpha, 1.0 - alpha]))
    return float(low), float(high)


def _linear_quantiles(values: NDArray[np.float64], probabilities: NDArray[np.float64]) -> NDArray[np.float64]:
    """``scipy.stats.quantile(values, probabilities)`` (method "linear", Hyndman and Fan's type 7) in the same
    floating-point steps, on a partial sort: shape ``(k,)`` for ``values`` of shape ``(n,)``."""
    n = values.size
    position = probabilities * n + (1 - probabilities)
    upper = position // 1
    lower = upper - 1
    fraction = position % 1
    fraction[lower < 0] = 0
    lower = np.clip(lower, 0.0, n - 1).astype(np.int64)
    upper = np.clip(upper, 0.0, n - 1).astype(np.int64)
    ordered = np.partition(values, np.unique(np.concatenate([lower, upper])))
    return (1 - fraction) * ordered[lower] + fraction * ordered[upper]


@dataclass(frozen=True)
class PairedComparison:
    """Learner ``a`` against learner ``b`` over paired seeds.

    Attributes:
        n: seeds.
        mean_a, mean_b: means over seeds.
        difference: mean of ``a_i - b_i``.
        ci: 95 % percentile bootstrap interval of ``difference``.
        p_value: two-sided sign-flip p-value.
    """

    n: int
    mean_a: float
    mean_b: float
    difference: float
    ci: tuple[float, float]
    p_value: float

    def text(self, digits: int = 3) -> str:
        """``+0.083 (95 % CI [+0.071, +0.095], sign-flip p = 0.0001, n = 30)``."""
        lo, hi = self.ci
        return (f"{self.difference:+.{digits}f} (95 % CI [{lo:+.{digits}f}, {hi:+.{digits}f}], "
                f"sign-flip p = {self.p_value:.2g}, n = {self.n})")


def paired_comparison(a: ArrayLike, b: ArrayLike, *, rng: np.random.Generator | None = None) -> PairedComparison:
    """Compare two learners' per-seed values (same seed order in both).

    Raises:
        ConfigError: samples of different lengths or fewer than 2 seeds.
    """
    x, y = _sample("a", a), _sample("b", b)
    if x.shape != y.shape:
        raise ConfigError(f"a and b must pair seed for seed, got {x.size} and {y.size} values")
    d = x - y
    return PairedComparison(
        n=int(d.size), mean_a=float(x.mean()), mean_b=float(y.mean()), difference=float(d.mean()),
        ci=bootstrap_ci(d, rng=rng), p_value=sign_flip_test(d, rng=rng),
    )
