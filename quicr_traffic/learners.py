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

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Final, Literal

import numpy as np
from numpy.typing import NDArray

from quicr_traffic.errors import ConfigError, DependencyError
from quicr_traffic.gridworld import RIGHT, GridProblem, step_outcome
from quicr_traffic.optimum import EpisodeOptimum
from quicr_traffic.rewards import (
    SCHEME_CODES,
    RewardFunction,
    driver_rewards,
    occupancy,
    resolve_reward,
    token_rewards,
    token_step_value,
)
from quicr_traffic.road import RoadProblem, start_roads
from quicr_traffic.streams import episode_draws, start_draws, trial_key
from quicr_traffic.traces import trace_sums

#: Algorithm names of the study and the reward scheme each learns from.
ALGORITHM_SCHEMES: Final[dict[str, str]] = {
    "q": "global",
    "local": "local",
    "quicr": "quicr",
    "dl": "dl",
    "per_driver": "per_driver",
}
ALGORITHMS: Final[tuple[str, ...]] = tuple(ALGORITHM_SCHEMES)

Engine = Literal["numba", "numpy"]
ENGINES: Final[tuple[str, ...]] = ("numba", "numpy")

#: Episodes per block: one kernel call (and one progress report) per block of a trial.
#: On the grid world and in SUMO runs it is also part of the random stream's definition
#: (``(DRAW_CHUNK, n, T)`` draws of :func:`trial_generators` at a time); the abstract
#: model's counter-based stream does not depend on it.
DRAW_CHUNK: Final = 32

#: Learning rules and their codes in the compiled kernel. All are undiscounted and
#: tabular, and all apply an episode's updates in time order once it is played:
#:
#: * ``q``: TD(0) Q-learning, target ``r_t + max_a Q(s_{t+1}, a)`` (the seed's rule);
#: * ``sarsa``: Sarsa(0), target ``r_t + Q(s_{t+1}, a_{t+1})`` with the action actually taken;
#: * ``q_lambda``: Watkins's Q(lambda): the Q-learning error ``delta_t`` is passed back along
#:   traces decaying by ``lambda`` per step, and every trace is cut to 0 when the next action
#:   taken is not greedy (its Q-value is below the state's maximum; a tie counts as greedy);
#: * ``td_lambda``: Sarsa(lambda), i.e. TD(lambda) on action values, the Sarsa error along the
#:   same traces, never cut (both: all errors from the table the episode was played with,
#:   summed backwards per step, :func:`lambda_update`);
#: * ``monte_carlo``: constant-alpha Monte Carlo, target the return ``G_t = sum_{j>=t} r_j``.
#:
#: Watkins's variant (not Peng's) because it is the one whose lambda-return is a
#: return of the greedy policy, so it still learns ``Q*`` under exploration, and it is
#: the one the issue names; "not greedy" is judged on the values rather than on the draw,
#: so an exploration draw that happens to pick a greedy action does not cut the traces.
#: Accumulating and replacing traces coincide here: a driver's state ``(t, road)`` carries
#: the step, so no (state, action) recurs within an episode; for the same reason
#: first-visit and every-visit Monte Carlo coincide on this model (:func:`first_visits`).
RULES: Final[dict[str, int]] = {"q": 0, "sarsa": 1, "q_lambda": 2, "td_lambda": 3, "monte_carlo": 4}
#: Rules that read ``LearningConfig.lam``.
TRACE_RULES: Final[tuple[str, ...]] = ("q_lambda", "td_lambda")


