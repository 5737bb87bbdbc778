"""Compiled (numba) kernel of the grid-world learners in :mod:`quicr_traffic.learners`.

The same rule as the road model's kernel, and the same pieces: the action
choice (``_kernels._choose``) and the TD(0) step (``_kernels._td_step``) are
shared, and the rewards are the reward layer's own
:func:`quicr_traffic.rewards.token_rewards`, compiled here. The grid world
differs only in paying a reward at every step, so its updates run online, one
step at a time, rather than once per episode. The numpy reference there
(``play_grid_episode``) consumes the same draws in the same order; a test
asserts bit-identical Q-tables.

The per-step bookkeeping is O(n): agents per square are counted into a
scratch array of ``S`` zeros and cleared by the same agents afterwards, and
the occupied squares are listed as their first agent arrives.
"""

from __future__ import annotations

import functools
import hashlib
import inspect

import numba
import numpy as np
from numba.extending import register_jitable

from quicr_traffic import _kernels, rewards

_token_rewards = register_jitable(rewards.token_rewards)
_token_step_value = register_jitable(rewards.token_step_value)
_choose = _kernels._choose
_td_step = _kernels._td_step

#: Moves per state (right, up, left, down); a literal so the loops over actions unroll.
N_ACTIONS = 4


def source_digest() -> int:
    """A digest of the shared source compiled into this kernel (a literal argument; see ``_kernels``)."""
    parts = (rewards.token_rewards, rewards.token_step_value, _kernels._choose, _kernels._td_step)
    source = "".join(inspect.getsource(getattr(f, "py_func", f)) for f in parts).encode()
    return int.from_bytes(hashlib.sha256(source).digest()[:7], "little")


@numba.njit(cache=True, nogil=True)
def train_grid_trial(digest, q, u, next_square, start, values, epsilon, alpha, code, visit_from,
                     value_out, visits):
    """Run a block of episodes of one trial on the grid world.

    Args:
        digest: :func:`source_digest`, a compile-time literal.
        q: ``(n, L, S, 4)`` float64, C-contiguous, updated in place; ``L = T``
            layers when the state includes the step index, else ``L = 1``.
        u: ``(E, n, T)`` uniforms; ``[e, i, t]`` is agent i's action draw at step t.
        next_square: ``(S, 4)`` int64 transition table.
        start: the common start square.
        values: ``(S,)`` token values.
        epsilon, alpha: exploration probability and learning rate.
        code: reward scheme, ``rewards.SCHEME_CODES`` (0..3).
        visit_from: episodes ``e >= visit_from`` of this block add to ``visits``.
        value_out: out, ``(E,)`` the episode values ``G``.
        visits: ``(S,)`` int64, agent-steps spent on each square, accumulated.
    """
    numba.literally(digest)
    n, layers, squares, _ = q.shape
    horizon = u.shape[2]
    timed = layers > 1
    flat = q.reshape(-1)
    pos = np.empty(n, dtype=np.int64)
    new = np.empty(n, dtype=np.int64)
    cf = np.empty(n, dtype=np.int64)
    act = np.empty(n, dtype=np.int64)
    occupied = np.empty(n, dtype=np.int64)
    count = np.zeros(squares, dtype=np.int64)
    remaining = np.empty(squares)
    for e in range(u.shape[0]):
        remaining[:] = values
        pos[:] = start
        total = 0.0
        for t in range(horizon):
            layer = t if timed else 0
            after = t + 1 if timed else 0
            for i in range(n):
                s = pos[i]
                a = _choose(flat, ((i * layers + layer) * squares + s) * N_ACTIONS, u[e, i, t], epsilon, N_ACTIONS)
                act[i] = a
                new[i] = next_square[s, a]
                cf[i] = next_square[s, 0]
            o = 0
            for i in range(n):
                x = new[i]
                if count[x] == 0:
                    occupied[o] = x
                    o += 1
                count[x] += 1
            seen = occupied[:o]
            r = _token_rewards(code, new, cf, count, seen, remaining)
            total += _token_step_value(seen, remaining)
            last = t + 1 == horizon
            for i in range(n):
                future = 0.0
                if not last:
                    nxt = ((i * layers + after) * squares + new[i]) * N_ACTIONS
                    future = flat[nxt]
                    for b in range(1, N_ACTIONS):
                        future = max(future, flat[nxt + b])
                _td_step(flat, ((i * layers + layer) * squares + pos[i]) * N_ACTIONS + act[i], r[i] + future, alpha)
                count[new[i]] = 0
                pos[i] = new[i]
                if e >= visit_from:
                    visits[new[i]] += 1
            for j in range(o):
                remaining[occupied[j]] = 0.0
        value_out[e] = total


@functools.lru_cache(maxsize=None)
def grid_kernel():
    """The entry point with the digest bound as a compile-time constant (see ``_kernels.kernels_for``)."""
    digest = source_digest()

    @numba.njit(nogil=True)
    def entry(q, u, next_square, start, values, epsilon, alpha, code, visit_from, value_out, visits):
        train_grid_trial(digest, q, u, next_square, start, values, epsilon, alpha, code, visit_from,
                         value_out, visits)

    return entry
