"""Paired sign-flip test and bootstrap intervals: hand-computed cases and invariants."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quicr_traffic.errors import ConfigError
from quicr_traffic.stats import bootstrap_ci, paired_comparison, sign_flip_test


def test_exact_sign_flip_p_value_by_hand() -> None:
    # d = (1, 2, 3): of the 8 sign vectors only (+,+,+) and (-,-,-) reach |mean| = 2.
    assert sign_flip_test([1.0, 2.0, 3.0]) == pytest.approx(2 / 8)
    # d = (1, -1): every flip gives |mean| >= 0, so p = 1.
    assert sign_flip_test([1.0, -1.0]) == 1.0
    # Five positive differences: the smallest exact two-sided p is 2 / 32.
    assert sign_flip_test([0.1, 0.2, 0.3, 0.4, 0.5]) == pytest.approx(2 / 32)


def test_exact_test_equals_brute_force_enumeration() -> None:
    d = np.array([0.3, -0.1, 0.25, 0.05, 0.4, -0.2])
    extreme = sum(abs(np.dot(s, d)) / d.size >= abs(d.mean()) - 1e-12 for s in itertools.product([-1, 1], repeat=6))
    assert sign_flip_test(d) == pytest.approx(extreme / 64)


def test_monte_carlo_sign_flip_on_thirty_seeds() -> None:
    rng = np.random.default_rng(1)
    shifted = rng.normal(0.05, 0.02, 30)
    assert sign_flip_test(shifted) < 1e-3  # a clear paired difference
    null = rng.normal(0.0, 0.02, 30)
    assert sign_flip_test(null) > 0.01
    assert sign_flip_test(null) == sign_flip_test(null)  # fixed default seed: reproducible


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1, 1, allow_nan=False), min_size=2, max_size=10))
def test_p_value_is_a_probability_and_symmetric_in_sign(values) -> None:
    d = np.array(values)
    p = sign_flip_test(d)
    assert 0 < p <= 1
    assert sign_flip_test(-d) == pytest.approx(p)


def test_bootstrap_interval_covers_the_mean_and_shrinks_with_n() -> None:
    rng = np.random.default_rng(2)
    small, large = rng.normal(1.0, 1.0, 10), rng.normal(1.0, 1.0, 1000)
    lo_s, hi_s = bootstrap_ci(small)
    lo_l, hi_l = bootstrap_ci(large)
    assert lo_s <= small.mean() <= hi_s and lo_l <= large.mean() <= hi_l
    assert hi_l - lo_l < (hi_s - lo_s) / 3
    # A constant sample has a degenerate interval.
    assert bootstrap_ci([0.5, 0.5, 0.5]) == (0.5, 0.5)


def test_paired_comparison_record_and_text() -> None:
    a = np.array([0.90, 0.92, 0.94, 0.93])
    b = np.array([0.80, 0.83, 0.85, 0.82])
    c = paired_comparison(a, b)
    assert c.n == 4 and c.difference == pytest.approx(0.0975)
    assert c.p_value == pytest.approx(2 / 16)  # four positive differences, exact
    assert c.ci[0] <= 0.0975 <= c.ci[1]
    assert c.text().startswith("+0.098 (95 % CI [") and "n = 4" in c.text()


def test_bad_samples_name_the_argument() -> None:
    with pytest.raises(ConfigError, match="differences"):
        sign_flip_test([1.0])
    with pytest.raises(ConfigError, match="pair seed for seed"):
        paired_comparison([1.0, 2.0], [1.0, 2.0, 3.0])
    with pytest.raises(ConfigError, match="level"):
        bootstrap_ci([1.0, 2.0], level=1.0)
    with pytest.raises(ConfigError, match="finite"):
        bootstrap_ci([1.0, float("nan")])


def _scipy_sign_flip(d: np.ndarray, resamples: int = 100_000) -> float:
    from scipy import stats

    return stats.permutation_test((d,), lambda x, axis: x.mean(axis=axis), permutation_type="samples",
                                  vectorized=True, n_resamples=resamples, rng=np.random.default_rng(0)).pvalue


def test_the_exact_sign_flip_test_gives_scipys_permutation_test_p_values() -> None:
    rng = np.random.default_rng(5)
    for _ in range(60):
        n = int(rng.integers(2, 12))
        d = np.round(rng.normal(0.05, 0.05, n), int(rng.integers(2, 5)))  # rounded: ties
        assert sign_flip_test(d) == _scipy_sign_flip(d)
    d16 = np.linspace(-0.3, 1.0, 16)  # 2**16 patterns fit in 100,000 resamples: both enumerate
    assert sign_flip_test(d16) == _scipy_sign_flip(d16)


def test_why_the_sign_flip_test_stays_hand_written() -> None:
    import time

    # 1. A mean of 0 up to float noise: every flip is as extreme, p = 1. SciPy's tie tolerance is
    #    relative to the observed mean (about 1e-18 here), so float noise splits the ties.
    d = np.array([-0.0, -0.04, -0.01, -0.02, 0.05, 0.03, -0.0, -0.02, 0.01])
    assert abs(d.mean()) < 1e-17
    assert sign_flip_test(d) == 1.0 and _scipy_sign_flip(d) < 0.95
    # 2. The report's pinned p-values: 30 seeds, no flip as extreme, "p = 1e-05" (REPORT.md).
    #    SciPy's Monte Carlo two-sided p doubles a tail, so its floor is 2e-05.
    same_sign = np.linspace(0.1, 0.11, 30)
    assert f"{sign_flip_test(same_sign):.2g}" == "1e-05"
    assert f"{_scipy_sign_flip(same_sign):.2g}" == "2e-05"
    from pathlib import Path

    report = (Path(__file__).resolve().parents[1] / "analysis" / "REPORT.md").read_text(encoding="utf-8")
    assert "sign-flip p = 1e-05, n = 30" in report
    # 3. Speed at 16 seeds, enumerated by both (best of three, so a busy machine does not decide it).
    d16 = np.linspace(-0.3, 1.0, 16)

    def best(f) -> float:
        times = []
        for _ in range(3):
            t = time.perf_counter()
            f(d16)
            times.append(time.perf_counter() - t)
        return min(times)

    assert best(_scipy_sign_flip) > 5 * best(sign_flip_test)


def test_the_bootstrap_interval_is_scipys_percentile_bootstrap() -> None:
    from scipy import stats

    rng = np.random.default_rng(7)
    for n in (2, 5, 10, 30):
        x = rng.normal(size=n)
        ci = stats.bootstrap((x,), lambda r, axis: r.mean(axis=axis), method="percentile", n_resamples=10_000,
                             vectorized=True, rng=np.random.default_rng(0)).confidence_interval
        assert bootstrap_ci(x) == (ci.low, ci.high)
        # The hand-written percentile bootstrap drew the same resamples: the same interval up to
        # rounding, so no reported (3-digit) interval moves.
        old = np.quantile(x[np.random.default_rng(0).integers(0, n, size=(10_000, n))].mean(axis=1), [0.025, 0.975])
        np.testing.assert_allclose(bootstrap_ci(x), old, rtol=0, atol=1e-14)
    # A statistic over resamples of shape (resamples, n) still works.
    lo, hi = bootstrap_ci([1.0, 2.0, 3.0, 10.0], statistic=lambda r: np.median(r, axis=1))
    assert 1.0 <= lo <= hi <= 10.0
    # Bit for bit SciPy's, step by step, for another statistic, level and generator too, and on rounded values
    # (ties): every interval the report prints is the one SciPy's bootstrap gives.
    for k, n in enumerate((2, 3, 7, 14, 40, 2, 5, 11)):
        x = np.round(rng.normal(size=n) * 10 ** rng.uniform(-4, 2), 2 + k % 3)
        for level, statistic in ((0.95, None), (0.9, lambda r: np.median(r, axis=1)), (0.5, None), (0.99, None)):
            def vectorized(r, axis=-1, statistic=statistic):
                return r.mean(axis=axis) if statistic is None else statistic(np.atleast_2d(r))

            ci = stats.bootstrap((x,), vectorized, method="percentile", n_resamples=2_000, confidence_level=level,
                                 vectorized=True, rng=np.random.default_rng(k)).confidence_interval
            assert bootstrap_ci(x, statistic=statistic, level=level, resamples=2_000,
                                rng=np.random.default_rng(k)) == (ci.low, ci.high)
