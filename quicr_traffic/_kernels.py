"""Compiled (numba) kernels of the learners in :mod:`quicr_traffic.learners`.

They implement the same rules, with the same draws in the same order, as the
plain numpy reference there (``select_actions`` and ``apply_rule``: TD(0),
Sarsa, Watkins's Q(lambda), Sarsa(lambda), Monte Carlo); a test asserts
bit-identical Q-tables for each. Rewards come from the reward layer: numba
compiles :func:`quicr_traffic.rewards.driver_rewards` itself, so no formula is
copied here.

Speed comes from choices that are invisible in the results:

* one trial at a time, all episodes of a block inside one call, so a trial's
  Q-table (under 1 MB for 500 drivers) stays in the CPU's cache;
* one pass over each driver's Q-table block per episode: the previous
  episode's TD updates are applied just before the driver's next rollout (a
  driver's updates only have to precede its own next action choice);
* drivers rolled out in small groups with the time step as the outer loop, so
  the independent dependency chains of a group overlap in the CPU;
* the action count is a compile-time literal (one specialisation per count),
  so the loops over actions unroll; with a run-time count they cost 2-3x;
* so is the learning rule: the branches of the other rules then compile
  away (as a run-time argument they slowed TD(0) by about a third).

Kernels are cached on disk by numba (compiling takes about 5 s).
"""

from __future__ import annotations

import functools
import hashlib
import inspect
from typing import NamedTuple

import numba
import numpy as np
from numba.extending import register_jitable

from quicr_traffic import rewards

# Compiled code calls the reward layer's own function, not a copy of it.
_driver_rewards = register_jitable(rewards.driver_rewards)

#: Drivers rolled out together; small enough that their Q rows stay in L1.
GROUP = 16


def reward_layer_digest() -> int:
    """A digest of the reward-layer source compiled into the kernels.

    It is passed to every kernel as a literal argument, so it is part of each
    compiled signature: numba's on-disk cache then misses, instead of serving
    a stale kernel, when ``rewards.driver_rewards`` changes. (numba keys its
    cache on the kernel file alone and would not notice an edit there.)
    """
    source = inspect.getsource(rewards.driver_rewards).encode()
    return int.from_bytes(hashlib.sha256(source).digest()[:7], "little")


@register_jitable(inline="always")
def _choose(q, base, u, epsilon, n_actions):
    # The rule of learners.select_actions: explore below epsilon, else the
    # floor(v * ties)-th tied greedy action with v = (u - eps) / (1 - eps).
    last = n_actions - 1
    if u < epsilon:
        return min(int(u / epsilon * n_actions), last)
    best = q[base]
    for a in range(1, n_actions):
        best = max(best, q[base + a])
    first = 0
    ties = 0
    for a in range(last, -1, -1):
        tied = q[base + a] == best
        first = a if tied else first
        ties += tied
    if ties == 1:
        return first
    pick = min(int((u - epsilon) / (1.0 - epsilon) * ties), ties - 1)
    for a in range(n_actions):
        if q[base + a] == best:
            if pick == 0:
                return a
            pick -= 1
    return last  # unreachable: pick < ties


@register_jitable(inline="always")
def _td_step(flat, idx, target, alpha):
    # The one-step update of every model: Q += alpha * (target - Q), with the
    # target of the rule: r_t + max_a Q(s_{t+1}, a) for TD(0), r_t + Q(s_{t+1},
    # a_{t+1}) for Sarsa, the return for Monte Carlo (and 0 future after the
    # last step). The road model's reward is 0 before its last step, so its
    # caller passes the future alone there, and the reward alone at the end:
    # the same floats as the numpy reference's 0 + future and reward + 0.
    flat[idx] += alpha * (target - flat[idx])


# Rule codes of learners.RULES (asserted equal by a test).
Q, SARSA, Q_LAMBDA, TD_LAMBDA, MONTE_CARLO = 0, 1, 2, 3, 4


@register_jitable(inline="always")
def _update_agent(flat, agent_base, states, horizon, roads, actions, i, reward, observes_road, alpha,
                  rule, lam, trace, n_actions):
    # The updates of driver i's last episode under `rule`, in time order: the
    # float operations of the matching numpy function in learners, one driver at a time.
    if rule == Q_LAMBDA or rule == TD_LAMBDA:
        _trace_agent(flat, agent_base, states, horizon, roads, actions, i, reward, observes_road, alpha,
                     rule == Q_LAMBDA, lam, trace, n_actions)
        return
    for t in range(horizon):
        s = roads[i, t] if observes_road else 0
        idx = ((agent_base + t) * states + s) * n_actions + actions[i, t]
        if t + 1 < horizon and rule != MONTE_CARLO:
            s_next = roads[i, t + 1] if observes_road else 0
            nxt = ((agent_base + t + 1) * states + s_next) * n_actions
            if rule == SARSA:
                target = flat[nxt + actions[i, t + 1]]
            else:
                target = flat[nxt]
                for b in range(1, n_actions):
                    target = max(target, flat[nxt + b])
        else:
            # The return: the road model pays its one reward at the last step.
            target = reward
        _td_step(flat, idx, target, alpha)


