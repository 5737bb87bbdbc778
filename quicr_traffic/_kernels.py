"""Compiled (numba) kernels of the learners in :mod:`quicr_traffic.learners`.

They implement the same rules, with the same uniforms in the same order, as the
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
  away (as a run-time argument they slowed TD(0) by about a third);
* the uniforms are generated where they are used, from the trial's
  counter-based stream (:mod:`quicr_traffic.streams`), instead of being drawn
  into an array by numpy, written to memory and read back;
* each choice keeps its flat index, its row's maximum and (for the rules that
  need it) the chosen value, so the next episode's updates read no Q row but
  the entry they write.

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

from quicr_traffic import rewards, streams, traces

# Compiled code calls the reward layer's, the stream's and the traces' own functions, not copies of them.
_driver_rewards = register_jitable(rewards.driver_rewards)
_trace_sums = register_jitable(inline="always")(traces.trace_sums)
register_jitable(inline="always")(streams.splitmix64)  # so that streams.uniform compiles as written
_uniform = register_jitable(inline="always")(streams.uniform)

#: Drivers rolled out together; small enough that their Q rows stay in L1.
GROUP = 16


def reward_layer_digest() -> int:
    """A digest of the reward-layer, random-stream and trace-sum source compiled into the kernels.

    It is passed to every kernel as a literal argument, so it is part of each
    compiled signature: numba's on-disk cache then misses, instead of serving
    a stale kernel, when ``rewards.driver_rewards``, ``streams.uniform`` or ``traces.trace_sums`` changes.
    (numba keys its cache on the kernel file alone and would not notice an edit there.)
    """
    source = "".join(inspect.getsource(f) for f in (rewards.driver_rewards, streams.splitmix64, streams.uniform,
                                                         traces.trace_sums))
    source = source.encode()
    return int.from_bytes(hashlib.sha256(source).digest()[:7], "little")


@register_jitable(inline="always")
def _choice(q, base, u, epsilon, n_actions):
    # The rule of learners.select_actions: explore below epsilon, else the
    # floor(v * ties)-th tied greedy action with v = (u - eps) / (1 - eps).
    # Returns (action, max_a q[base + a]): the road kernel keeps the maximum
    # as the next update's TD(0) target (see train_trial).
    last = n_actions - 1
    best = q[base]
    for a in range(1, n_actions):
        best = max(best, q[base + a])
    if u < epsilon:
        return min(int(u / epsilon * n_actions), last), best
    first = 0
    ties = 0
    for a in range(last, -1, -1):
        tied = q[base + a] == best
        first = a if tied else first
        ties += tied
    if ties == 1:
        return first, best
    pick = min(int((u - epsilon) / (1.0 - epsilon) * ties), ties - 1)
    for a in range(n_actions):
        if q[base + a] == best:
            if pick == 0:
                return a, best
            pick -= 1
    return last, best  # unreachable: pick < ties


@register_jitable(inline="always")
def _choose(q, base, u, epsilon, n_actions):
    # The action alone (the grid kernel's entry to the rule).
    return _choice(q, base, u, epsilon, n_actions)[0]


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
def _update_agent(flat, idx, best, taken, i, horizon, reward, alpha, rule, lam, step, decay):
    # The updates of driver i's last episode under `rule`, in time order: the
    # float operations of the matching numpy function in learners, one driver
    # at a time. idx[i, t] is the flat index of (t, s_t, a_t); best[i, t] and
    # taken[i, t] are max_a Q(s_t, a) and Q(s_t, a_t) as the rollout saw them,
    # which are the values the reference reads here: only this driver's own
    # updates touch its rows, and step t's update reads layer t + 1 before any
    # update of the episode has written it.
    if rule == Q_LAMBDA or rule == TD_LAMBDA:
        _trace_agent(flat, idx, best, taken, i, horizon, reward, alpha, rule == Q_LAMBDA, lam, step, decay)
        return
    for t in range(horizon):
        if t + 1 < horizon and rule != MONTE_CARLO:
            target = taken[i, t + 1] if rule == SARSA else best[i, t + 1]
        else:
            # The return: the road model pays its one reward at the last step.
            target = reward
        _td_step(flat, idx[i, t], target, alpha)


@register_jitable(inline="always")
def _trace_agent(flat, idx, best, taken, i, horizon, reward, alpha, watkins, lam, step, decay):
    # learners.lambda_update for driver i. Its errors read the table the episode
    # was played with: the rollout's best and taken, and Q(s_t, a_t) itself, which
    # no other step's entry aliases (the state carries the step). The reward-less
    # steps pass the future alone, as in _td_step. decay stays lam for Sarsa(lambda).
    for t in range(horizon):
        if t + 1 < horizon:
            step[t] = alpha * ((best[i, t + 1] if watkins else taken[i, t + 1]) - flat[idx[i, t]])
            if watkins:
                decay[t] = lam if taken[i, t + 1] == best[i, t + 1] else 0.0
        else:
            step[t] = alpha * (reward - flat[idx[i, t]])
    _apply_traces(flat, idx[i], step, decay)


@register_jitable(inline="always")
def _apply_traces(flat, where, step, decay):
    # The trace rules' update of one agent's episode, shared by the road and grid
    # kernels: traces.trace_sums turns the scaled errors step[t] into the entries'
    # totals, and entry where[k] gets its total in time order, the reference's
    # order (with a recurring entry, on the untimed grid, the order is part of the result).
    _trace_sums(step, decay)
    for k in range(step.shape[0]):
        flat[where[k]] += step[k]


@numba.njit(cache=True, nogil=True)
def train_trial(n_actions, rule, digest, q, key, first, count, next_road, observes_road, epsilon, alpha, lam,
                code, utility, share, idx, best, taken, pending_reward, has_pending, occupancy_out):
    """Run a block of episodes of one trial, drawing its uniforms from the trial's stream.

    Args:
        n_actions: actions per state, a compile-time literal (``q.shape[-1]``).
        rule: learning rule (``learners.RULES``), a compile-time literal.
        digest: :func:`reward_layer_digest`, a compile-time literal.
        q: ``(n, T, S, A)`` float64, C-contiguous, updated in place.
        key: the trial's stream key (``streams.trial_key``), uint64.
        first, count: the block is episodes ``first .. first + count - 1`` of the trial.
        next_road: ``(m, A)`` int64 transition table of the road model.
        observes_road: whether the state includes the road (else state 0).
        epsilon, alpha: exploration probability and learning rate.
        lam: trace decay of the trace rules.
        code: reward scheme, ``rewards.SCHEME_CODES``.
        utility, share: ``rewards.reward_tables(n, ...)``, shape ``(m, n + 2)``.
        idx: ``(n, T)`` int64; in: the pending episode's flat indices of ``(t, s_t, a_t)``; out: the block's last.
        best, taken: ``(n, T)`` float64, ``max_a Q(s_t, a)`` and ``Q(s_t, a_t)`` at those choices; in/out like ``idx``.
        pending_reward: ``(n,)`` final rewards of the episode in ``idx``.
        has_pending: whether that episode's updates are still to be applied.
        occupancy_out: out, ``(count, m)`` int64 final occupancy of each episode.

    Returns:
        ``True``: the block's last episode is pending (flush with :func:`update`).
    """
    numba.literally(n_actions)
    numba.literally(rule)
    numba.literally(digest)
    n, horizon, states, _ = q.shape
    m = next_road.shape[0]
    width = horizon + 1
    flat = q.reshape(-1)
    road = np.empty(GROUP, dtype=np.int64)
    final = np.empty(n, dtype=np.int64)
    before = np.empty(n, dtype=np.int64)
    k = np.empty(m, dtype=np.int64)
    step = np.zeros(horizon)
    decay = np.full(horizon, lam)
    # The one-step rules' update of step t touches layer t alone, so it is applied just
    # before the choice at step t reads that layer (fused: one pass over idx/best instead
    # of two); the trace rules need the whole episode's errors first.
    fused = rule == Q or rule == SARSA or rule == MONTE_CARLO
    for e in range(count):
        episode_base = (first + e) * n
        for g0 in range(0, n, GROUP):
            g1 = min(g0 + GROUP, n)
            for i in range(g0, g1):
                if has_pending and not fused:
                    _update_agent(flat, idx, best, taken, i, horizon, pending_reward[i], alpha, rule, lam, step,
                                  decay)
                u0 = _uniform(key, np.uint64((episode_base + i) * width))
                road[i - g0] = min(int(u0 * m), m - 1)
            for t in range(horizon):
                if fused and has_pending:
                    for i in range(g0, g1):
                        # _update_agent's step t: it reads the pending episode's entries t and
                        # t + 1 of idx/best/taken, which the choices below have not yet overwritten.
                        if t + 1 < horizon and rule != MONTE_CARLO:
                            target = taken[i, t + 1] if rule == SARSA else best[i, t + 1]
                        else:
                            target = pending_reward[i]
                        _td_step(flat, idx[i, t], target, alpha)
                for i in range(g0, g1):
                    r = road[i - g0]
                    base = ((i * horizon + t) * states + (r if observes_road else 0)) * n_actions
                    u = _uniform(key, np.uint64((episode_base + i) * width + t + 1))
                    a, top = _choice(flat, base, u, epsilon, n_actions)
                    idx[i, t] = base + a
                    best[i, t] = top
                    if rule != Q and rule != MONTE_CARLO:
                        taken[i, t] = flat[base + a]
                    if t + 1 == horizon:
                        before[i] = r
                    road[i - g0] = next_road[r, a]
            for i in range(g0, g1):
                final[i] = road[i - g0]
        k[:] = 0
        for i in range(n):
            k[final[i]] += 1
        pending_reward[:] = _driver_rewards(code, final, before, k, utility, share)
        has_pending = True
        occupancy_out[e] = k
    return has_pending


@numba.njit(cache=True, nogil=True)
def update(rule, q, idx, best, taken, final_reward, alpha, lam):
    """Apply one pending episode's updates of one trial, in time order."""
    numba.literally(rule)
    n, horizon = idx.shape
    flat = q.reshape(-1)
    step = np.zeros(horizon)
    decay = np.full(horizon, lam)
    for i in range(n):
        _update_agent(flat, idx, best, taken, i, horizon, final_reward[i], alpha, rule, lam, step, decay)


