"""The random stream of a training trial on the abstract model: counter-based SplitMix64.

Every draw of a trial is a pure function of the trial's 64-bit key and the
draw's position, so the compiled kernel generates each uniform where it uses
it (no array of draws is written to memory and read back) and the numpy
reference computes the very same uniforms, vectorised, from the same formula
(:func:`uniform`, which numba compiles as it stands, like the reward layer).

Position ``c`` of driver ``i``'s column ``j`` in episode ``e`` is
``c = (e * n + i) * (T + 1) + j``: column 0 places the driver's start road and
column ``t + 1`` is its action draw at step ``t``. Uniform ``c`` is output
``c + 1`` of SplitMix64 (Steele, Lea and Flood 2014; the generator that seeds
xoshiro) started at the key: ``z = key + (c + 1) * 0x9E3779B97F4A7C15``,
mixed by Stafford's variant-13 finaliser, whose top 53 bits times ``2**-53``
are a double in ``[0, 1)`` (exact: no rounding anywhere). A stream is therefore
independent of how episodes are cut into blocks, and a shorter run is a prefix
of a longer one.

The key is the first word of the trial's ``numpy.random.SeedSequence`` (run seed,
spawn key ``(trial,)``): trial ``i``'s draws depend only on ``(seed, i)``.
"""

from __future__ import annotations

from typing import Final

import numpy as np
from numpy.typing import NDArray

#: SplitMix64's increment (the golden ratio in 64 bits) and its finaliser's constants.
GAMMA: Final = np.uint64(0x9E3779B97F4A7C15)
MIX1: Final = np.uint64(0xBF58476D1CE4E5B9)
MIX2: Final = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11, _ONE = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11), np.uint64(1)
#: 2**-53: the top 53 bits of a word, scaled into [0, 1).
UNIT: Final = 2.0**-53


def splitmix64(key, counter):
    """Output ``counter + 1`` of SplitMix64 started at ``key`` (uint64 scalars or arrays)."""
    z = key + (counter + _ONE) * GAMMA
    z = (z ^ (z >> _S30)) * MIX1
    z = (z ^ (z >> _S27)) * MIX2
    return z ^ (z >> _S31)


def uniform(key, counter):
    """Uniform number ``counter`` of the stream ``key``: a double in ``[0, 1)``.

    Written once for both engines: numpy evaluates it over arrays of counters,
    and the kernel (:mod:`quicr_traffic._kernels`) compiles this very function.
    """
    return (splitmix64(key, counter) >> _S11) * UNIT


def trial_key(seed_sequence: np.random.SeedSequence) -> np.uint64:
    """A trial's stream key: the first 64-bit word of its seed sequence."""
    return seed_sequence.generate_state(1, np.uint64)[0]


def episode_draws(key: np.uint64, first: int, count: int, drivers: int, width: int) -> NDArray[np.float64]:
    """The uniforms of episodes ``first .. first + count - 1``, shape ``(count, drivers, width)``.

    ``width`` is ``T + 1``: column 0 places the start road, column ``t + 1`` is step ``t``'s draw.
    """
    start = first * drivers * width
    counters = np.arange(start, start + count * drivers * width, dtype=np.uint64)
    with np.errstate(over="ignore"):  # arithmetic modulo 2**64 is the definition
        return uniform(np.uint64(key), counters).reshape(count, drivers, width)


def start_draws(key: np.uint64, first: int, count: int, drivers: int, width: int) -> NDArray[np.float64]:
    """Column 0 of :func:`episode_draws` alone (the start-road draws), shape ``(count, drivers)``."""
    counters = (np.arange(first * drivers, (first + count) * drivers, dtype=np.uint64) * np.uint64(width))
    with np.errstate(over="ignore"):
        return uniform(np.uint64(key), counters).reshape(count, drivers)