@dataclass(frozen=True)
class LearningConfig:
    """Hyper-parameters of the learners (seed Sec. 4.1 defaults for traffic).

    Attributes:
        epsilon: exploration probability per action choice, in ``[0, 1]``.
        alpha: learning rate, in ``(0, 1]``.
        rule: the learning rule, one of :data:`RULES`.
        lam: trace decay ``lambda`` of ``q_lambda`` and ``td_lambda``, in ``[0, 1]``.
        first_visit: ``monte_carlo`` updates a (state, action) pair only at its first
            occurrence in an episode (else at every one).
    """

    epsilon: float = 0.05
    alpha: float = 0.5
    rule: str = "q"
    lam: float = 0.9
    first_visit: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.epsilon, bool) or not isinstance(self.epsilon, (int, float)) or not 0.0 <= self.epsilon <= 1.0:
            raise ConfigError(f"epsilon must be in [0, 1], got {self.epsilon!r}")
        if isinstance(self.alpha, bool) or not isinstance(self.alpha, (int, float)) or not 0.0 < self.alpha <= 1.0:
            raise ConfigError(f"alpha must be in (0, 1], got {self.alpha!r}")
        if self.rule not in RULES:
            raise ConfigError(f"rule must be one of {', '.join(RULES)}; got {self.rule!r}")
        if isinstance(self.lam, bool) or not isinstance(self.lam, (int, float)) or not 0.0 <= self.lam <= 1.0:
            raise ConfigError(f"lambda must be in [0, 1], got {self.lam!r}")
        if not isinstance(self.first_visit, bool):
            raise ConfigError(f"first_visit must be true or false, got {self.first_visit!r}")


def scheme_for(algorithm: str) -> str:
    """Reward scheme of a study algorithm (``q`` learns from ``global``)."""
    try:
        return ALGORITHM_SCHEMES[algorithm]
    except KeyError:
        raise ConfigError(f"algorithm must be one of {', '.join(ALGORITHMS)}; got {algorithm!r}") from None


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


# --------------------------------------------------------------------------- training on the abstract model


@dataclass(frozen=True)
class TrainingResult:
    """What a training run on the abstract model produced.

    Attributes:
        global_reward: ``G`` at the end of each episode, shape ``(trials, episodes)``.
        optimum: exact ``G*`` for each episode, same shape.
        occupancy: final drivers per road of each episode, shape ``(trials, episodes, m)``.
        q: final Q-tables, shape ``(trials, n, T, S, A)``.
        evaluation: the greedy evaluations, when asked for (``eval_every``).
    """

    global_reward: NDArray[np.float64]
    optimum: NDArray[np.float64]
    occupancy: NDArray[np.int64]
    q: NDArray[np.float64]
    evaluation: Evaluation | None = None

    @property
    def performance(self) -> NDArray[np.float64]:
        """``G / G*`` per trial and episode; 1.0 is the best achievable."""
        return self.global_reward / self.optimum


@dataclass(frozen=True)
class Evaluation:
    """Greedy (epsilon = 0) episodes played without learning at fixed points of training.

    They measure the learned policy itself, without the exploration that the
    training episodes' performance includes. Their draws come from a stream of
    their own per trial (:func:`evaluation_generators`), so asking for them does
    not change the training run in any bit.

    Attributes:
        after: training episodes completed at each evaluation point, shape ``(points,)``:
            ``0, N, 2N, …`` up to the run's length (0 is the untrained, uniformly random policy).
        global_reward: ``G`` of each greedy episode, shape ``(trials, points, K)``.
        optimum: its ``G*``, same shape.
        occupancy: final drivers per road, shape ``(trials, points, K, m)``.
    """

    after: NDArray[np.int64]
    global_reward: NDArray[np.float64]
    optimum: NDArray[np.float64]
    occupancy: NDArray[np.int64]

    @property
    def performance(self) -> NDArray[np.float64]:
        """``G / G*`` of each greedy episode, shape ``(trials, points, K)``."""
        return self.global_reward / self.optimum


#: Spawn-key component of the evaluation episodes' draws; no training stream uses it.
EVAL_STREAM: Final = 0x4556414C


def evaluation_points(episodes: int, eval_every: int | None) -> NDArray[np.int64]:
    """Training-episode counts after which a greedy evaluation runs: ``0, N, 2N, … <= episodes``."""
    if eval_every is None:
        return np.zeros(0, dtype=np.int64)
    if isinstance(eval_every, bool) or not isinstance(eval_every, (int, np.integer)) or eval_every < 1:
        raise ConfigError(f"eval_every must be an integer >= 1, got {eval_every!r}")
    return np.arange(0, episodes + 1, eval_every, dtype=np.int64)


def evaluation_generators(seed: int, trial_indices: Sequence[int]) -> list[np.random.Generator]:
    """One generator per trial for the greedy evaluation episodes, apart from the training draws."""
    return [
        np.random.Generator(np.random.SFC64(np.random.SeedSequence(int(s.entropy), spawn_key=(*s.spawn_key, EVAL_STREAM))))
        for s in trial_seeds(seed, trial_indices)
    ]