class Kernels(NamedTuple):
    """Entry points for one action count; they dispatch without literal lookup."""

    train_trial: object
    update: object


@functools.lru_cache(maxsize=None)
def kernels_for(n_actions: int, rule: int = Q) -> Kernels:
    """Entry points with ``n_actions``, the rule and the digest bound as compile-time constants.

    Calling a literal-argument kernel from Python re-resolves its literal types on
    every call (60 ms at 500 drivers); these thin wrappers resolve them once and
    then dispatch like any njit. They are cached on disk too: numba keys a cached
    closure on the values it captures (action count, rule, digest), and compiling
    them afresh cost every process about a CPU-second each.
    """
    digest = reward_layer_digest()

    @numba.njit(cache=True, nogil=True)
    def train_entry(q, key, first, count, next_road, observes_road, epsilon, alpha, lam, code, utility, share,
                    idx, best, taken, pending_reward, has_pending, occupancy_out):
        return train_trial(n_actions, rule, digest, q, key, first, count, next_road, observes_road, epsilon, alpha,
                           lam, code, utility, share, idx, best, taken, pending_reward, has_pending, occupancy_out)

    @numba.njit(cache=True, nogil=True)
    def update_entry(q, idx, best, taken, final_reward, alpha, lam):
        update(rule, q, idx, best, taken, final_reward, alpha, lam)

    return Kernels(train_trial=train_entry, update=update_entry)
