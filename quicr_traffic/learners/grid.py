"""Training on the seed's grid world (Sec. 4; :mod:`quicr_traffic.gridworld`), on the same rules."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from quicr_traffic.errors import ConfigError, DependencyError
from quicr_traffic.gridworld import RIGHT, GridProblem, step_outcome
from quicr_traffic.learners.config import (DRAW_CHUNK, ENGINES, GRID_ALGORITHMS, RULES, Engine, LearningConfig,
                                           is_discount, scheme_for)
from quicr_traffic.learners.rule import select_actions
from quicr_traffic.learners.traces import apply_rule
from quicr_traffic.learners.trials import Evaluation, evaluation_generators, evaluation_points, trial_generators
from quicr_traffic.rewards import SCHEME_CODES, token_rewards, token_step_value, track_sole_observers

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
# :func:`evaluation_generators`, as on the road model. A discount ``gamma < 1``
# (``[grid] discount``, which the seed's footnote 2 allows) scales rule ``q``'s
# bootstrapped term only; the other rules' end-of-episode updates
# (:func:`apply_rule`, shared with the road model) are undiscounted, so
# :func:`train_grid` refuses ``gamma < 1`` for them rather than ignore it.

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
    visits: NDArray[np.int64] | None = None, *, learn: bool = True, discount: float = 1.0,
    record: NDArray[np.int64] | None = None,
) -> float:
    """Play and learn one grid-world episode of one trial (the reference rule, vectorised over agents).

    Args:
        q: one trial's Q-table, shape ``(n, L, S, 4)``, updated in place: ``L = T``
            layers when the state includes the step index, else ``L = 1``.
        u: the episode's draws, shape ``(n, T)``.
        problem: the grid world.
        config: epsilon, alpha and the learning rule (:func:`apply_rule`).
        code: reward scheme, ``rewards.SCHEME_CODES`` of one of ``rewards.GRID_SCHEMES``.
        visits: if given, shape ``(S,)``; each agent-step adds 1 on the square it ends on.
        learn: update ``q``; ``False`` only plays (greedy evaluation, with ``epsilon = 0``).
        discount: ``gamma`` of rule ``q``'s target ``r + gamma max_a Q(s', a)``, in ``(0, 1]``
            (checked by :func:`train_grid`; 1, the default, is the undiscounted rule bit for bit).
        record: if given, int64 of shape ``(n, T)``; receives each agent's action at each step (what
            :mod:`quicr_traffic.grid_alignment` samples a learned policy's episodes with).

    Returns:
        The episode value ``G``.
    """
    n, horizon, squares = problem.agents, problem.horizon, problem.squares
    agent = np.arange(n)
    remaining = problem.token_values.copy()
    sole = np.full(squares, -1, dtype=np.int64)  # quicr_episode's per-token state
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
        rewards = token_rewards(code, new, problem.next_square[square, RIGHT], count, occupied, remaining,
                                problem.per_agent, sole, problem.token_values)
        total += token_step_value(occupied, remaining, count, problem.per_agent)
        if code == SCHEME_CODES["quicr_episode"]:
            track_sole_observers(sole, new, count, occupied, remaining)
        if online:
            future = q[agent, after, new].max(axis=-1) if t + 1 < horizon else 0.0
            q[agent, layer, square, action] += config.alpha * (rewards + discount * future
                                                               - q[agent, layer, square, action])
        remaining[occupied] = 0.0
        if visits is not None:
            np.add.at(visits, new, 1)
        path[:, t + 1], actions[:, t], step_rewards[:, t] = new, action, rewards
        square = new
    if learn and not online:
        layers = np.arange(horizon + 1) if timed else np.zeros(horizon + 1, dtype=np.int64)
        apply_rule(q, path, actions, step_rewards, config, layers)
    if record is not None:
        record[...] = actions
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
    discount: float = 1.0,
    progress: Callable[[int], None] | None = None,
    eval_every: int | None = None,
    eval_episodes: int = 10,
) -> GridTrainingResult:
    """Train one algorithm on the grid world, for independent trials.

    Args:
        problem: the grid world.
        algorithm: one of ``GRID_ALGORITHMS``: ``q``, ``local``, ``quicr``, ``dl`` or ``quicr_episode`` (QUICR with
            the agent in the absorbing state for the whole episode, ``rewards.token_rewards``).
        episodes: number of episodes ``>= 1``.
        seed: run seed; trial streams derive from it (:func:`trial_seeds`).
        trials: the trial indices to run, or a count ``N`` meaning ``0..N-1``.
        config: epsilon, alpha and the learning rule (default: the seed's grid world,
            0.15 and 0.5, TD(0)).
        engine: ``"numba"`` or ``"numpy"``; bit-identical results.
        visit_episodes: count square visits over this many final episodes.
        observe_time: the state is ``(t, square)`` (default) rather than the square alone.
        discount: ``gamma`` in ``(0, 1]`` of rule ``q``'s target (``[grid] discount``); below 1 only with
            rule ``q``. The default, 1, is the undiscounted rule, bit for bit.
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
    if not is_discount(discount):
        raise ConfigError(f"discount must be a number in (0, 1], got {discount!r}")
    if discount < 1.0 and config.rule != "q":
        raise ConfigError(f"discount {discount!r} < 1 needs rule 'q' (the other rules are undiscounted); got rule "
                          f"{config.rule!r}")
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
                           code, problem.per_agent, visit_from - first - a, values[tr, first + a : first + b],
                           visits[tr], float(discount))
                else:
                    for e in range(a, b):
                        counted = visits[tr] if first + e >= visit_from else None
                        values[tr, first + e] = play_grid_episode(q[tr], draws[e], problem, config, code, counted,
                                                                 discount=discount)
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
