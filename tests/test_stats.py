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
