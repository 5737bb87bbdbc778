"""Compiled (numba) kernel of :mod:`quicr_traffic.grid_alignment`: every scheme's episode return in many worlds.

A world is one recorded episode with some agents' actions replaced by their
deviations. The kernel replays it through the reward layer's own
:func:`~quicr_traffic.rewards.token_rewards`,
:func:`~quicr_traffic.rewards.token_step_value` and
:func:`~quicr_traffic.rewards.track_sole_observers` (compiled by
:mod:`quicr_traffic._grid_kernels`, not copied), in the engines' order: the
step's rewards, then the per-token state, then the step's tokens marked
observed. Returns and ``G`` are summed step by step from 0.0, as the plain
reference (:func:`quicr_traffic.grid_alignment.episode_returns`) sums them; a
test asserts identical floats.

The worlds are built one at a time from the recorded actions, so memory is
``O(n T)`` whatever the number of worlds; the per-step bookkeeping is
``_grid_kernels``' (agents counted into a scratch array of ``S`` zeros that the
same agents clear afterwards, occupied squares listed in agent order).
"""

from __future__ import annotations

import functools

import numba
import numpy as np
from numba.extending import register_jitable

from quicr_traffic import _grid_kernels

# The reward layer's functions as _grid_kernels registers them for numba (the same Python objects).
_token_rewards = _grid_kernels._token_rewards
_token_step_value = _grid_kernels._token_step_value
_track_sole_observers = _grid_kernels._track_sole_observers
_count_arrivals = _grid_kernels._count_arrivals

#: ``mode`` of :func:`world_returns`: the recorded episodes, each agent's own deviation, every other agent's.
RECORDED, OWN, OTHERS = 0, 1, 2


def source_digest() -> int:
    """The digest of the shared source compiled into this kernel: ``_grid_kernels``' (a literal argument, so that
    numba's disk cache misses when that source changes instead of serving stale machine code)."""
    return _grid_kernels.source_digest()


@register_jitable
def _play(codes, moves, next_square, start, values, per_agent, ret, pos, new, cf, occupied, count, remaining, sole):
    # One world: agents start on `start` and take moves[i, t]; ret[k, i] receives agent i's return under
    # codes[k]; the value G is returned. Scratch arrays: pos, new, cf, occupied (n,); count (S,) all zeros on
    # entry and on exit; remaining (S,) float; sole (S,) int.
    n, horizon = moves.shape
    remaining[:] = values
    sole[:] = -1
    pos[:] = start
    ret[:, :] = 0.0
    total = 0.0
    for t in range(horizon):
        for i in range(n):
            s = pos[i]
            new[i] = next_square[s, moves[i, t]]
            cf[i] = next_square[s, 0]  # dl's counterfactual: action 0 (right) from the previous square
        o = _count_arrivals(new, count, occupied)
        seen = occupied[:o]
        for k in range(codes.shape[0]):
            r = _token_rewards(codes[k], new, cf, count, seen, remaining, per_agent, sole, values)
            for i in range(n):
                ret[k, i] += r[i]
        total += _token_step_value(seen, remaining, count, per_agent)
        _track_sole_observers(sole, new, count, seen, remaining)
        for i in range(n):
            count[new[i]] = 0
            pos[i] = new[i]
        for j in range(o):
            remaining[occupied[j]] = 0.0
    return total


@numba.njit(cache=True, nogil=True)
def world_returns(digest, codes, actions, dev_step, dev_action, mode, next_square, start, values, per_agent,
                  returns, value):
    """Episode returns of the recorded or deviated worlds of a batch of episodes.

    Args:
        digest: :func:`source_digest`, a compile-time literal.
        codes: ``rewards.SCHEME_CODES`` of the schemes, int64, shape ``(K,)``.
        actions: recorded actions, int64, shape ``(E, n, T)``.
        dev_step, dev_action: one deviation per (episode, agent), int64, shape ``(E, n)`` (unread for RECORDED).
        mode: RECORDED (one world per episode), OWN (world ``(e, w)``: agent ``w`` deviates) or OTHERS (world
            ``(e, w)``: every agent but ``w`` deviates, ``w`` keeps its actions).
        next_square: int64 transition table, shape ``(S, 4)``.
        start: the common start square.
        values: the token values, shape ``(S,)``.
        per_agent: ``[grid] token_pay = "per_agent"``.
        returns: out, shape ``(E, n, K)``: RECORDED, ``[e, i, k]`` agent ``i``'s return; OWN and OTHERS, agent
            ``w``'s return in world ``(e, w)``.
        value: out, ``G`` of each world, shape ``(E, 1)`` (RECORDED) or ``(E, n)``.
    """
    numba.literally(digest)
    episodes, n, horizon = actions.shape
    squares = values.shape[0]
    moves = np.empty((n, horizon), dtype=np.int64)
    pos = np.empty(n, dtype=np.int64)
    new = np.empty(n, dtype=np.int64)
    cf = np.empty(n, dtype=np.int64)
    occupied = np.empty(n, dtype=np.int64)
    count = np.zeros(squares, dtype=np.int64)
    remaining = np.empty(squares)
    sole = np.empty(squares, dtype=np.int64)
    ret = np.empty((codes.shape[0], n))
    worlds = 1 if mode == RECORDED else n
    for e in range(episodes):
        for w in range(worlds):
            moves[:, :] = actions[e]
            if mode == OWN:
                moves[w, dev_step[e, w]] = dev_action[e, w]
            elif mode == OTHERS:
                for j in range(n):
                    if j != w:
                        moves[j, dev_step[e, j]] = dev_action[e, j]
            total = _play(codes, moves, next_square, start, values, per_agent, ret, pos, new, cf, occupied, count,
                          remaining, sole)
            if mode == RECORDED:
                for i in range(n):
                    for k in range(codes.shape[0]):
                        returns[e, i, k] = ret[k, i]
                value[e, 0] = total
            else:
                for k in range(codes.shape[0]):
                    returns[e, w, k] = ret[k, w]
                value[e, w] = total


@functools.lru_cache(maxsize=None)
def kernel():
    """:func:`world_returns` with the digest bound as a compile-time constant (as ``_grid_kernels.grid_kernel``):
    called from Python with a literal argument, numba would type the call anew every time."""
    digest = source_digest()

    @numba.njit(nogil=True)
    def entry(codes, actions, dev_step, dev_action, mode, next_square, start, values, per_agent, returns, value):
        world_returns(digest, codes, actions, dev_step, dev_action, mode, next_square, start, values, per_agent,
                      returns, value)

    return entry
