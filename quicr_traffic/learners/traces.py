"""The episode-level rules: Q(lambda), Sarsa(lambda), Monte Carlo, and the dispatch over every rule.

Each applies one recorded episode's updates to one trial's Q-table in place, in time
order (arguments as :func:`quicr_traffic.learners.rule.td_update`); the compiled
kernels implement the same float operations and a test holds them to the same bits.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from quicr_traffic.learners.config import TRACE_RULES, LearningConfig
from quicr_traffic.learners.rule import _layers, sarsa_update, td_update
from quicr_traffic.traces import trace_sums

def lambda_update(
    q: NDArray[np.float64],
    states: NDArray[np.int64],
    actions: NDArray[np.int64],
    rewards: NDArray[np.float64],
    alpha: float,
    lam: float,
    *,
    watkins: bool,
    layers: NDArray[np.int64] | None = None,
) -> None:
    """Apply one episode's Q(lambda) (``watkins``) or Sarsa(lambda) updates, in place, at its end.

    The definition, in three passes over the episode:

    1. every error reads the Q-table as the episode found it: ``delta_t = r_t +
       future_t - Q(s_t, a_t)``, with ``future_t = max_a Q(s_{t+1}, a)`` (Watkins)
       or ``Q(s_{t+1}, a_{t+1})`` (Sarsa), and 0 after the last step;
    2. :func:`quicr_traffic.traces.trace_sums` turns the ``alpha * delta_t`` into
       each step's total ``S_k = alpha * delta_k + lambda * S_{k+1}``, from the last
       step back (``S_T = 0``), where with ``watkins`` the ``lambda * S_{k+1}`` term is
       dropped if the next action ``a_{k+1}`` is not greedy (its Q-value below the
       row's maximum; a tie counts as greedy);
    3. ``Q(s_k, a_k) += S_k`` for ``k = 0 .. T - 1``, in that order.

    Why this is accumulating-trace Watkins Q(lambda) / Sarsa(lambda) with its
    increments applied at the episode's end (offline): the backward view adds
    ``alpha * delta_t * e_k(t)`` to step ``k``'s entry at every step ``t >= k``, where
    the trace of step ``k`` is ``e_k(t) = lambda^(t - k)`` for ``k <= t <= c_k``, ``c_k``
    being the first step at or after ``k`` whose next action is not greedy (else
    ``T - 1``), and 0 after it. The total is ``S_k = sum_{t=k}^{c_k} lambda^(t - k) alpha
    delta_t = alpha delta_k + lambda S_{k+1}`` (factor one ``lambda`` out of the later
    terms; at a cut, ``c_k = k`` and ``S_k = alpha delta_k``). Horner's rule makes it O(T)
    rather than the T(T + 1) / 2 trace additions of the step-by-step view; the floats
    differ from that order's by rounding only, and both engines run this one. When
    the state carries the step (the road model, SUMO, the timed grid), no error reads
    an entry that another step writes, so this is also the online algorithm.

    Args:
        q, states, actions, rewards, alpha, layers: as :func:`td_update`. With a recurring
            state (``layers`` all 0) each visit keeps a trace of its own, and their sums
            add up (accumulating traces); errors still read the table the episode found.
        lam: trace decay, in ``[0, 1]``.
        watkins: Q-learning errors and trace cuts (``q_lambda``); else Sarsa errors (``td_lambda``).
    """
    n, horizon = actions.shape
    agent = np.arange(n)
    layer = _layers(layers, horizon)
    step = np.empty((n, horizon))
    decay = np.full((n, horizon), float(lam))
    for t in range(horizon):
        if t + 1 < horizon:
            row = q[agent, layer[t + 1], states[:, t + 1]]
            best = row.max(axis=-1)
            taken = row[agent, actions[:, t + 1]]
            future = best if watkins else taken
            if watkins:
                decay[taken != best, t] = 0.0
        else:
            future = 0.0
        step[:, t] = alpha * (rewards[:, t] + future - q[agent, layer[t], states[:, t], actions[:, t]])
    trace_sums(step.T, decay.T)
    for k in range(horizon):
        q[agent, layer[k], states[:, k], actions[:, k]] += step[:, k]


def first_visits(keys: NDArray[np.int64]) -> NDArray[np.bool_]:
    """Which entries of each row of ``keys`` (shape ``(n, T)``) are the first occurrence of their value."""
    first = np.zeros(keys.shape, dtype=bool)
    for i, row in enumerate(keys):
        first[i, np.unique(row, return_index=True)[1]] = True
    return first


def monte_carlo_update(
    q: NDArray[np.float64],
    states: NDArray[np.int64],
    actions: NDArray[np.int64],
    rewards: NDArray[np.float64],
    alpha: float,
    *,
    first_visit: bool = False,
    layers: NDArray[np.int64] | None = None,
) -> None:
    """Apply one episode's constant-alpha Monte Carlo updates, in place, in time order.

    ``Q(s_t, a_t) += alpha * (G_t - Q(s_t, a_t))`` with the undiscounted return
    ``G_t = sum_{j >= t} r_j``. With ``first_visit`` only the first occurrence of a
    (state, action) in the episode is updated (with the return from there). On the
    road model the state ``(t, road)`` includes the step, so nothing recurs and both
    variants update every step; the pair key below is ``(layer, s, a)`` for that reason
    (on the grid world without the step in its state, squares recur and the two differ).

    Args:
        q, states, actions, rewards, alpha, layers: as :func:`td_update`.
        first_visit: first-visit rather than every-visit.
    """
    n, horizon = actions.shape
    agent = np.arange(n)
    layer = _layers(layers, horizon)
    returns = np.cumsum(rewards[:, ::-1], axis=1)[:, ::-1]
    keys = (layer[:horizon] * q.shape[2] + states[:, :horizon]) * q.shape[3] + actions
    update = first_visits(keys) if first_visit else np.ones(keys.shape, dtype=bool)
    for t in range(horizon):
        who = agent[update[:, t]]
        s, a = states[who, t], actions[who, t]
        q[who, layer[t], s, a] += alpha * (returns[who, t] - q[who, layer[t], s, a])


def apply_rule(
    q: NDArray[np.float64],
    states: NDArray[np.int64],
    actions: NDArray[np.int64],
    rewards: NDArray[np.float64],
    config: LearningConfig,
    layers: NDArray[np.int64] | None = None,
) -> None:
    """Apply one episode's updates of ``config.rule`` (arguments as :func:`td_update`)."""
    rule = config.rule
    if rule == "q":
        td_update(q, states, actions, rewards, config.alpha, layers)
    elif rule == "sarsa":
        sarsa_update(q, states, actions, rewards, config.alpha, layers)
    elif rule in TRACE_RULES:
        lambda_update(q, states, actions, rewards, config.alpha, config.lam, watkins=rule == "q_lambda", layers=layers)
    else:
        monte_carlo_update(q, states, actions, rewards, config.alpha, first_visit=config.first_visit, layers=layers)