@register_jitable(inline="always")
def _trace_agent(flat, agent_base, states, horizon, roads, actions, i, reward, observes_road, alpha,
                 watkins, lam, trace, n_actions):
    # learners.lambda_update for driver i: backward view with traces trace[0..T-1].
    for t in range(horizon):
        s = roads[i, t] if observes_road else 0
        idx = ((agent_base + t) * states + s) * n_actions + actions[i, t]
        greedy = True
        if t + 1 < horizon:
            s_next = roads[i, t + 1] if observes_road else 0
            nxt = ((agent_base + t + 1) * states + s_next) * n_actions
            best = flat[nxt]
            for b in range(1, n_actions):
                best = max(best, flat[nxt + b])
            taken = flat[nxt + actions[i, t + 1]]
            greedy = taken == best
            delta = (best if watkins else taken) - flat[idx]
        else:
            delta = reward - flat[idx]
        trace[t] = 1.0
        for k in range(t + 1):
            sk = roads[i, k] if observes_road else 0
            kdx = ((agent_base + k) * states + sk) * n_actions + actions[i, k]
            flat[kdx] += alpha * delta * trace[k]
            trace[k] *= lam
        if watkins and not greedy:
            for k in range(t + 1):
                trace[k] = 0.0


@numba.njit(cache=True, nogil=True)
def train_trial(n_actions, rule, digest, q, u, next_road, observes_road, epsilon, alpha, lam, code, utility,
                share, roads, actions, pending_reward, has_pending, occupancy_out):
    """Run a block of episodes of one trial.

    Args:
        n_actions: actions per state, a compile-time literal (``q.shape[-1]``).
        rule: learning rule (``learners.RULES``), a compile-time literal.
        digest: :func:`reward_layer_digest`, a compile-time literal.
        q: ``(n, T, S, A)`` float64, C-contiguous, updated in place.
        u: ``(E, n, T + 1)`` uniforms; ``[e, i, 0]`` places driver i's start
            road, ``[e, i, t + 1]`` is its action draw at step t.
        next_road: ``(m, A)`` int64 transition table of the road model.
        observes_road: whether the state includes the road (else state 0).
        epsilon, alpha: exploration probability and learning rate.
        lam: trace decay of the trace rules.
        code: reward scheme, ``rewards.SCHEME_CODES``.
        utility, share: ``rewards.reward_tables(n, ...)``, shape ``(m, n + 2)``.
        roads: ``(n, T + 1)`` int64; in: the pending episode's roads; out: the block's last.
        actions: ``(n, T)`` int64; in/out like ``roads``.
        pending_reward: ``(n,)`` final rewards of the episode in ``roads``/``actions``.
        has_pending: whether that episode's updates are still to be applied.
        occupancy_out: out, ``(E, m)`` int64 final occupancy of each episode.

    Returns:
        ``True``: the block's last episode is pending (flush with :func:`update`).
    """
    numba.literally(n_actions)
    numba.literally(rule)
    numba.literally(digest)
    n, horizon, states, _ = q.shape
    m = next_road.shape[0]
    flat = q.reshape(-1)
    road = np.empty(GROUP, dtype=np.int64)
    k = np.empty(m, dtype=np.int64)
    trace = np.zeros(horizon)
    for e in range(u.shape[0]):
        for g0 in range(0, n, GROUP):
            g1 = min(g0 + GROUP, n)
            for i in range(g0, g1):
                if has_pending:
                    _update_agent(flat, i * horizon, states, horizon, roads, actions, i,
                                  pending_reward[i], observes_road, alpha, rule, lam, trace, n_actions)
                r0 = min(int(u[e, i, 0] * m), m - 1)
                road[i - g0] = r0
                roads[i, 0] = r0
            for t in range(horizon):
                for i in range(g0, g1):
                    r = road[i - g0]
                    s = r if observes_road else 0
                    base = ((i * horizon + t) * states + s) * n_actions
                    a = _choose(flat, base, u[e, i, t + 1], epsilon, n_actions)
                    actions[i, t] = a
                    r = next_road[r, a]
                    road[i - g0] = r
                    roads[i, t + 1] = r
        k[:] = 0
        for i in range(n):
            k[roads[i, horizon]] += 1
        pending_reward[:] = _driver_rewards(code, roads[:, horizon].copy(), roads[:, horizon - 1].copy(),
                                            k, utility, share)
        has_pending = True
        occupancy_out[e] = k
    return has_pending


@numba.njit(cache=True, nogil=True)
def update(n_actions, rule, q, roads, actions, final_reward, observes_road, alpha, lam):
    """Apply one pending episode's updates of one trial, in time order."""
    numba.literally(n_actions)
    numba.literally(rule)
    n, horizon, states, _ = q.shape
    flat = q.reshape(-1)
    trace = np.zeros(horizon)
    for i in range(n):
        _update_agent(flat, i * horizon, states, horizon, roads, actions, i,
                      final_reward[i], observes_road, alpha, rule, lam, trace, n_actions)


class Kernels(NamedTuple):
    """Entry points for one action count; they dispatch without literal lookup."""

    train_trial: object
    update: object


@functools.lru_cache(maxsize=None)
def kernels_for(n_actions: int, rule: int = Q) -> Kernels:
    """Entry points with ``n_actions``, the rule and the digest bound as compile-time constants.

    Calling a literal-argument kernel from Python re-resolves its literal types on
    every call (milliseconds); these thin wrappers resolve them once, at their
    own (uncached, sub-second) compilation, and then dispatch like any njit.
    The heavy kernels behind them still come from numba's disk cache.
    """
    digest = reward_layer_digest()

    @numba.njit(nogil=True)
    def train_entry(q, u, next_road, observes_road, epsilon, alpha, lam, code, utility, share,
                    roads, actions, pending_reward, has_pending, occupancy_out):
        return train_trial(n_actions, rule, digest, q, u, next_road, observes_road, epsilon, alpha, lam, code,
                           utility, share, roads, actions, pending_reward, has_pending, occupancy_out)

    @numba.njit(nogil=True)
    def update_entry(q, roads, actions, final_reward, observes_road, alpha, lam):
        update(n_actions, rule, q, roads, actions, final_reward, observes_road, alpha, lam)

    return Kernels(train_trial=train_entry, update=update_entry)