def trial_seeds(seed: int, trial_indices: Sequence[int]) -> list[np.random.SeedSequence]:
    """Independent seed sequences for trials, derived from the run seed.

    Trial ``i``'s stream depends only on ``(seed, i)``, not on which other trials
    share its batch or which algorithm runs it, so the four algorithms see the
    same start roads and draws (common random numbers) and any split of the
    trials over workers gives identical results.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    for i in trial_indices:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or i < 0:
            raise ConfigError(f"trials must be integer indices >= 0, got {i!r}")
    return [np.random.SeedSequence(entropy=int(seed), spawn_key=(int(i),)) for i in trial_indices]


def trial_keys(seed: int, trial_indices: Sequence[int]) -> list[np.uint64]:
    """The stream key of each trial on the abstract model (:mod:`quicr_traffic.streams`)."""
    return [trial_key(s) for s in trial_seeds(seed, trial_indices)]


def trial_generators(seed: int, trial_indices: Sequence[int]) -> list[np.random.Generator]:
    """One generator per trial on SFC64, seeded by :func:`trial_seeds` (the grid world).

    SFC64 rather than numpy's default PCG64 because it draws doubles about 5x
    faster on this machine's CPUs, and the learners draw one per agent-step.
    """
    return [np.random.Generator(np.random.SFC64(s)) for s in trial_seeds(seed, trial_indices)]


def train(
    problem: RoadProblem,
    algorithm: str | RewardFunction,
    episodes: int,
    *,
    seed: int = 0,
    trials: Sequence[int] | int = 1,
    config: LearningConfig = LearningConfig(),
    engine: Engine = "numba",
    progress: Callable[[int], None] | None = None,
    eval_every: int | None = None,
    eval_episodes: int = 10,
    episode_optimum: Callable[[NDArray[np.int64]], float] | None = None,
) -> TrainingResult:
    """Train one algorithm on the abstract model, for independent trials.

    Args:
        problem: road set, drivers and episode shape.
        algorithm: ``q``, ``local``, ``quicr``, ``dl`` or ``per_driver``; or a
            user-defined reward function with the contract of
            :data:`quicr_traffic.rewards.RewardFunction`, which runs on the numpy
            reference engine (a Python function cannot enter the compiled kernel).
        episodes: number of episodes ``>= 1``.
        seed: run seed; trial streams derive from it (:func:`trial_seeds`).
        trials: the trial indices to run, or a count ``N`` meaning ``0..N-1``.
        config: epsilon, alpha and the learning rule.
        engine: ``"numba"`` (compiled kernel) or ``"numpy"`` (the plain
            reference). They give bit-identical results, for every rule.
        progress: called with a number of trial-episodes just finished.
        eval_every: if given, play ``eval_episodes`` greedy episodes without learning
            before training and after every ``eval_every`` training episodes
            (:class:`Evaluation`); the training itself is unchanged.
        eval_episodes: greedy episodes per evaluation point, ``>= 1``.
        episode_optimum: ``G*`` of a training episode from its drivers' start roads,
            shape ``(n,)``, used when not every road is reachable (``T < m - 1``); it is
            called once per episode, in episode order, trial by trial. Default
            :class:`EpisodeOptimum` of ``problem``. Runs that share start roads (every
            algorithm and every ``config`` of one seed and trial) can pass one that
            remembers its answers, since the DP costs ``O(m n^2)`` per episode.

    Returns:
        A :class:`TrainingResult`.
    """
    if callable(algorithm):
        _, scheme = resolve_reward(algorithm)
        engine = "numpy"
    else:
        scheme = scheme_for(algorithm)
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ConfigError(f"episodes must be an integer >= 1, got {episodes!r}")
    if engine not in ENGINES:
        raise ConfigError(f"engine must be one of {', '.join(ENGINES)}; got {engine!r}")
    trial_ids = list(range(trials)) if isinstance(trials, (int, np.integer)) else list(trials)
    if not trial_ids:
        raise ConfigError("trials must name at least one trial")
    points = evaluation_points(episodes, eval_every)
    if isinstance(eval_episodes, bool) or not isinstance(eval_episodes, (int, np.integer)) or eval_episodes < 1:
        raise ConfigError(f"eval_episodes must be an integer >= 1, got {eval_episodes!r}")
    n, horizon, m = problem.drivers, problem.horizon, problem.m
    q = np.zeros((len(trial_ids), n, horizon, problem.states, problem.actions), dtype=np.float64)
    occ_out = np.empty((len(trial_ids), episodes, m), dtype=np.int64)
    opt_out = np.empty((len(trial_ids), episodes))
    optimum = EpisodeOptimum(problem)
    per_episode = optimum if episode_optimum is None else episode_optimum
    trainer = _NumbaTrial if engine == "numba" else _NumpyTrial
    evaluator = _Evaluator(problem, scheme, optimum, points, eval_episodes, len(trial_ids)) if points.size else None
    eval_streams = evaluation_generators(seed, trial_ids) if evaluator else [None] * len(trial_ids)

    width = horizon + 1
    for tr, (key, eval_stream) in enumerate(zip(trial_keys(seed, trial_ids), eval_streams)):
        run = trainer(problem, scheme, q[tr], config, key)
        if evaluator:
            evaluator.evaluate(tr, 0, q[tr], eval_stream)
        for first in range(0, episodes, DRAW_CHUNK):
            count = min(DRAW_CHUNK, episodes - first)
            # Cut the block at evaluation points: the Q-tables must be up to date there.
            cuts = [0, *(int(p) - first for p in points if first < p < first + count), count]
            for a, b in zip(cuts[:-1], cuts[1:]):
                occ_out[tr, first + a : first + b] = run.episodes(first + a, b - a)
                if evaluator and first + b in evaluator.index:
                    run.finish()
                    evaluator.evaluate(tr, first + b, q[tr], eval_stream)
            if optimum.constant is None:
                for e, starts in enumerate(start_roads(start_draws(key, first, count, n, width), m)):
                    opt_out[tr, first + e] = per_episode(starts)
            if progress is not None:
                progress(count)
        run.finish()
    if optimum.constant is not None:
        opt_out[:] = optimum.constant
    return TrainingResult(
        global_reward=problem.roads.utility(occ_out), optimum=opt_out, occupancy=occ_out, q=q,
        evaluation=evaluator.result() if evaluator else None,
    )


class _Evaluator:
    """Greedy episodes of one trial's current Q-tables, played by the reference rule without learning.

    One implementation for every engine (the Q-tables are the same bits), so the
    evaluations of the numba and numpy engines agree exactly.
    """

    def __init__(self, problem: RoadProblem, scheme, optimum: EpisodeOptimum, points, episodes: int, trials: int):
        self.problem, self.optimum, self.points, self.episodes = problem, optimum, points, episodes
        self.code = scheme if callable(scheme) else SCHEME_CODES[scheme]
        self.tables = problem.roads.tables(problem.drivers)
        self.greedy = LearningConfig(epsilon=0.0)
        self.index = {int(p): i for i, p in enumerate(points)}
        self.occupancy = np.zeros((trials, points.size, episodes, problem.m), dtype=np.int64)
        self.opt = np.zeros((trials, points.size, episodes))

    def evaluate(self, trial: int, after: int, q: NDArray[np.float64], stream: np.random.Generator) -> None:
        point = self.index[after]
        draws = stream.random((self.episodes, self.problem.drivers, self.problem.horizon + 1))
        for e, u in enumerate(draws):
            played = play_episode(q, u, self.problem, self.greedy, self.code, self.tables, learn=False)
            self.occupancy[trial, point, e] = played.occupancy
            self.opt[trial, point, e] = self.optimum(played.roads[:, 0])

    def result(self) -> Evaluation:
        return Evaluation(after=self.points, global_reward=self.problem.roads.utility(self.occupancy),
                          optimum=self.opt, occupancy=self.occupancy)


@dataclass(frozen=True)
class Episode:
    """One played episode of one trial.

    Attributes:
        roads: road of each driver after each step, shape ``(n, T + 1)`` (index 0: start).
        actions: action of each driver at each step, shape ``(n, T)``.
        occupancy: drivers per road after the last step, shape ``(m,)``.
        rewards: each driver's final-step reward, shape ``(n,)``.
    """

    roads: NDArray[np.int64]
    actions: NDArray[np.int64]
    occupancy: NDArray[np.int64]
    rewards: NDArray[np.float64]


def play_episode(
    q: NDArray[np.float64],
    u: NDArray[np.float64],
    problem: RoadProblem,
    config: LearningConfig,
    code: int | RewardFunction,
    tables: tuple[NDArray[np.float64], NDArray[np.float64]],
    *,
    start: Callable[[NDArray[np.int64]], NDArray[np.int64]] | None = None,
    move: Callable[[int, NDArray[np.int64]], NDArray[np.int64]] | None = None,
    learn: bool = True,
) -> Episode:
    """Play and learn one episode of one trial (the reference rule, vectorised over drivers).

    The road model is pluggable: by default the start roads are the drawn ones
    and a step moves each driver to the road it asked for (the abstract model).
    The SUMO backend passes ``start`` (insert vehicles, return their lanes) and
    ``move`` (request lanes, return the lanes SUMO put them on).

    Args:
        q: one trial's Q-table, shape ``(n, T, S, A)``, updated in place.
        u: the episode's draws, shape ``(n, T + 1)``.
        problem: the road problem (transition table, horizon, observation).
        config: epsilon, alpha and the learning rule (:func:`apply_rule`).
        code: reward scheme, ``rewards.SCHEME_CODES``, or a user-defined
            :data:`~quicr_traffic.rewards.RewardFunction`.
        tables: ``rewards.reward_tables(n, ...)``.
        start: maps drawn start roads to actual ones.
        move: maps ``(step, requested roads)`` to actual roads after the step.
        learn: apply the episode's TD updates to ``q``; ``False`` only plays (greedy
            evaluation passes ``epsilon = 0`` and ``learn=False``).
    """
    n, horizon, m = problem.drivers, problem.horizon, problem.m
    agent = np.arange(n)
    roads = np.empty((n, horizon + 1), dtype=np.int64)
    actions = np.empty((n, horizon), dtype=np.int64)
    drawn = start_roads(u[:, 0], m)
    roads[:, 0] = drawn if start is None else start(drawn)
    for t in range(horizon):
        state = roads[:, t] if problem.observes_road else np.zeros(n, dtype=np.int64)
        actions[:, t] = select_actions(q[agent, t, state], u[:, t + 1], config.epsilon)
        requested = problem.next_road[roads[:, t], actions[:, t]]
        roads[:, t + 1] = requested if move is None else move(t, requested)
    final_occupancy = occupancy(roads[:, horizon], m)
    if callable(code):
        rewards = code(roads[:, horizon], roads[:, horizon - 1], final_occupancy, *tables)
    else:
        rewards = driver_rewards(code, roads[:, horizon], roads[:, horizon - 1], final_occupancy, *tables)
    states = roads if problem.observes_road else np.zeros_like(roads)
    step_rewards = np.zeros((n, horizon))
    step_rewards[:, -1] = rewards
    if learn:
        apply_rule(q, states, actions, step_rewards, config)
    return Episode(roads=roads, actions=actions, occupancy=final_occupancy, rewards=rewards)


class _NumpyTrial:
    """Reference engine: one trial, vectorised over drivers, one step at a time."""

    def __init__(self, problem: RoadProblem, scheme: str | RewardFunction, q: NDArray[np.float64],
                 config: LearningConfig, key: np.uint64):
        self.problem, self.q, self.config, self.key = problem, q, config, key
        self.code = scheme if callable(scheme) else SCHEME_CODES[scheme]
        self.tables = problem.roads.tables(problem.drivers)

    def episodes(self, first: int, count: int) -> NDArray[np.int64]:
        problem = self.problem
        draws = episode_draws(self.key, first, count, problem.drivers, problem.horizon + 1)
        return np.stack([
            play_episode(self.q, u, problem, self.config, self.code, self.tables).occupancy for u in draws
        ])

    def finish(self) -> None:
        """Nothing is pending: every episode's updates were applied in :meth:`episodes`."""


