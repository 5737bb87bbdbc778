"""Tabular learners, one per driver, batched over independent trials.

The default rule is the seed's Sec. 4.1 TD(0) Q-learning, identical for every
reward scheme (QUICR *is* Q-learning; only the reward differs); the other
rules of ``LearningConfig.rule`` are listed at :data:`RULES`:

* epsilon-greedy action choice, ties among the greedy actions broken uniformly
  at random (all Q start at 0, so early choices are uniform);
* ``Q(s_t, a_t) += alpha * (r_t + max_a Q(s_{t+1}, a) - Q(s_t, a_t))``,
  undiscounted, with ``max_a Q(s_T, a) = 0`` after the last step;
* updates online in time order. The state is ``(t, own road)`` in the
  multi-step problem, so the update of step ``t`` writes layer ``t`` and reads
  layer ``t + 1`` before that layer's own update: applying the updates of an
  episode in forward order once its final reward is known is exactly online.

Randomness: every action choice consumes one uniform ``u`` in ``[0, 1)``. If
``u < epsilon`` the action is ``floor(u / epsilon * A)`` (explore); otherwise
``v = (u - epsilon) / (1 - epsilon)`` picks the ``floor(v * ties)``-th of the
tied greedy actions. On the abstract model the uniforms of a trial are its
counter-based stream (:mod:`quicr_traffic.streams`), which the compiled kernel
generates where it uses them and the numpy reference computes as arrays; both
engines consume the same draws in the same order, so they produce
bit-identical Q-tables.

Shapes: ``q`` is ``(trials, n, T, S, A)`` with ``S = m`` road-states in the
multi-step problem and ``S = 1`` in the single-step one.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

# --------------------------------------------------------------------------- the rule, vectorised


def select_actions(q_rows: NDArray[np.float64], u: NDArray[np.float64], epsilon: float) -> NDArray[np.int64]:
    """Epsilon-greedy choice with random tie-breaking, one uniform per choice.

    Args:
        q_rows: Q-values of the current state, shape ``(..., A)``.
        u: uniforms in ``[0, 1)``, shape ``(...)``.
        epsilon: exploration probability.

    Returns:
        Actions, int64, shape ``(...)``.
    """
    actions = q_rows.shape[-1]
    explore = u < epsilon
    with np.errstate(divide="ignore", invalid="ignore"):
        random_action = np.minimum((u / epsilon * actions).astype(np.int64), actions - 1) if epsilon > 0 else 0
        v = (u - epsilon) / (1.0 - epsilon) if epsilon < 1 else u
    ties = q_rows == q_rows.max(axis=-1, keepdims=True)
    count = ties.sum(axis=-1)
    pick = np.minimum((v * count).astype(np.int64), count - 1)
    greedy = np.argmax(np.cumsum(ties, axis=-1) > pick[..., None], axis=-1)
    return np.where(explore, random_action, greedy).astype(np.int64)


def td_update(
    q: NDArray[np.float64],
    states: NDArray[np.int64],
    actions: NDArray[np.int64],
    rewards: NDArray[np.float64],
    alpha: float,
    layers: NDArray[np.int64] | None = None,
) -> None:
    """Apply one episode's TD(0) Q-learning updates to one trial's Q-table, in place, in time order.

    Args:
        q: Q-table of one trial, shape ``(n, L, S, A)``.
        states: state visited at each step, shape ``(n, T + 1)`` (all 0 if
            the problem does not observe roads).
        actions: action taken at each step, shape ``(n, T)``.
        rewards: reward at each step, shape ``(n, T)`` (zero before the last step on the road model).
        alpha: learning rate.
        layers: the Q-table layer of each step, shape ``(T + 1,)``; default ``t`` (the
            step is part of the state, ``L = T``). The grid world without the step in its
            state passes zeros (``L = 1``): a state may then recur within the episode.
    """
    n, horizon = actions.shape
    agent = np.arange(n)
    layer = _layers(layers, horizon)
    for t in range(horizon):
        if t + 1 < horizon:
            future = q[agent, layer[t + 1], states[:, t + 1]].max(axis=-1)
        else:
            future = 0.0
        s, a = states[:, t], actions[:, t]
        q[agent, layer[t], s, a] += alpha * (rewards[:, t] + future - q[agent, layer[t], s, a])


def _layers(layers: NDArray[np.int64] | None, horizon: int) -> NDArray[np.int64]:
    return np.arange(horizon + 1) if layers is None else layers


def sarsa_update(
    q: NDArray[np.float64],
    states: NDArray[np.int64],
    actions: NDArray[np.int64],
    rewards: NDArray[np.float64],
    alpha: float,
    layers: NDArray[np.int64] | None = None,
) -> None:
    """Apply one episode's Sarsa(0) updates, in place, in time order (arguments as :func:`td_update`).

    The target is ``r_t + Q(s_{t+1}, a_{t+1})`` with ``a_{t+1}`` the action the driver
    actually took next. Layer ``t + 1`` is read before its own update, as online.
    """
    n, horizon = actions.shape
    agent = np.arange(n)
    layer = _layers(layers, horizon)
    for t in range(horizon):
        if t + 1 < horizon:
            future = q[agent, layer[t + 1], states[:, t + 1], actions[:, t + 1]]
        else:
            future = 0.0
        s, a = states[:, t], actions[:, t]
        q[agent, layer[t], s, a] += alpha * (rewards[:, t] + future - q[agent, layer[t], s, a])
