"""The abstract model's counter-based random stream (quicr_traffic.streams)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from quicr_traffic.learners import trial_keys, trial_seeds
from quicr_traffic.streams import UNIT, episode_draws, splitmix64, start_draws, trial_key, uniform


def test_splitmix64_matches_the_reference_generator() -> None:
    # The first outputs of Vigna's splitmix64.c seeded with 1234567.
    expected = [6457827717110365317, 3203168211198807973, 9817491932198370423,
                4593380528125082431, 16408922859458223821]
    got = splitmix64(np.uint64(1234567), np.arange(5, dtype=np.uint64))
    assert got.dtype == np.uint64
    assert got.tolist() == expected


def test_a_uniform_is_the_top_53_bits_of_the_word() -> None:
    counters = np.arange(1000, dtype=np.uint64)
    words = splitmix64(np.uint64(99), counters)
    u = uniform(np.uint64(99), counters)
    assert u.dtype == np.float64
    np.testing.assert_array_equal(u, (words >> np.uint64(11)).astype(np.float64) * UNIT)
    assert u.min() >= 0.0 and u.max() < 1.0


def test_episode_draws_are_laid_out_episode_driver_column() -> None:
    key = np.uint64(12345)
    draws = episode_draws(key, 2, 3, 4, 5)
    assert draws.shape == (3, 4, 5)
    # Episode 2 + e, driver i, column j is counter ((2 + e) * 4 + i) * 5 + j.
    with np.errstate(over="ignore"):  # numpy flags wrap-around on scalars only
        assert draws[1, 2, 3] == uniform(key, np.uint64(((2 + 1) * 4 + 2) * 5 + 3))
    np.testing.assert_array_equal(start_draws(key, 2, 3, 4, 5), draws[:, :, 0])


@settings(max_examples=30, deadline=None)
@given(first=st.integers(0, 50), count=st.integers(1, 20), drivers=st.integers(1, 9), width=st.integers(1, 9))
def test_any_block_is_a_slice_of_the_whole_stream(first: int, count: int, drivers: int, width: int) -> None:
    key = np.uint64(7)
    whole = episode_draws(key, 0, first + count, drivers, width)
    np.testing.assert_array_equal(episode_draws(key, first, count, drivers, width), whole[first:])


def test_the_stream_looks_uniform_and_uncorrelated() -> None:
    u = episode_draws(trial_keys(0, [0])[0], 0, 200, 500, 9).ravel()  # 900,000 draws
    counts = np.histogram(u, bins=100, range=(0.0, 1.0))[0]
    expected = u.size / 100
    chi2 = float(((counts - expected) ** 2 / expected).sum())
    assert chi2 < 160  # 99 degrees of freedom: P(chi2 > 160) < 1e-4
    assert abs(u.mean() - 0.5) < 5 * np.sqrt(1 / 12 / u.size)
    lag1 = np.corrcoef(u[:-1], u[1:])[0, 1]
    assert abs(lag1) < 5 / np.sqrt(u.size)


def test_a_trials_key_depends_on_the_run_seed_and_its_index_alone() -> None:
    keys = trial_keys(3, [0, 1, 2])
    assert keys[2] == trial_keys(3, [2])[0] == trial_key(trial_seeds(3, [2])[0])
    assert len({int(k) for k in keys}) == 3
    assert trial_keys(4, [0])[0] != keys[0]


def test_the_kernel_compiles_the_same_uniform() -> None:
    import numba

    from quicr_traffic import _kernels

    @numba.njit
    def compiled(key, n):
        out = np.empty(n)
        for c in range(n):
            out[c] = _kernels._uniform(key, np.uint64(c))
        return out

    key = trial_keys(11, [4])[0]
    np.testing.assert_array_equal(compiled(key, 5000), uniform(key, np.arange(5000, dtype=np.uint64)))