class _NumbaTrial:
    """Compiled engine: one kernel call per block of episodes of one trial, drawing in the kernel."""

    def __init__(self, problem: RoadProblem, scheme: str, q: NDArray[np.float64], config: LearningConfig,
                 key: np.uint64):
        # First- and every-visit Monte Carlo are one kernel rule: nothing recurs (see RULES).
        self.kernels = load_kernels().kernels_for(problem.actions, RULES[config.rule])
        self.problem, self.q, self.config, self.key = problem, q, config, np.uint64(key)
        self.code = SCHEME_CODES[scheme]
        self.utility, self.share = problem.roads.tables(problem.drivers)
        n, horizon = problem.drivers, problem.horizon
        # The pending episode, as the kernel keeps it (see _kernels.train_trial).
        self.idx = np.zeros((n, horizon), dtype=np.int64)
        self.best = np.zeros((n, horizon))
        self.taken = np.zeros((n, horizon))
        self.pending_reward = np.zeros(n)
        self.has_pending = False

    def episodes(self, first: int, count: int) -> NDArray[np.int64]:
        out = np.empty((count, self.problem.m), dtype=np.int64)
        self.has_pending = self.kernels.train_trial(
            self.q, self.key, first, count, self.problem.next_road, self.problem.observes_road,
            self.config.epsilon, self.config.alpha, float(self.config.lam), self.code,
            self.utility, self.share, self.idx, self.best, self.taken, self.pending_reward, self.has_pending, out,
        )
        return out

    def finish(self) -> None:
        """Apply the last episode's updates, which the kernel defers to the next rollout."""
        if self.has_pending:
            self.kernels.update(self.q, self.idx, self.best, self.taken, self.pending_reward,
                                self.config.alpha, float(self.config.lam))
            self.has_pending = False


