"""Compiled (numba) kernel of the grid-world learners in :mod:`quicr_traffic.learners`.

The same rule as the road model's kernel, and the same pieces: the action
choice (``_kernels._choose``), the TD(0) step (``_kernels._td_step``) and the
trace rules' update (``_kernels._apply_traces``) are shared, and the rewards
are the reward layer's own :func:`quicr_traffic.rewards.token_rewards`,
compiled here. The grid world differs only in paying a reward at every step,
so its TD(0) updates (rule ``q``, the seed's) run online, one step at a time,
with the target ``r + gamma max_a Q(s', a)`` (``[grid] discount``; ``gamma = 1``,
the default, is the undiscounted rule, bit for bit, since ``1.0 * x == x``).
The other rules of ``learners.RULES`` record the episode and apply its
updates at its end (:func:`_update_agent`, the float operations of
``learners.apply_rule`` with a reward at every step); with the step index in
the state that equals online, as on the road model. The rule is a
compile-time literal, as in ``_kernels``. The numpy reference
(``play_grid_episode``) consumes the same draws in the same order; a test
asserts bit-identical Q-tables for each rule.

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

from quicr_traffic import _kernels, rewards, traces

_token_rewards = register_jitable(rewards.token_rewards)
_token_step_value = register_jitable(rewards.token_step_value)
_track_sole_observers = register_jitable(rewards.track_sole_observers)
#: ``rewards.SCHEME_CODES["quicr_episode"]``, the one scheme with per-token state to advance.
QUICR_EPISODE = rewards.SCHEME_CODES["quicr_episode"]
_choose = _kernels._choose
_td_step = _kernels._td_step
_apply_traces = _kernels._apply_traces
Q, SARSA, Q_LAMBDA, TD_LAMBDA, MONTE_CARLO = (_kernels.Q, _kernels.SARSA, _kernels.Q_LAMBDA, _kernels.TD_LAMBDA,
                                              _kernels.MONTE_CARLO)

#: Moves per state (right, up, left, down); a literal so the loops over actions unroll.
N_ACTIONS = 4


def source_digest() -> int:
    """A digest of the shared source compiled into this kernel (a literal argument; see ``_kernels``)."""
    parts = (rewards.token_rewards, rewards.token_step_value, rewards.track_sole_observers, _count_arrivals,
             _kernels._choice, _kernels._choose, _kernels._td_step, _kernels._apply_traces, traces.trace_sums)
    source = "".join(inspect.getsource(getattr(f, "py_func", f)) for f in parts).encode()
    return int.from_bytes(hashlib.sha256(source).digest()[:7], "little")


@register_jitable(inline="always")
def _count_arrivals(new, count, occupied):
    """Count the agents on each square they moved to (``count``, a scratch array of zeros the caller clears by the
    same agents afterwards) and list the occupied squares in ``occupied`` as their first agent arrives; returns how
    many squares are occupied."""
    o = 0
    for i in range(new.shape[0]):
        x = new[i]
        if count[x] == 0:
            occupied[o] = x
            o += 1
        count[x] += 1
    return o


@register_jitable(inline="always")
def _update_agent(flat, i, layers, squares, horizon, path, acts, rew, alpha, rule, lam, first_visit, where, step,
                  decay, ret):
    # learners.apply_rule for agent i's recorded episode (rules other than the online q):
    # path (n, T + 1) squares, acts (n, T), rew (n, T) step rewards; layer t, or 0 untimed.
    timed = layers > 1
    traced = rule == Q_LAMBDA or rule == TD_LAMBDA
    if rule == MONTE_CARLO:
        g = rew[i, horizon - 1]
        ret[horizon - 1] = g
        for t in range(horizon - 2, -1, -1):
            g = g + rew[i, t]  # the order of numpy's cumsum over the reversed rewards
            ret[t] = g
    for t in range(horizon):
        layer = t if timed else 0
        idx = ((i * layers + layer) * squares + path[i, t]) * N_ACTIONS + acts[i, t]
        if rule == MONTE_CARLO:
            if first_visit:
                seen = False
                for k in range(t):
                    if (k if timed else 0) == layer and path[i, k] == path[i, t] and acts[i, k] == acts[i, t]:
                        seen = True
                if seen:
                    continue
            _td_step(flat, idx, ret[t], alpha)
            continue
        future = 0.0
        greedy = True
        if t + 1 < horizon:
            nxt = ((i * layers + (t + 1 if timed else 0)) * squares + path[i, t + 1]) * N_ACTIONS
            best = flat[nxt]
            for b in range(1, N_ACTIONS):
                best = max(best, flat[nxt + b])
            taken = flat[nxt + acts[i, t + 1]]
            greedy = taken == best
            future = taken if rule == SARSA or rule == TD_LAMBDA else best
        if rule == SARSA:
            _td_step(flat, idx, rew[i, t] + future, alpha)
            continue
        # Q(lambda) / Sarsa(lambda): learners.lambda_update. Nothing is written until
        # every error is known, so each reads the table the episode was played with.
        where[t] = idx
        step[t] = alpha * (rew[i, t] + future - flat[idx])
        decay[t] = lam if greedy or rule == TD_LAMBDA else 0.0
    if traced:
        _apply_traces(flat, where, step, decay)


@numba.njit(cache=True, nogil=True)
def train_grid_trial(rule, digest, q, u, next_square, start, values, epsilon, alpha, lam, first_visit, code,
                     per_agent, visit_from, value_out, visits, gamma):
    """Run a block of episodes of one trial on the grid world.

    Args:
        rule: learning rule (``learners.RULES``), a compile-time literal.
        digest: :func:`source_digest`, a compile-time literal.
        q: ``(n, L, S, 4)`` float64, C-contiguous, updated in place; ``L = T``
            layers when the state includes the step index, else ``L = 1``.
        u: ``(E, n, T)`` uniforms; ``[e, i, t]`` is agent i's action draw at step t.
        next_square: ``(S, 4)`` int64 transition table.
        start: the common start square.
        values: ``(S,)`` token values.
        epsilon, alpha: exploration probability and learning rate.
        lam: trace decay of the trace rules.
        first_visit: first-visit Monte Carlo (a square may recur when the state has no step index).
        code: reward scheme, ``rewards.SCHEME_CODES`` of one of ``rewards.GRID_SCHEMES``.
        per_agent: a token pays once per agent on it (eq. 11 read literally, ``[grid] token_pay``).
        visit_from: episodes ``e >= visit_from`` of this block add to ``visits``.
        value_out: out, ``(E,)`` the episode values ``G``.
        visits: ``(S,)`` int64, agent-steps spent on each square, accumulated.
        gamma: the discount of rule ``q``'s target, in ``(0, 1]`` (the trainer refuses it below 1 for the other
            rules, whose end-of-episode updates are undiscounted).
    """
    numba.literally(rule)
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
    sole = np.empty(squares, dtype=np.int64)  # quicr_episode's per-token state (rewards.track_sole_observers)
    online = rule == Q
    # The recorded episode of the rules applied at its end.
    path = np.empty((n, horizon + 1), dtype=np.int64)
    acts = np.empty((n, horizon), dtype=np.int64)
    rew = np.empty((n, horizon))
    where = np.zeros(horizon, dtype=np.int64)
    step = np.zeros(horizon)
    decay = np.empty(horizon)
    ret = np.empty(horizon)
    for e in range(u.shape[0]):
        remaining[:] = values
        sole[:] = -1
        pos[:] = start
        total = 0.0
        for t in range(horizon):
            layer = t if timed else 0
            after = t + 1 if timed else 0
            for i in range(n):
                s = pos[i]
                a = _choose(flat, ((i * layers + layer) * squares + s) * N_ACTIONS, u[e, i, t], epsilon, N_ACTIONS)
                act[i] = a
                path[i, t] = s
                acts[i, t] = a
                new[i] = next_square[s, a]
                cf[i] = next_square[s, 0]
            o = _count_arrivals(new, count, occupied)
            seen = occupied[:o]
            r = _token_rewards(code, new, cf, count, seen, remaining, per_agent, sole, values)
            total += _token_step_value(seen, remaining, count, per_agent)
            if code == QUICR_EPISODE:
                _track_sole_observers(sole, new, count, seen, remaining)
            last = t + 1 == horizon
            for i in range(n):
                if online:
                    future = 0.0
                    if not last:
                        nxt = ((i * layers + after) * squares + new[i]) * N_ACTIONS
                        future = flat[nxt]
                        for b in range(1, N_ACTIONS):
                            future = max(future, flat[nxt + b])
                    _td_step(flat, ((i * layers + layer) * squares + pos[i]) * N_ACTIONS + act[i],
                             r[i] + gamma * future, alpha)
                else:
                    rew[i, t] = r[i]
                count[new[i]] = 0
                pos[i] = new[i]
                if e >= visit_from:
                    visits[new[i]] += 1
            for j in range(o):
                remaining[occupied[j]] = 0.0
        if not online:
            for i in range(n):
                path[i, horizon] = pos[i]
                _update_agent(flat, i, layers, squares, horizon, path, acts, rew, alpha, rule, lam, first_visit,
                              where, step, decay, ret)
        value_out[e] = total


@functools.lru_cache(maxsize=None)
def grid_kernel(rule: int = Q):
    """The entry point with the rule and the digest bound as compile-time constants (see ``_kernels.kernels_for``)."""
    digest = source_digest()

    @numba.njit(nogil=True)
    def entry(q, u, next_square, start, values, epsilon, alpha, lam, first_visit, code, per_agent, visit_from,
              value_out, visits, gamma):
        train_grid_trial(rule, digest, q, u, next_square, start, values, epsilon, alpha, lam, first_visit, code,
                         per_agent, visit_from, value_out, visits, gamma)

    return entry
