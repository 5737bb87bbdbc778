"""Training on the road models: the abstract engines (numba kernel, numpy reference) and the episode player SUMO shares."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from quicr_traffic.errors import ConfigError, DependencyError
from quicr_traffic.learners.config import DRAW_CHUNK, ENGINES, RULES, Engine, LearningConfig, scheme_for
from quicr_traffic.learners.rule import select_actions
from quicr_traffic.learners.traces import apply_rule
from quicr_traffic.learners.trials import Evaluation, evaluation_generators, evaluation_points, trial_keys
from quicr_traffic.optimum import EpisodeOptimum
from quicr_traffic.rewards import SCHEME_CODES, RewardFunction, driver_rewards, occupancy, resolve_reward
from quicr_traffic.road import RoadProblem, start_roads
from quicr_traffic.streams import episode_draws, start_draws

#: Agent-steps per call of the compiled kernel (about 10 ms of it): the numpy engine draws
#: ``DRAW_CHUNK`` episodes at a time, but the kernel draws its own uniforms, so its blocks are
#: sized to make the per-call work (Python, argument unboxing, scratch arrays) negligible at
#: every driver count while progress still advances every few milliseconds. Any block gives
#: the same bits (the kernel carries the pending episode across calls).
KERNEL_BLOCK_STEPS = 2**20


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
    block = DRAW_CHUNK if engine == "numpy" else max(DRAW_CHUNK, KERNEL_BLOCK_STEPS // (n * horizon))
    for tr, (key, eval_stream) in enumerate(zip(trial_keys(seed, trial_ids), eval_streams)):
        run = trainer(problem, scheme, q[tr], config, key)
        if evaluator:
            evaluator.evaluate(tr, 0, q[tr], eval_stream)
        for first in range(0, episodes, block):
            count = min(block, episodes - first)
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