def load_kernels():
    """Import the numba kernels, compiling them on first use.

    Raises:
        DependencyError: when numba is not installed; ``engine="numpy"`` works without it.
    """
    try:
        from quicr_traffic import _kernels
    except ImportError as exc:  # numba missing or broken
        raise DependencyError(
            f"the 'numba' engine needs numba ({exc}); pip install numba, or pass engine='numpy'"
        ) from exc
    return _kernels


# --------------------------------------------------------------------------- training on the grid world
#
# The same rules on the seed's grid world (Sec. 4; quicr_traffic.gridworld).
# Its reward arrives at every step. TD(0) (rule ``q``, the seed's) applies its
# updates online, step by step, each agent's before its next choice. The other
# rules record the episode and apply ``apply_rule`` to it at its end, in time
# order: with the step index in the state (the default) nothing an update writes
# is read later in the episode, so that is exactly online, as on the road model.
# Without it (``observe_time=False``) a square can recur within an episode, and
# those rules then update after the episode (offline within it, online across
# episodes); Monte Carlo can only do that. Sarsa's later updates then read its
# earlier ones; the trace rules' errors all read the table the episode was
# played with (:func:`lambda_update`), so lambda = 0 gives the one-step rule's
# table only when the step is in the state. The random stream of a trial is one
# uniform per agent-step, drawn as ``(DRAW_CHUNK, n, T)`` blocks of the trial's
# generator (:func:`trial_generators`); greedy evaluations draw from
# :func:`evaluation_generators`, as on the road model.

