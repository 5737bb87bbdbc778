"""Measured alignment and sensitivity of the grid world's reward schemes (seed Sec. 3.3, 3.4, 4.2).

The grid analogue of :mod:`quicr_traffic.alignment`, with its definitions,
its deviation model and its summary (:func:`summarize`, :func:`alignment_by_step`
and :data:`COLUMNS` are that module's, shared). The grid world pays at every
step, so an agent's reward here is its **episode return**: the undiscounted
sum over steps of its per-step reward under a scheme. ``G`` is the episode's
system value (:func:`quicr_traffic.gridworld.episode_value`), which is also
``global``'s return.

**Schemes** (:data:`DEFAULT_SCHEMES`, the grid's five, ``rewards.GRID_SCHEMES``):
``global``; ``local``; ``quicr``, this package's variant (agent ``i`` in the
absorbing state at the current step only); ``dl`` (agent ``i`` on the square
action 0, right, would have reached from its previous square); and
``quicr_episode``, the seed's definition (agent ``i`` absorbed for the whole
episode), whose returns sum to ``G - G_{-i}``.

**Deviation model.** A deviation of agent ``i`` picks a step ``t`` uniformly in
``[0, T)`` and an action ``a' != a_t`` uniformly among the other three
(:func:`draw_deviations`); the agent takes its recorded actions before ``t``,
``a'`` at ``t``, and replays its recorded actions (moves) after ``t`` from
wherever it now is (:func:`deviate`). The others keep their actions. Agents do
not block each other, so only agent ``i``'s path changes, but the token
history, and so everybody's rewards, can. Every return comes from the reward
layer (:func:`quicr_traffic.rewards.token_rewards`), driven over the episode
as the engines drive it (:func:`episode_rewards`).

* ``alignment(s)``: the fraction of sampled ``(episode, agent)`` deviations with
  ``sign(delta R_i) == sign(delta G)``, ``R_i`` agent ``i``'s return under ``s``,
  among those with ``delta G != 0``; also restricted to deviations at the last
  step ``t = T - 1`` (``alignment_last_step``), and per step
  (:func:`alignment_by_step`). ``global`` and ``quicr_episode`` are 1 by
  construction (``delta R_i = delta G - delta G_{-i}`` and ``G_{-i}`` does not
  hold agent ``i``). ``local`` is not aligned (a token shared with another
  agent pays both in full); neither is ``quicr`` through time (a token it pays
  ``i`` for may be observed by another agent later anyway) nor ``dl`` (its
  counterfactual square moves with the agent's path). Both are aligned at the
  last step: a deviation there changes only ``r_{T-1}``, and their
  counterfactual at that step is the same whichever action the agent takes.
* ``sensitivity(s)``: mean ``|delta R_i|`` from agent ``i``'s own deviation over mean
  ``|delta R_i|`` when every *other* agent deviates once (independent draws of
  the same model, all in one world) while ``i`` keeps its actions.

With one agent every scheme but ``dl`` pays ``G`` (the world without the agent
pays nothing). Changes within rounding, ``|delta| <= rtol * max |G|``
(``rtol = 1e-9``), count as zero, as in :mod:`quicr_traffic.alignment`.

Cost: one replay of ``T`` steps per world, and a batch of ``E`` episodes of
``n`` agents has ``E (2 n + 1)`` worlds (recorded, ``n`` own and ``n`` others'
deviations); each step costs ``O(n K)`` for ``K`` schemes. The default engine
(``numba``, :mod:`quicr_traffic._grid_alignment_kernels`) measures 200 episodes
of 40 agents, ``T = 20``, on the 20 x 20 Edge grid, all five schemes, in 1-1.5 s
(measured on this project's 2-core machine; the kernel compiles once in about
15 s and is cached on disk, then loads in about 2 s per process); ``numpy``,
the plain reference, in about 30 s.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from quicr_traffic.alignment import COLUMNS, DeviationEffects, Deviations, alignment_by_step, draw_deviations, summarize
from quicr_traffic.errors import ConfigError, DependencyError
from quicr_traffic.gridworld import ACTIONS, RIGHT, GridProblem, episode_value, step_outcome
from quicr_traffic.learners import ENGINES, GRID_ALGORITHMS, Engine, GridTrainingResult, LearningConfig
from quicr_traffic.learners import play_grid_episode, train_grid
from quicr_traffic.rewards import GRID_SCHEMES, SCHEME_CODES, token_rewards, token_step_value, track_sole_observers

__all__ = [
    "COLUMNS",
    "DEFAULT_SCHEMES",
    "DEVIATION_STREAM",
    "DeviationEffects",
    "Deviations",
    "GridEpisodeSample",
    "PLAY_STREAM",
    "alignment_by_step",
    "deviate",
    "deviation_effects",
    "draw_deviations",
    "episode_returns",
    "episode_rewards",
    "learned_alignment",
    "measure",
    "paths",
    "play_learned_episodes",
    "random_policy_episodes",
    "sample_learned_episodes",
    "summarize",
]

#: The grid world's five schemes (``rewards.GRID_SCHEMES``).
DEFAULT_SCHEMES: Final[tuple[str, ...]] = GRID_SCHEMES

#: Spawn-key component of the played episodes' draws of :func:`play_learned_episodes`; no training stream uses it.
PLAY_STREAM: Final = 0x504C4159
#: Spawn-key component of :func:`learned_alignment`'s deviation draws.
DEVIATION_STREAM: Final = 0x44455649


@dataclass(frozen=True)
class GridEpisodeSample:
    """A batch of played episodes of one grid problem.

    Attributes:
        actions: each agent's action at each step, int64, shape ``(episodes, n, T)``.
        squares: each agent's square after each step, int64, shape ``(episodes, n, T + 1)`` (index 0: the start).
        trial: the trial whose policy played each episode, int64, shape ``(episodes,)``.
        global_reward: ``G`` of each episode, shape ``(episodes,)``.
        optimum: the normaliser of each episode (:meth:`GridProblem.upper_bound`), shape ``(episodes,)``.
    """

    actions: NDArray[np.int64]
    squares: NDArray[np.int64]
    trial: NDArray[np.int64]
    global_reward: NDArray[np.float64]
    optimum: NDArray[np.float64]

    @property
    def performance(self) -> NDArray[np.float64]:
        """``G / bound`` of each episode (the grid learners' performance)."""
        return self.global_reward / self.optimum

    def of_trial(self, trial: int) -> GridEpisodeSample:
        """The episodes played by one trial's policy."""
        keep = self.trial == trial
        if not keep.any():
            raise ConfigError(f"trial must be one of {sorted(set(self.trial.tolist()))}, got {trial!r}")
        return GridEpisodeSample(self.actions[keep], self.squares[keep], self.trial[keep], self.global_reward[keep],
                                 self.optimum[keep])


# --------------------------------------------------------------------------- episodes through the reward layer


def paths(problem: GridProblem, actions: NDArray[np.int64]) -> NDArray[np.int64]:
    """Each agent's square after each step when it takes ``actions`` from the start square.

    Args:
        problem: the grid world.
        actions: int, shape ``(..., n, T)``.

    Returns:
        int64, shape ``(..., n, T + 1)``; index 0 is the start square.
    """
    actions = np.asarray(actions)
    squares = np.empty(actions.shape[:-1] + (actions.shape[-1] + 1,), dtype=np.int64)
    squares[..., 0] = problem.start
    for t in range(actions.shape[-1]):
        squares[..., t + 1] = problem.next_square[squares[..., t], actions[..., t]]
    return squares


def episode_rewards(
    problem: GridProblem, actions: NDArray[np.int64], schemes: Sequence[str] = DEFAULT_SCHEMES
) -> tuple[dict[str, NDArray[np.float64]], NDArray[np.float64]]:
    """Every step's rewards of one episode under each scheme: the reward layer driven as the engines drive it.

    Each step: the agents move, then :func:`~quicr_traffic.rewards.token_rewards` pays them, then
    :func:`~quicr_traffic.rewards.track_sole_observers` advances ``quicr_episode``'s per-token state, then the
    step's tokens are marked observed.

    Args:
        problem: the grid world.
        actions: agent ``i``'s action at step ``t``, int, shape ``(n, T)``.
        schemes: any of :data:`DEFAULT_SCHEMES`.

    Returns:
        ``(rewards, system)``: scheme -> rewards, shape ``(n, T)``; the system reward ``r_t`` of each step,
        shape ``(T,)`` (``G = sum_t r_t``).
    """
    _check_problem(problem)
    schemes = _validate_schemes(schemes)
    actions = np.asarray(actions)
    if actions.ndim != 2:
        raise ConfigError(f"actions must have shape ({problem.agents}, {problem.horizon}) (one episode), "
                          f"got {actions.shape}")
    actions = _validate_actions(actions[None], problem)[0]
    n, horizon = actions.shape
    remaining = problem.token_values.copy()
    sole = np.full(problem.squares, -1, dtype=np.int64)
    square = np.full(n, problem.start, dtype=np.int64)
    out = {s: np.empty((n, horizon)) for s in schemes}
    system = np.empty(horizon)
    for t in range(horizon):
        new = problem.next_square[square, actions[:, t]]
        count, occupied = step_outcome(new, problem.squares)
        cf = problem.next_square[square, RIGHT]
        for s in schemes:
            out[s][:, t] = token_rewards(SCHEME_CODES[s], new, cf, count, occupied, remaining, problem.per_agent, sole,
                                         problem.token_values)
        system[t] = token_step_value(occupied, remaining, count, problem.per_agent)
        track_sole_observers(sole, new, count, occupied, remaining)
        remaining[occupied] = 0.0
        square = new
    return out, system


def episode_returns(
    problem: GridProblem, actions: NDArray[np.int64], schemes: Sequence[str] = DEFAULT_SCHEMES
) -> tuple[dict[str, NDArray[np.float64]], float]:
    """Each agent's episode return under each scheme, and ``G`` (the plain reference of the compiled kernel).

    Returns and ``G`` are summed step by step from 0.0 (the kernel's order, and
    :func:`~quicr_traffic.gridworld.episode_value`'s).

    Args:
        problem, actions, schemes: as :func:`episode_rewards`.

    Returns:
        ``(returns, G)``: scheme -> returns, shape ``(n,)``; the episode value.
    """
    rewards, system = episode_rewards(problem, actions, schemes)
    returns = {}
    for s, r in rewards.items():
        total = np.zeros(r.shape[0])
        for t in range(r.shape[1]):
            total = total + r[:, t]
        returns[s] = total
    g = 0.0
    for r_t in system:
        g += float(r_t)
    return returns, g


# --------------------------------------------------------------------------- deviations


def deviate(actions: NDArray[np.int64], deviations: Deviations) -> NDArray[np.int64]:
    """Every agent's actions had it deviated (each agent on its own): ``a'`` at its step, the recorded ones elsewhere.

    The moves after the deviation step are the recorded ones, replayed from
    wherever the deviation left the agent (:func:`paths` of the result).

    Args:
        actions: recorded actions, shape ``(episodes, n, T)``.
        deviations: one per (episode, agent), shape ``(episodes, n)``.

    Returns:
        int64, shape ``(episodes, n, T)``.
    """
    actions = np.asarray(actions)
    if actions.ndim != 3:
        raise ConfigError(f"actions must have shape (episodes, n, T), got {actions.shape}")
    _validate_deviations("deviations", deviations, actions.shape[:2], actions.shape[2], ACTIONS)
    out = actions.astype(np.int64, copy=True)
    np.put_along_axis(out, np.asarray(deviations.step)[..., None], np.asarray(deviations.action)[..., None], axis=-1)
    return out


def deviation_effects(
    actions: NDArray[np.int64],
    problem: GridProblem,
    own: Deviations,
    others: Deviations | None = None,
    *,
    schemes: Sequence[str] = DEFAULT_SCHEMES,
    rtol: float = 1e-9,
    engine: Engine = "numba",
) -> DeviationEffects:
    """Changes of ``G`` and of each scheme's episode return under given deviations.

    Args:
        actions: recorded actions, int, shape ``(episodes, n, T)`` (every agent starts on ``problem.start``).
        problem: the grid world.
        own: each agent's own deviation, shape ``(episodes, n)``: world ``(e, i)`` is episode ``e`` with agent
            ``i``'s deviation alone.
        others: deviations of the "other agents" for sensitivity, shape ``(episodes, n)``: for agent ``i``, every
            ``j != i`` takes ``others``' deviation ``j`` while ``i`` keeps its actions. ``None`` skips it.
        schemes: the schemes to measure (any of :data:`DEFAULT_SCHEMES`).
        rtol: changes of magnitude at most ``rtol * max |G|`` count as zero.
        engine: ``"numba"`` (compiled) or ``"numpy"`` (the plain reference, :func:`episode_returns` per world);
            identical floats.

    Returns:
        A :class:`~quicr_traffic.alignment.DeviationEffects`: ``delta_g`` and ``own``/``others`` of shape
        ``(episodes, n)``, in units of ``G`` (token value).
    """
    _check_problem(problem)
    actions = _validate_actions(actions, problem)
    schemes = _validate_schemes(schemes)
    if isinstance(rtol, bool) or not isinstance(rtol, (int, float)) or not np.isfinite(rtol) or rtol < 0:
        raise ConfigError(f"rtol must be finite and >= 0, got {rtol!r}")
    _check_engine(engine)
    episodes, n, horizon = actions.shape
    _validate_deviations("own", own, (episodes, n), horizon, ACTIONS)
    if others is not None:
        _validate_deviations("others", others, (episodes, n), horizon, ACTIONS)
    wanted = tuple(dict.fromkeys(("global",) + schemes))  # G is global's return; kept for the zero band
    worlds = _kernel_worlds if engine == "numba" else _reference_worlds

    recorded, g = worlds(problem, actions, None, "recorded", wanted)  # (episodes, n, K), (episodes, 1)
    own_ret, own_g = worlds(problem, actions, own, "own", wanted)
    own_delta = {s: own_ret[..., k] - recorded[..., k] for k, s in enumerate(wanted)}
    g_scale = max(float(np.abs(g).max()), float(np.abs(own_g).max()))
    others_delta: dict[str, NDArray[np.float64]] = {}
    if others is not None:
        oth_ret, oth_g = worlds(problem, actions, others, "others", wanted)
        others_delta = {s: oth_ret[..., wanted.index(s)] - recorded[..., wanted.index(s)] for s in schemes}
        g_scale = max(g_scale, float(np.abs(oth_g).max()))
    return DeviationEffects(
        delta_g=own_g - g,
        own={s: own_delta[s] for s in schemes},
        others=others_delta,
        last_step=np.asarray(own.step) == horizon - 1,
        zero_band=rtol * g_scale,
    )


def _kernel_worlds(problem: GridProblem, actions, dev: Deviations | None, mode: str, schemes: tuple[str, ...]):
    try:
        from quicr_traffic import _grid_alignment_kernels as kernels
    except ImportError as exc:
        raise DependencyError(f"the 'numba' engine needs numba ({exc}); pip install numba, or pass engine='numpy'"
                              ) from exc
    episodes, n, _ = actions.shape
    codes = np.array([SCHEME_CODES[s] for s in schemes], dtype=np.int64)
    if dev is None:
        step = action = np.zeros((episodes, n), dtype=np.int64)
    else:
        step = np.ascontiguousarray(dev.step, dtype=np.int64)
        action = np.ascontiguousarray(dev.action, dtype=np.int64)
    code = {"recorded": kernels.RECORDED, "own": kernels.OWN, "others": kernels.OTHERS}[mode]
    returns = np.empty((episodes, n, len(schemes)))
    value = np.empty((episodes, 1 if dev is None else n))
    kernels.kernel()(codes, np.ascontiguousarray(actions), step, action, code,
                     np.ascontiguousarray(problem.next_square), int(problem.start),
                     np.ascontiguousarray(problem.token_values), bool(problem.per_agent), returns, value)
    return returns, value


def _reference_worlds(problem: GridProblem, actions, dev: Deviations | None, mode: str, schemes: tuple[str, ...]):
    episodes, n, _ = actions.shape
    returns = np.empty((episodes, n, len(schemes)))
    if dev is None:
        value = np.empty((episodes, 1))
        for e in range(episodes):
            ret, value[e, 0] = episode_returns(problem, actions[e], schemes)
            returns[e] = np.stack([ret[s] for s in schemes], axis=-1)
        return returns, value
    deviated = deviate(actions, dev)
    value = np.empty((episodes, n))
    for e in range(episodes):
        for w in range(n):
            if mode == "own":
                world = actions[e].copy()
                world[w] = deviated[e, w]
            else:
                world = deviated[e].copy()
                world[w] = actions[e, w]
            ret, value[e, w] = episode_returns(problem, world, schemes)
            returns[e, w] = [ret[s][w] for s in schemes]
    return returns, value


# --------------------------------------------------------------------------- the measures


def measure(
    problem: GridProblem,
    actions: GridEpisodeSample | NDArray[np.int64],
    rng: np.random.Generator,
    *,
    schemes: Sequence[str] = DEFAULT_SCHEMES,
    repeats: int = 1,
    rtol: float = 1e-9,
    engine: Engine = "numba",
) -> pd.DataFrame:
    """Alignment and sensitivity of each scheme on a batch of episodes, with random deviations.

    Args:
        problem: the grid world.
        actions: a :class:`GridEpisodeSample`, or the recorded actions, int, shape ``(episodes, n, T)``.
        rng: source of the deviations (own, then others), a ``numpy.random.Generator``.
        schemes: schemes to measure.
        repeats: independent deviation draws per (episode, agent), ``>= 1``.
        rtol, engine: as :func:`deviation_effects`.

    Returns:
        A tidy frame, one row per scheme, columns :data:`COLUMNS` (``*_mean_abs`` in units of ``G``).
    """
    if isinstance(repeats, bool) or not isinstance(repeats, (int, np.integer)) or repeats < 1:
        raise ConfigError(f"repeats must be an integer >= 1, got {repeats!r}")
    if not isinstance(rng, np.random.Generator):
        raise ConfigError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    _check_problem(problem)
    recorded = actions.actions if isinstance(actions, GridEpisodeSample) else actions
    recorded = _validate_actions(recorded, problem)
    if repeats > 1:
        recorded = np.concatenate([recorded] * repeats)
    own = draw_deviations(recorded, ACTIONS, rng)
    others = draw_deviations(recorded, ACTIONS, rng)
    return summarize(deviation_effects(recorded, problem, own, others, schemes=schemes, rtol=rtol, engine=engine))


# --------------------------------------------------------------------------- episodes to measure


def random_policy_episodes(problem: GridProblem, episodes: int, rng: np.random.Generator) -> GridEpisodeSample:
    """Episodes of agents who act uniformly at random from the start square.

    Returns:
        A :class:`GridEpisodeSample` with ``trial`` all 0.
    """
    _check_problem(problem)
    _check_positive_int("episodes", episodes)
    if not isinstance(rng, np.random.Generator):
        raise ConfigError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    actions = rng.integers(0, ACTIONS, size=(episodes, problem.agents, problem.horizon)).astype(np.int64)
    value = np.array([episode_value(problem, a) for a in actions])
    return GridEpisodeSample(
        actions=actions, squares=paths(problem, actions), trial=np.zeros(episodes, dtype=np.int64),
        global_reward=value, optimum=np.full(episodes, problem.upper_bound()),
    )


def play_learned_episodes(
    problem: GridProblem,
    q: NDArray[np.float64],
    samples_per_trial: int,
    *,
    config: LearningConfig = LearningConfig(epsilon=0.15),
    seed: int = 0,
    trials: Sequence[int] | None = None,
    rng: np.random.Generator | None = None,
) -> GridEpisodeSample:
    """Episodes of learned policies: each trial's final Q-table played epsilon-greedily, without learning.

    Every episode is one call of :func:`~quicr_traffic.learners.play_grid_episode`
    (the engines' rule: epsilon-greedy on one uniform per agent-step, ties among
    the greedy actions broken by the same uniform) with ``learn=False``, so the
    samples are independent draws of each trial's fixed policy and ``q`` is
    left untouched. With the step in the state (the default) an episode is
    also what the trainer would have played next: online updates within an
    episode are never read in it.

    Args:
        problem: the grid world.
        q: final Q-tables, shape ``(trials, n, L, S, 4)`` (``GridTrainingResult.q``; ``L = T`` with the step in
            the state, else 1).
        samples_per_trial: episodes played per trial, ``>= 1``.
        config: its ``epsilon`` is the policy's exploration (the training one, e.g. 0.15).
        seed: run seed; trial ``k``'s draws are its own stream, ``SeedSequence(seed, spawn_key=(k, PLAY_STREAM))``,
            so they do not depend on the other trials or on the algorithm (common random numbers).
        trials: the trial index of each table (labels and streams), default ``0 .. trials - 1``.
        rng: if given, the draws come from its children instead (``rng.spawn``, one per trial).

    Returns:
        A :class:`GridEpisodeSample` of ``trials * samples_per_trial`` episodes, trial-major.
    """
    _check_problem(problem)
    _check_positive_int("samples_per_trial", samples_per_trial)
    q = np.asarray(q)
    n, horizon, squares = problem.agents, problem.horizon, problem.squares
    if q.ndim != 5 or q.shape[0] < 1 or q.shape[1] != n or q.shape[2] not in (1, horizon) or q.shape[3:] != (squares,
                                                                                                            ACTIONS):
        raise ConfigError(f"q must have shape (trials, {n}, {horizon} or 1, {squares}, {ACTIONS}), got {q.shape}")
    if not isinstance(config, LearningConfig):
        raise ConfigError(f"config must be a LearningConfig, got {type(config).__name__}")
    labels = list(range(q.shape[0])) if trials is None else [int(t) for t in _trial_ids(trials)]
    if len(labels) != q.shape[0]:
        raise ConfigError(f"trials must name one index per Q-table ({q.shape[0]}), got {len(labels)}")
    if rng is not None and not isinstance(rng, np.random.Generator):
        raise ConfigError(f"rng must be a numpy.random.Generator or None, got {type(rng).__name__}")
    streams = rng.spawn(len(labels)) if rng is not None else [_stream(seed, t, PLAY_STREAM) for t in labels]
    total = len(labels) * samples_per_trial
    actions = np.empty((total, n, horizon), dtype=np.int64)
    value = np.empty(total)
    code = SCHEME_CODES["global"]  # unused without learning; the cheapest
    for k, stream in enumerate(streams):
        for j in range(samples_per_trial):
            e = k * samples_per_trial + j
            value[e] = play_grid_episode(q[k], stream.random((n, horizon)), problem, config, code, learn=False,
                                         record=actions[e])
    return GridEpisodeSample(
        actions=actions, squares=paths(problem, actions),
        trial=np.repeat(np.asarray(labels, dtype=np.int64), samples_per_trial),
        global_reward=value, optimum=np.full(total, problem.upper_bound()),
    )


def sample_learned_episodes(
    problem: GridProblem,
    algorithm: str,
    *,
    episodes: int,
    samples_per_trial: int,
    trials: Sequence[int] | int = 1,
    seed: int = 0,
    config: LearningConfig = LearningConfig(epsilon=0.15),
    engine: Engine = "numba",
    observe_time: bool = True,
    rng: np.random.Generator | None = None,
) -> GridEpisodeSample:
    """Train an algorithm on the grid world (:func:`~quicr_traffic.learners.train_grid`), then sample its policies.

    Args:
        problem: the grid world.
        algorithm: one of ``GRID_ALGORITHMS`` (``q``, ``local``, ``quicr``, ``dl``, ``quicr_episode``).
        episodes: training episodes per trial, ``>= 1``.
        samples_per_trial: episodes played per trial's final policy, ``>= 1``.
        trials: the trial indices, or a count ``N`` meaning ``0 .. N - 1`` (train_grid's).
        seed: run seed of the training and of the played episodes (:func:`play_learned_episodes`).
        config: epsilon, alpha and rule, for training; its epsilon for playing.
        engine: training engine.
        observe_time: the state is ``(t, square)`` (default) rather than the square alone.
        rng: as :func:`play_learned_episodes`.

    Returns:
        A :class:`GridEpisodeSample`, trial-major.
    """
    if algorithm not in GRID_ALGORITHMS:
        raise ConfigError(f"algorithm must be one of {', '.join(GRID_ALGORITHMS)} on the grid world; got {algorithm!r}")
    ids = _trial_ids(trials)
    result = train_grid(problem, algorithm, episodes, seed=seed, trials=ids, config=config, engine=engine,
                        observe_time=observe_time)
    return play_learned_episodes(problem, result.q, samples_per_trial, config=config, seed=seed, trials=ids, rng=rng)


def learned_alignment(
    problem: GridProblem,
    algorithms: Sequence[str],
    *,
    episodes: int | None = None,
    samples_per_trial: int,
    trials: Sequence[int] | int = 1,
    seed: int = 0,
    schemes: Sequence[str] = DEFAULT_SCHEMES,
    config: LearningConfig = LearningConfig(epsilon=0.15),
    results: Mapping[str, GridTrainingResult] | None = None,
    repeats: int = 1,
    rtol: float = 1e-9,
    engine: Engine = "numba",
) -> pd.DataFrame:
    """Alignment and sensitivity of every scheme on the states each algorithm's learned policies visit, per trial.

    For each algorithm and trial, ``samples_per_trial`` episodes of that trial's
    final policy are measured (:func:`measure`). All draws derive from ``seed``
    and the trial alone, the same for every algorithm (the played episodes,
    :data:`PLAY_STREAM`; the deviations, :data:`DEVIATION_STREAM`), so a row does
    not depend on which other algorithms or trials are listed, and rows of one
    trial are paired across algorithms (e.g. DL's and QUICR's sensitivity).

    Args:
        problem: the grid world.
        algorithms: the algorithms whose policies are sampled (``GRID_ALGORITHMS``).
        episodes: training episodes per trial (train_grid with ``seed``, ``trials``, ``config``, ``engine``);
            unused for an algorithm whose training is given in ``results``.
        samples_per_trial: episodes sampled per trial's policy, ``>= 1``.
        trials: trial indices or a count, as train_grid's; with ``results``, the trial index of each of its
            Q-tables.
        seed: run seed of the training, the played episodes and the deviations.
        schemes, repeats, rtol: as :func:`measure`.
        config: epsilon, alpha and rule, for training; its epsilon for playing.
        results: algorithm -> a finished :class:`~quicr_traffic.learners.GridTrainingResult` of those trials,
            used instead of training.
        engine: the training engine and :func:`deviation_effects`' engine.

    Returns:
        A tidy frame, one row per (algorithm, trial, scheme): ``algorithm`` (the policy's trainer), ``trial``,
        ``performance`` (mean ``G / bound`` of its sampled episodes), then the columns :data:`COLUMNS`.
    """
    algorithms = tuple(algorithms)
    if not algorithms:
        raise ConfigError("algorithms must name at least one algorithm")
    bad = [a for a in algorithms if a not in GRID_ALGORITHMS]
    if bad:
        raise ConfigError(f"algorithms must be among {', '.join(GRID_ALGORITHMS)} on the grid world; got {bad[0]!r}")
    results = dict(results or {})
    unknown = [a for a in results if a not in algorithms]
    if unknown:
        raise ConfigError(f"results has a training of {unknown[0]!r}, which algorithms does not list")
    if any(a not in results for a in algorithms):
        _check_positive_int("episodes", episodes)
    _check_positive_int("samples_per_trial", samples_per_trial)
    ids = _trial_ids(trials)
    frames = []
    for algorithm in algorithms:
        if algorithm in results:
            q = results[algorithm].q
        else:
            q = train_grid(problem, algorithm, episodes, seed=seed, trials=ids, config=config, engine=engine).q
        sample = play_learned_episodes(problem, q, samples_per_trial, config=config, seed=seed, trials=ids)
        for trial in ids:
            part = sample.of_trial(trial)
            frame = measure(problem, part, _stream(seed, trial, DEVIATION_STREAM), schemes=schemes, repeats=repeats,
                            rtol=rtol, engine=engine)
            frame.insert(0, "performance", float(part.performance.mean()))
            frame.insert(0, "trial", int(trial))
            frame.insert(0, "algorithm", algorithm)
            frames.append(frame)
    return pd.concat(frames, ignore_index=True)


# --------------------------------------------------------------------------- checks and helpers


def _stream(seed: int, trial: int, stream: int) -> np.random.Generator:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    return np.random.Generator(np.random.SFC64(np.random.SeedSequence(int(seed), spawn_key=(int(trial), stream))))


def _trial_ids(trials: Sequence[int] | int) -> list[int]:
    if isinstance(trials, (int, np.integer)) and not isinstance(trials, bool):
        _check_positive_int("trials", trials)
        return list(range(int(trials)))
    ids = list(trials)
    if not ids:
        raise ConfigError("trials must name at least one trial")
    for i in ids:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or i < 0:
            raise ConfigError(f"trials must be integer indices >= 0, got {i!r}")
    if len(set(ids)) != len(ids):
        raise ConfigError(f"trials must be distinct, got {ids}")
    return [int(i) for i in ids]


def _check_problem(problem: object) -> None:
    if not isinstance(problem, GridProblem):
        raise ConfigError(f"problem must be a GridProblem, got {type(problem).__name__}")


def _check_engine(engine: object) -> None:
    if engine not in ENGINES:
        raise ConfigError(f"engine must be one of {', '.join(ENGINES)}; got {engine!r}")


def _validate_actions(actions, problem: GridProblem) -> NDArray[np.int64]:
    actions = np.asarray(actions)
    n, horizon = problem.agents, problem.horizon
    if actions.ndim != 3 or actions.shape[1:] != (n, horizon) or actions.shape[0] < 1:
        raise ConfigError(f"actions must have shape (episodes >= 1, {n}, {horizon}), got {actions.shape}")
    if not np.issubdtype(actions.dtype, np.integer):
        raise ConfigError(f"actions must hold integers, got dtype {actions.dtype}")
    if actions.min() < 0 or actions.max() >= ACTIONS:
        raise ConfigError(f"actions must lie in [0, {ACTIONS}), got values in [{actions.min()}, {actions.max()}]")
    return actions.astype(np.int64, copy=False)


def _validate_deviations(name: str, dev: Deviations, shape: tuple[int, ...], horizon: int, n_actions: int) -> None:
    if not isinstance(dev, Deviations):
        raise ConfigError(f"{name} must be Deviations, got {type(dev).__name__}")
    step, action = np.asarray(dev.step), np.asarray(dev.action)
    if step.shape != tuple(shape) or action.shape != tuple(shape):
        raise ConfigError(f"{name} deviations must have shape {tuple(shape)}, got {step.shape} and {action.shape}")
    for what, arr, high in (("steps", step, horizon), ("actions", action, n_actions)):
        if not np.issubdtype(arr.dtype, np.integer):
            raise ConfigError(f"{name} deviation {what} must hold integers, got dtype {arr.dtype}")
        if arr.size and (arr.min() < 0 or arr.max() >= high):
            raise ConfigError(f"{name} deviation {what} must lie in [0, {high})")


def _validate_schemes(schemes: Sequence[str]) -> tuple[str, ...]:
    if isinstance(schemes, str):
        raise ConfigError(f"schemes must be a sequence of scheme names, got the string {schemes!r}")
    schemes = tuple(schemes)
    if not schemes:
        raise ConfigError("schemes must name at least one scheme")
    bad = [s for s in schemes if s not in GRID_SCHEMES]
    if bad:
        raise ConfigError(f"schemes must be among the grid's {', '.join(GRID_SCHEMES)}; got {bad[0]!r}")
    return tuple(dict.fromkeys(schemes))


def _check_positive_int(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ConfigError(f"{name} must be an integer >= 1, got {value!r}")