#: Study algorithms the grid world has (the selfish share is a road-model notion).
GRID_ALGORITHMS: Final[tuple[str, ...]] = ("q", "local", "quicr", "dl")


@dataclass(frozen=True)
class GridTrainingResult:
    """What a training run on the grid world produced.

    Attributes:
        global_reward: episode value ``G = sum_t r_t``, shape ``(trials, episodes)``.
        optimum: the normaliser (:meth:`GridProblem.upper_bound`), same shape.
        visits: agent-steps on each square over the last ``visit_episodes``
            episodes, shape ``(trials, S)``.
        q: final Q-tables, shape ``(trials, n, L, S, 4)``; ``L = T`` when the state
            includes the step index, else 1.
        evaluation: the greedy evaluations, when asked for (``eval_every``); their
            ``occupancy`` has no roads (shape ``(trials, points, K, 0)``).
    """

    global_reward: NDArray[np.float64]
    optimum: NDArray[np.float64]
    visits: NDArray[np.int64]
    q: NDArray[np.float64]
    evaluation: Evaluation | None = None

    @property
    def performance(self) -> NDArray[np.float64]:
        """``G / bound`` per trial and episode."""
        return self.global_reward / self.optimum


def play_grid_episode(
    q: NDArray[np.float64], u: NDArray[np.float64], problem: GridProblem, config: LearningConfig, code: int,
    visits: NDArray[np.int64] | None = None, *, learn: bool = True,
) -> float:
    """Play and learn one grid-world episode of one trial (the reference rule, vectorised over agents).

    Args:
        q: one trial's Q-table, shape ``(n, L, S, 4)``, updated in place: ``L = T``
            layers when the state includes the step index, else ``L = 1``.
        u: the episode's draws, shape ``(n, T)``.
        problem: the grid world.
        config: epsilon, alpha and the learning rule (:func:`apply_rule`).
        code: reward scheme, ``rewards.SCHEME_CODES`` (``global``, ``local``, ``quicr``, ``dl``).
        visits: if given, shape ``(S,)``; each agent-step adds 1 on the square it ends on.
        learn: update ``q``; ``False`` only plays (greedy evaluation, with ``epsilon = 0``).

    Returns:
        The episode value ``G``.
    """
    n, horizon, squares = problem.agents, problem.horizon, problem.squares
    agent = np.arange(n)
    remaining = problem.token_values.copy()
    square = np.full(n, problem.start, dtype=np.int64)
    total = 0.0
    timed = q.shape[1] > 1
    online = learn and config.rule == "q"
    path = np.empty((n, horizon + 1), dtype=np.int64)
    actions = np.empty((n, horizon), dtype=np.int64)
    step_rewards = np.empty((n, horizon))
    path[:, 0] = square
    for t in range(horizon):
        layer, after = (t, t + 1) if timed else (0, 0)
        action = select_actions(q[agent, layer, square], u[:, t], config.epsilon)
        new = problem.next_square[square, action]
        count, occupied = step_outcome(new, squares)
        rewards = token_rewards(code, new, problem.next_square[square, RIGHT], count, occupied, remaining)
        total += token_step_value(occupied, remaining)
        if online:
            future = q[agent, after, new].max(axis=-1) if t + 1 < horizon else 0.0
            q[agent, layer, square, action] += config.alpha * (rewards + future - q[agent, layer, square, action])
        remaining[occupied] = 0.0
        if visits is not None:
            np.add.at(visits, new, 1)
        path[:, t + 1], actions[:, t], step_rewards[:, t] = new, action, rewards
        square = new
    if learn and not online:
        layers = np.arange(horizon + 1) if timed else np.zeros(horizon + 1, dtype=np.int64)
        apply_rule(q, path, actions, step_rewards, config, layers)
    return total


def train_grid(
    problem: GridProblem,
    algorithm: str,
    episodes: int,
    *,
    seed: int = 0,
    trials: Sequence[int] | int = 1,
    config: LearningConfig = LearningConfig(epsilon=0.15),
    engine: Engine = "numba",
    visit_episodes: int = 0,
    observe_time: bool = True,
    progress: Callable[[int], None] | None = None,
    eval_every: int | None = None,
    eval_episodes: int = 10,
) -> GridTrainingResult:
    """Train one algorithm on the grid world, for independent trials.

    Args:
        problem: the grid world.
        algorithm: ``q``, ``local``, ``quicr`` or ``dl``.
        episodes: number of episodes ``>= 1``.
        seed: run seed; trial streams derive from it (:func:`trial_seeds`).
        trials: the trial indices to run, or a count ``N`` meaning ``0..N-1``.
        config: epsilon, alpha and the learning rule (default: the seed's grid world,
            0.15 and 0.5, TD(0)).
        engine: ``"numba"`` or ``"numpy"``; bit-identical results.
        visit_episodes: count square visits over this many final episodes.
        observe_time: the state is ``(t, square)`` (default) rather than the square alone.
        progress: called with a number of trial-episodes just finished.
        eval_every, eval_episodes: greedy evaluation, as :func:`train` (the reference
            rule plays them for both engines; training is unchanged).
    """
    if algorithm not in GRID_ALGORITHMS:
        raise ConfigError(f"algorithm must be one of {', '.join(GRID_ALGORITHMS)} on the grid world; got {algorithm!r}")
    code = SCHEME_CODES[scheme_for(algorithm)]
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ConfigError(f"episodes must be an integer >= 1, got {episodes!r}")
    if isinstance(visit_episodes, bool) or not isinstance(visit_episodes, (int, np.integer)) or not 0 <= visit_episodes <= episodes:
        raise ConfigError(f"visit_episodes must be an integer in [0, episodes], got {visit_episodes!r}")
    if engine not in ENGINES:
        raise ConfigError(f"engine must be one of {', '.join(ENGINES)}; got {engine!r}")
    trial_ids = list(range(trials)) if isinstance(trials, (int, np.integer)) else list(trials)
    if not trial_ids:
        raise ConfigError("trials must name at least one trial")
    points = evaluation_points(episodes, eval_every)
    if isinstance(eval_episodes, bool) or not isinstance(eval_episodes, (int, np.integer)) or eval_episodes < 1:
        raise ConfigError(f"eval_episodes must be an integer >= 1, got {eval_episodes!r}")
    n, horizon, squares = problem.agents, problem.horizon, problem.squares
    q = np.zeros((len(trial_ids), n, horizon if observe_time else 1, squares, 4), dtype=np.float64)
    values = np.empty((len(trial_ids), episodes))
    visits = np.zeros((len(trial_ids), squares), dtype=np.int64)
    visit_from = episodes - visit_episodes
    kernel = _load_grid_kernel(RULES[config.rule]) if engine == "numba" else None
    token_values = np.ascontiguousarray(problem.token_values)
    greedy = LearningConfig(epsilon=0.0)
    eval_values = np.zeros((len(trial_ids), points.size, eval_episodes))
    eval_streams = evaluation_generators(seed, trial_ids) if points.size else [None] * len(trial_ids)

    def evaluate(tr: int, after: int, stream: np.random.Generator) -> None:
        point = int(np.searchsorted(points, after))
        for k, u in enumerate(stream.random((eval_episodes, n, horizon))):
            eval_values[tr, point, k] = play_grid_episode(q[tr], u, problem, greedy, code, learn=False)

    for tr, (generator, eval_stream) in enumerate(zip(trial_generators(seed, trial_ids), eval_streams)):
        if points.size:
            evaluate(tr, 0, eval_stream)
        for first in range(0, episodes, DRAW_CHUNK):
            count = min(DRAW_CHUNK, episodes - first)
            draws = generator.random((DRAW_CHUNK, n, horizon))[:count]
            # Cut the chunk at evaluation points (every update is applied by the end of its episode).
            cuts = [0, *(int(p) - first for p in points if first < p < first + count), count]
            for a, b in zip(cuts[:-1], cuts[1:]):
                if kernel is not None:
                    kernel(q[tr], draws[a:b], problem.next_square, problem.start, token_values,
                           float(config.epsilon), float(config.alpha), float(config.lam), bool(config.first_visit),
                           code, visit_from - first - a, values[tr, first + a : first + b], visits[tr])
                else:
                    for e in range(a, b):
                        counted = visits[tr] if first + e >= visit_from else None
                        values[tr, first + e] = play_grid_episode(q[tr], draws[e], problem, config, code, counted)
                if points.size and first + b in points and first + b > 0:
                    evaluate(tr, first + b, eval_stream)
            if progress is not None:
                progress(count)
    bound = problem.upper_bound()
    evaluation = Evaluation(
        after=points, global_reward=eval_values, optimum=np.full_like(eval_values, bound),
        occupancy=np.zeros((*eval_values.shape, 0), dtype=np.int64),
    ) if points.size else None
    return GridTrainingResult(global_reward=values, optimum=np.full_like(values, bound), visits=visits, q=q,
                              evaluation=evaluation)


def _load_grid_kernel(rule: int):
    """The compiled grid kernel of a rule code (see :func:`load_kernels`)."""
    try:
        from quicr_traffic import _grid_kernels
    except ImportError as exc:
        raise DependencyError(
            f"the 'numba' engine needs numba ({exc}); pip install numba, or pass engine='numpy'"
        ) from exc
    return _grid_kernels.grid_kernel(rule)
