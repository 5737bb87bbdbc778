"""Measured alignment and sensitivity of the reward schemes (seed Sec. 3.3, 3.4).

The seed argues two properties of a driver's reward ``r_i``:

* **alignment**: when driver ``i`` changes what it does, ``r_i`` moves in the
  same direction as the system utility ``G``;
* **sensitivity**: ``r_i`` responds more to driver ``i``'s own actions than to
  everybody else's.

Here both are measured on sampled episodes of the abstract road model, where
only the final step ``T`` pays (``T = 1`` is the single-step problem).

**Deviation model.** A deviation of driver ``i`` picks a step ``t`` uniformly
in ``[0, T)`` and an action ``a' != a_t`` uniformly among the others; the
driver follows its recorded roads up to step ``t``, takes ``a'``, then replays
its remaining recorded actions through ``problem.next_road``. Drivers never
block each other in the abstract model, so only driver ``i``'s final pair
``(road_{T-1}, road_T)`` changes. Every reward comes from
:func:`quicr_traffic.rewards.driver_rewards` (``G`` is the ``global`` scheme's
reward), evaluated at the final step; ``dl`` reads ``road_{T-1}`` as its
"stay" counterfactual, exactly as the learners do.

* ``alignment(s)``: the fraction of sampled ``(episode, driver)`` deviations
  with ``sign(delta r_i) == sign(delta G)``, among those with ``delta G != 0``.
  ``global`` and ``quicr`` are 1 by construction (``delta quicr_i = delta G``
  for a change of ``i`` alone); ``local`` is not aligned; ``dl`` is aligned
  within a step (deviations at ``t = T - 1``, which keep ``road_{T-1}``) but not
  through time: a deviation earlier moves its counterfactual road too.
* ``sensitivity(s)``: mean ``|delta r_i|`` from driver ``i``'s own deviation over
  mean ``|delta r_i|`` when every *other* driver deviates once (independent draws
  of the same model) while ``i`` keeps its trajectory.

Changes within rounding, ``|delta| <= rtol * max |G|`` (``rtol = 1e-9``), count
as zero: moving a driver between two identical roads is an exact tie that the
floating-point sums would otherwise report as a change of about ``1e-15``.

Cost: ``O(episodes * n * (T + m))`` array work, plus one
:func:`~quicr_traffic.rewards.driver_rewards` call per distinct counterfactual
occupancy (a deviation moves one driver, so an episode has at most ``m^2`` of
them); 200 episodes of 500 drivers take about a second.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from quicr_traffic.errors import ConfigError
from quicr_traffic.learners import Engine, LearningConfig, play_episode, scheme_for, train
from quicr_traffic.optimum import EpisodeOptimum
from quicr_traffic.rewards import (
    SCHEME_CODES,
    SCHEMES,
    agent_rewards,
    driver_rewards,
    occupancy,
)
from quicr_traffic.road import RoadProblem, start_roads

#: The seed's four schemes, in the order of its Sec. 5.1.
DEFAULT_SCHEMES: tuple[str, ...] = ("global", "local", "quicr", "dl")

#: Columns of :func:`summarize` and :func:`measure`, in order.
COLUMNS: tuple[str, ...] = (
    "scheme",
    "alignment",
    "alignment_samples",
    "alignment_last_step",
    "alignment_last_step_samples",
    "sensitivity",
    "own_mean_abs",
    "others_mean_abs",
)


@dataclass(frozen=True)
class Deviations:
    """One deviation per (episode, driver).

    Attributes:
        step: the step ``t`` whose action is replaced, int64, shape ``(episodes, n)``, in ``[0, T)``.
        action: the replacement action ``a'``, int64, shape ``(episodes, n)``, in ``[0, A)``.
    """

    step: NDArray[np.int64]
    action: NDArray[np.int64]


@dataclass(frozen=True)
class EpisodeSample:
    """A batch of played episodes of one problem.

    Attributes:
        roads: each driver's road after each step, int64, shape ``(episodes, n, T + 1)`` (index 0: start).
        actions: each driver's action at each step, int64, shape ``(episodes, n, T)``.
        trial: the trial whose policy played each episode, int64, shape ``(episodes,)``.
        global_reward: ``G`` at the end of each episode, shape ``(episodes,)``.
        optimum: ``G*`` of each episode given its start roads, shape ``(episodes,)``.
    """

    roads: NDArray[np.int64]
    actions: NDArray[np.int64]
    trial: NDArray[np.int64]
    global_reward: NDArray[np.float64]
    optimum: NDArray[np.float64]

    @property
    def performance(self) -> NDArray[np.float64]:
        """``G / G*`` of each episode; 1.0 is the best achievable."""
        return self.global_reward / self.optimum


@dataclass(frozen=True)
class DeviationEffects:
    """What deviations did to ``G`` and to each scheme's final reward, per (episode, driver).

    Attributes:
        delta_g: ``G`` after driver ``i``'s own deviation minus ``G`` recorded, shape ``(episodes, n)``.
        own: scheme -> ``delta r_i`` from driver ``i``'s own deviation, shape ``(episodes, n)``.
        others: scheme -> ``delta r_i`` when all other drivers deviate, shape ``(episodes, n)``;
            empty when no such deviations were given.
        last_step: whether the own deviation was at ``t = T - 1``, bool, shape ``(episodes, n)``.
        zero_band: changes of magnitude at most this count as zero (rounding), units of ``G``.
    """

    delta_g: NDArray[np.float64]
    own: dict[str, NDArray[np.float64]]
    others: dict[str, NDArray[np.float64]]
    last_step: NDArray[np.bool_]
    zero_band: float


# --------------------------------------------------------------------------- deviations


def draw_deviations(actions: NDArray[np.int64], n_actions: int, rng: np.random.Generator) -> Deviations:
    """One uniform deviation per (episode, driver): a step, and an action other than the recorded one.

    Args:
        actions: recorded actions, shape ``(episodes, n, T)``.
        n_actions: actions per state ``A >= 2`` (``problem.actions``).
        rng: source of the draws.

    Returns:
        :class:`Deviations` of shape ``(episodes, n)``.
    """
    actions = np.asarray(actions)
    if actions.ndim != 3 or actions.shape[-1] < 1:
        raise ConfigError(f"actions must have shape (episodes, n, T) with T >= 1, got {actions.shape}")
    if isinstance(n_actions, bool) or not isinstance(n_actions, (int, np.integer)) or n_actions < 2:
        raise ConfigError(f"n_actions must be an integer >= 2 to deviate at all, got {n_actions!r}")
    episodes, n, horizon = actions.shape
    step = rng.integers(0, horizon, size=(episodes, n))
    recorded = np.take_along_axis(actions, step[..., None], axis=-1)[..., 0]
    action = (recorded + rng.integers(1, n_actions, size=(episodes, n))) % n_actions
    return Deviations(step=step.astype(np.int64), action=action.astype(np.int64))


def replay(
    roads: NDArray[np.int64], actions: NDArray[np.int64], deviations: Deviations, next_road: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Each driver's final two roads had it deviated (each driver on its own; no interaction).

    The recorded roads are kept up to the deviation step (so episodes recorded on
    another road model, e.g. SUMO, keep their history); from there the
    replacement action and then the recorded actions go through ``next_road``.

    Args:
        roads: recorded roads, shape ``(episodes, n, T + 1)``.
        actions: recorded actions, shape ``(episodes, n, T)``.
        deviations: one per (episode, driver).
        next_road: transition table, shape ``(m, A)``.

    Returns:
        ``(road_{T-1}, road_T)`` after the deviation, each int64 of shape ``(episodes, n)``.
    """
    horizon = actions.shape[-1]
    road = roads[..., 0]
    prev = road
    for t in range(horizon):
        action = np.where(deviations.step == t, deviations.action, actions[..., t])
        moved = next_road[road, action]
        prev, road = road, np.where(deviations.step > t, roads[..., t + 1], moved)
    return prev, road


# --------------------------------------------------------------------------- rewards of counterfactual worlds


def _rewards_in_worlds(
    schemes: Sequence[str],
    road: NDArray[np.int64],
    prev: NDArray[np.int64],
    k: NDArray[np.int64],
    tables: tuple[NDArray[np.float64], NDArray[np.float64]],
) -> dict[str, NDArray[np.float64]]:
    """Final reward of single drivers, each in its own world.

    Args:
        schemes: scheme names.
        road, prev: the driver's final and previous road, shape ``(S,)``.
        k: occupancy of the driver's world (the driver included), shape ``(S, m)``.
        tables: :func:`quicr_traffic.rewards.reward_tables` covering every count.

    Returns:
        scheme -> rewards, shape ``(S,)``.
    """
    # A driver's reward depends only on (its road, its previous road, k), so the
    # drivers of one world are gathered by a single driver_rewards call.
    worlds, inverse = np.unique(k, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    order = np.argsort(inverse, kind="stable")
    bounds = np.searchsorted(inverse[order], np.arange(worlds.shape[0] + 1))
    out = {s: np.empty(road.shape[0]) for s in schemes}
    for w in range(worlds.shape[0]):
        idx = order[bounds[w] : bounds[w + 1]]
        for s in schemes:
            out[s][idx] = driver_rewards(SCHEME_CODES[s], road[idx], prev[idx], worlds[w], *tables)
    return out


def deviation_effects(
    roads: NDArray[np.int64],
    actions: NDArray[np.int64],
    problem: RoadProblem,
    own: Deviations,
    others: Deviations | None = None,
    *,
    schemes: Sequence[str] = DEFAULT_SCHEMES,
    rtol: float = 1e-9,
) -> DeviationEffects:
    """Changes of ``G`` and of each scheme's final reward under given deviations.

    Args:
        roads: recorded roads, int, shape ``(episodes, n, T + 1)``.
        actions: recorded actions, int, shape ``(episodes, n, T)``.
        problem: the road problem (drivers ``n``, horizon ``T``, ``next_road``, road set).
        own: each driver's own deviation, shape ``(episodes, n)``.
        others: deviations of the "other drivers" for sensitivity, shape
            ``(episodes, n)``: for driver ``i``, every ``j != i`` takes ``others``'
            deviation ``j`` while ``i`` keeps its trajectory. ``None`` skips it.
        schemes: the schemes to measure (any of ``quicr_traffic.rewards.SCHEMES``).
        rtol: changes of magnitude at most ``rtol * max |G|`` count as zero.

    Returns:
        A :class:`DeviationEffects`.
    """
    roads, actions = _validate_episodes(roads, actions, problem)
    schemes = _validate_schemes(schemes)
    if not np.isfinite(rtol) or rtol < 0:
        raise ConfigError(f"rtol must be finite and >= 0, got {rtol!r}")
    episodes, n, horizon = actions.shape
    m = problem.m
    for name, dev in (("own", own), ("others", others)):
        if dev is not None:
            _validate_deviations(name, dev, (episodes, n), horizon, problem.actions)
    cap, wts = problem.roads.arrays()
    tables = problem.roads.tables(n)  # the problem's own table (exponential or calibrated)
    wanted = tuple(dict.fromkeys(("global",) + tuple(schemes)))  # G is the global scheme's reward

    final, prev = roads[..., horizon], roads[..., horizon - 1]
    k = occupancy(final, m)  # (episodes, m)
    recorded = {s: agent_rewards(s, final, prev, cap, wts, k=k, tables=tables) for s in wanted}
    onehot = np.eye(m, dtype=np.int64)

    dev_prev, dev_final = replay(roads, actions, own, problem.next_road)
    k_own = k[:, None, :] + onehot[dev_final] - onehot[final]  # (episodes, n, m)
    after = _rewards_in_worlds(wanted, dev_final.ravel(), dev_prev.ravel(), k_own.reshape(-1, m), tables)
    own_delta = {s: after[s].reshape(episodes, n) - recorded[s] for s in wanted}

    others_delta: dict[str, NDArray[np.float64]] = {}
    g_scale = max(float(np.abs(recorded["global"]).max()), float(np.abs(after["global"]).max()))
    if others is not None:
        _, oth_final = replay(roads, actions, others, problem.next_road)
        # Everybody deviates, then driver i is put back on its recorded road.
        k_oth = occupancy(oth_final, m)[:, None, :] - onehot[oth_final] + onehot[final]
        world = _rewards_in_worlds(wanted, final.ravel(), prev.ravel(), k_oth.reshape(-1, m), tables)
        others_delta = {s: world[s].reshape(episodes, n) - recorded[s] for s in schemes}
        g_scale = max(g_scale, float(np.abs(world["global"]).max()))
    return DeviationEffects(
        delta_g=own_delta["global"],
        own={s: own_delta[s] for s in schemes},
        others=others_delta,
        last_step=own.step == horizon - 1,
        zero_band=rtol * g_scale,
    )


# --------------------------------------------------------------------------- the measures


def summarize(effects: DeviationEffects) -> pd.DataFrame:
    """Alignment and sensitivity per scheme, one row each (columns :data:`COLUMNS`).

    ``alignment`` is over deviations with ``delta G != 0`` (``alignment_samples``
    of them); ``alignment_last_step`` over those among them made at ``t = T - 1``.
    ``sensitivity = own_mean_abs / others_mean_abs``, NaN without "others"
    deviations. A fraction over zero samples is NaN.
    """
    band = effects.zero_band

    def sign(x: NDArray[np.float64]) -> NDArray[np.int64]:
        return np.where(x > band, 1, np.where(x < -band, -1, 0))

    sign_g = sign(effects.delta_g)
    counted = sign_g != 0
    last = counted & effects.last_step
    rows = []
    for scheme, delta in effects.own.items():
        agree = sign(delta) == sign_g
        own_abs = float(np.abs(delta).mean())
        if scheme in effects.others:
            others_abs = float(np.abs(effects.others[scheme]).mean())
            sensitivity = own_abs / others_abs if others_abs > 0 else (np.inf if own_abs > 0 else np.nan)
        else:
            others_abs = sensitivity = np.nan
        rows.append(
            {
                "scheme": scheme,
                "alignment": _fraction(agree, counted),
                "alignment_samples": int(counted.sum()),
                "alignment_last_step": _fraction(agree, last),
                "alignment_last_step_samples": int(last.sum()),
                "sensitivity": sensitivity,
                "own_mean_abs": own_abs,
                "others_mean_abs": others_abs,
            }
        )
    return pd.DataFrame(rows, columns=list(COLUMNS))


def alignment_by_step(effects: DeviationEffects, step: NDArray[np.int64]) -> pd.DataFrame:
    """Alignment per scheme and deviation step: alignment *through time* (seed Fig. 1).

    A deviation at step ``t < T - 1`` changes the final road through the replayed
    later steps, so it tests whether a reward stays aligned over time; one at
    ``t = T - 1`` tests alignment within a step.

    Args:
        effects: from :func:`deviation_effects`.
        step: the own deviations' steps (``Deviations.step``), shape ``(episodes, n)``.

    Returns:
        Rows ``scheme, step, alignment, samples`` (deviations with ``delta G != 0``).
    """
    step = np.asarray(step)
    if step.shape != effects.delta_g.shape:
        raise ConfigError(f"step must have shape {effects.delta_g.shape}, got {step.shape}")
    band = effects.zero_band

    def sign(x: NDArray[np.float64]) -> NDArray[np.int64]:
        return np.where(x > band, 1, np.where(x < -band, -1, 0))

    sign_g = sign(effects.delta_g)
    rows = []
    for scheme, delta in effects.own.items():
        agree = sign(delta) == sign_g
        for t in np.unique(step):
            mask = (sign_g != 0) & (step == t)
            rows.append({"scheme": scheme, "step": int(t), "alignment": _fraction(agree, mask), "samples": int(mask.sum())})
    return pd.DataFrame(rows, columns=["scheme", "step", "alignment", "samples"])


def measure(
    problem: RoadProblem,
    sample: EpisodeSample | tuple[NDArray[np.int64], NDArray[np.int64]],
    rng: np.random.Generator,
    *,
    schemes: Sequence[str] = DEFAULT_SCHEMES,
    repeats: int = 1,
    rtol: float = 1e-9,
) -> pd.DataFrame:
    """Alignment and sensitivity of each scheme on a batch of episodes, with random deviations.

    Args:
        problem: the road problem; its ``next_road`` replays deviations (for
            episodes recorded in SUMO, the abstract counterpart of the highway).
        sample: an :class:`EpisodeSample`, or ``(roads, actions)`` of shapes
            ``(episodes, n, T + 1)`` and ``(episodes, n, T)``.
        rng: source of the deviations (own, then others).
        schemes: schemes to measure.
        repeats: independent deviation draws per (episode, driver), ``>= 1``.
        rtol: as :func:`deviation_effects`.

    Returns:
        A tidy frame, one row per scheme, columns :data:`COLUMNS`.
    """
    if isinstance(repeats, bool) or not isinstance(repeats, (int, np.integer)) or repeats < 1:
        raise ConfigError(f"repeats must be an integer >= 1, got {repeats!r}")
    roads, actions = (sample.roads, sample.actions) if isinstance(sample, EpisodeSample) else sample
    roads, actions = _validate_episodes(roads, actions, problem)
    if repeats > 1:
        roads, actions = np.concatenate([roads] * repeats), np.concatenate([actions] * repeats)
    own = draw_deviations(actions, problem.actions, rng)
    others = draw_deviations(actions, problem.actions, rng)
    return summarize(deviation_effects(roads, actions, problem, own, others, schemes=schemes, rtol=rtol))


# --------------------------------------------------------------------------- episodes to measure

#: Spawn key of the default play stream of :func:`sample_learned_episodes`; no trial uses it.
PLAY_STREAM = 0x504C4159


def random_policy_episodes(problem: RoadProblem, episodes: int, rng: np.random.Generator) -> EpisodeSample:
    """Episodes of drivers who start on uniform roads and act uniformly at random.

    Returns:
        An :class:`EpisodeSample` with ``trial`` all 0.
    """
    _check_positive_int("episodes", episodes)
    n, horizon, m = problem.drivers, problem.horizon, problem.m
    roads = np.empty((episodes, n, horizon + 1), dtype=np.int64)
    roads[..., 0] = start_roads(rng.random((episodes, n)), m)
    actions = rng.integers(0, problem.actions, size=(episodes, n, horizon)).astype(np.int64)
    for t in range(horizon):
        roads[..., t + 1] = problem.next_road[roads[..., t], actions[..., t]]
    g = problem.roads.utility(occupancy(roads[..., horizon], m))
    return EpisodeSample(
        roads=roads, actions=actions, trial=np.zeros(episodes, dtype=np.int64), global_reward=g,
        optimum=_episode_optima(problem, roads),
    )


def sample_learned_episodes(
    problem: RoadProblem,
    algorithm: str,
    *,
    episodes: int,
    samples: int,
    seeds: int = 1,
    seed: int = 0,
    config: LearningConfig = LearningConfig(),
    rng: np.random.Generator | None = None,
    engine: Engine = "numba",
) -> EpisodeSample:
    """Train an algorithm on the abstract model, then sample episodes of its final policies.

    Every played episode starts from a fresh copy of its trial's final Q-table,
    so the samples are independent draws of that (epsilon-greedy) policy and the
    training result is left untouched.

    Args:
        problem: the road problem.
        algorithm: ``q``, ``local``, ``quicr``, ``dl`` or ``per_driver``; it trains on its own scheme.
        episodes: training episodes per trial, ``>= 1``.
        samples: episodes to play in all, ``>= 1``, spread evenly over the trials
            (the first ``samples % seeds`` trials play one more).
        seeds: independent trainings: trials ``0 .. seeds - 1`` of run seed ``seed``.
        seed: run seed of the training (:func:`quicr_traffic.learners.train`).
        config: epsilon and alpha, for training and for playing.
        rng: source of the played episodes' draws (start roads and action choices);
            by default a generator of its own stream of ``seed`` (:data:`PLAY_STREAM`).
        engine: training engine, ``"numba"`` or ``"numpy"``.

    Returns:
        An :class:`EpisodeSample` of ``samples`` episodes, trial-major.
    """
    _check_positive_int("samples", samples)
    _check_positive_int("seeds", seeds)
    scheme = scheme_for(algorithm)
    result = train(problem, algorithm, episodes, seed=seed, trials=seeds, config=config, engine=engine)
    if rng is None:
        rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(PLAY_STREAM,)))
    n, horizon, m = problem.drivers, problem.horizon, problem.m
    tables = problem.roads.tables(n)
    code = SCHEME_CODES[scheme]
    per_trial = samples // seeds + (np.arange(seeds) < samples % seeds)
    trial = np.repeat(np.arange(seeds, dtype=np.int64), per_trial)
    roads = np.empty((samples, n, horizon + 1), dtype=np.int64)
    actions = np.empty((samples, n, horizon), dtype=np.int64)
    occ = np.empty((samples, m), dtype=np.int64)
    for e, tr in enumerate(trial):
        episode = play_episode(result.q[tr].copy(), rng.random((n, horizon + 1)), problem, config, code, tables)
        roads[e], actions[e], occ[e] = episode.roads, episode.actions, episode.occupancy
    return EpisodeSample(
        roads=roads, actions=actions, trial=trial, global_reward=problem.roads.utility(occ),
        optimum=_episode_optima(problem, roads),
    )


def learned_alignment(
    problem: RoadProblem,
    algorithms: Sequence[str],
    rng: np.random.Generator,
    *,
    episodes: int,
    samples: int,
    seeds: int = 1,
    seed: int = 0,
    schemes: Sequence[str] = DEFAULT_SCHEMES,
    config: LearningConfig = LearningConfig(),
) -> pd.DataFrame:
    """Alignment and sensitivity of every scheme on the policies each algorithm learned.

    Each algorithm gets its own child generator of ``rng`` (``rng.spawn``), used for
    its played episodes and its deviations, so its rows do not depend on which
    other algorithms are listed.

    Args:
        problem, episodes, samples, seeds, seed, config: as :func:`sample_learned_episodes`.
        algorithms: the algorithms whose policies are sampled.
        rng: parent of the per-algorithm generators.
        schemes: as :func:`measure`.

    Returns:
        A tidy frame: ``algorithm`` (the policy's trainer), ``performance``
        (mean ``G / G*`` of its sampled episodes), then the columns :data:`COLUMNS`.
    """
    frames = []
    for algorithm, child in zip(algorithms, rng.spawn(len(algorithms))):
        sample = sample_learned_episodes(
            problem, algorithm, episodes=episodes, samples=samples, seeds=seeds, seed=seed, config=config, rng=child
        )
        frame = measure(problem, sample, child, schemes=schemes)
        frame.insert(0, "performance", float(sample.performance.mean()))
        frame.insert(0, "algorithm", algorithm)
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


# --------------------------------------------------------------------------- the seed's Figure 1

#: Leaves of the two-step tree of seed Fig. 1, in the order of their road index.
FIGURE1_LEAVES: tuple[str, ...] = ("left, left", "left, right", "right, left", "right, right")


def figure1_example(leaf_reward: Sequence[float] = (10.0, 8.0, 5.0, 0.0)) -> pd.DataFrame:
    """The two-step example of seed Fig. 1, on the reward layer: ``d`` keeps ``G``'s ranking, ``dl`` does not.

    One agent starts at the root and takes one of two actions (left, right) at
    each of two steps; only the final step pays. The seed's figure gives no
    numbers, so the system rewards of the four leaves are a parameter; the
    default is one instance with the properties the caption states. Each leaf
    is a road holding the one agent (capacity 1, weight ``r e``, so
    ``f(1) = r``). As in the seed, action 0 is "right": ``dl``'s counterfactual
    at the last step is the leaf that going right would have reached from the
    same intermediate node; ``d`` (QUICR) removes the agent to the absorbing state.

    Args:
        leaf_reward: system reward ``G`` of the leaves ``FIGURE1_LEAVES``, each ``>= 0``.

    Returns:
        One row per leaf: ``path``, ``G``, ``d`` and ``dl`` (sums over both steps,
        the first step paying 0), and the Q-value of the first action under each
        reward (the best sum reachable after it), so a greedy learner's path is
        visible: ``first_step_value_G``, ``first_step_value_d``, ``first_step_value_dl``.
    """
    r = np.asarray(leaf_reward, dtype=np.float64)
    if r.shape != (4,) or not np.all(np.isfinite(r)) or np.any(r < 0):
        raise ConfigError(f"leaf_reward must be 4 finite values >= 0, got {list(leaf_reward)!r}")
    capacity, weight = np.ones(4), r * np.e
    leaf = np.arange(4)
    # Going right from the intermediate node of leaf j reaches leaf 1 (from left) or 3 (from right).
    counterfactual = np.where(leaf < 2, 1, 3)
    rewards = {
        scheme: np.array([agent_rewards(scheme, [j], [c], capacity, weight)[0] for j, c in zip(leaf, counterfactual)])
        for scheme in ("global", "quicr", "dl")
    }
    frame = pd.DataFrame({"path": FIGURE1_LEAVES, "G": rewards["global"], "d": rewards["quicr"], "dl": rewards["dl"]})
    first = leaf // 2  # 0: went left first, 1: right
    for column in ("G", "d", "dl"):
        best_after = frame.groupby(first)[column].transform("max")
        frame[f"first_step_value_{column}"] = best_after
    return frame


# --------------------------------------------------------------------------- checks


def _episode_optima(problem: RoadProblem, roads: NDArray[np.int64]) -> NDArray[np.float64]:
    optimum = EpisodeOptimum(problem)
    if optimum.constant is not None:
        return np.full(roads.shape[0], optimum.constant)
    return np.array([optimum(start) for start in roads[:, :, 0]])


def _validate_episodes(roads, actions, problem: RoadProblem) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    if not isinstance(problem, RoadProblem):
        raise ConfigError(f"problem must be a RoadProblem, got {type(problem).__name__}")
    roads, actions = np.asarray(roads), np.asarray(actions)
    n, horizon = problem.drivers, problem.horizon
    if roads.ndim != 3 or roads.shape[1:] != (n, horizon + 1) or roads.shape[0] < 1:
        raise ConfigError(f"roads must have shape (episodes >= 1, {n}, {horizon + 1}), got {roads.shape}")
    if actions.shape != roads.shape[:2] + (horizon,):
        raise ConfigError(f"actions must have shape {roads.shape[:2] + (horizon,)}, got {actions.shape}")
    for name, arr, high in (("roads", roads, problem.m), ("actions", actions, problem.actions)):
        if not np.issubdtype(arr.dtype, np.integer):
            raise ConfigError(f"{name} must hold integers, got dtype {arr.dtype}")
        if arr.min() < 0 or arr.max() >= high:
            raise ConfigError(f"{name} must lie in [0, {high}), got values in [{arr.min()}, {arr.max()}]")
    return roads.astype(np.int64, copy=False), actions.astype(np.int64, copy=False)


def _validate_deviations(name: str, dev: Deviations, shape: tuple[int, int], horizon: int, n_actions: int) -> None:
    step, action = np.asarray(dev.step), np.asarray(dev.action)
    if step.shape != shape or action.shape != shape:
        raise ConfigError(f"{name} deviations must have shape {shape}, got {step.shape} and {action.shape}")
    if step.min() < 0 or step.max() >= horizon:
        raise ConfigError(f"{name} deviation steps must lie in [0, {horizon})")
    if action.min() < 0 or action.max() >= n_actions:
        raise ConfigError(f"{name} deviation actions must lie in [0, {n_actions})")


def _validate_schemes(schemes: Sequence[str]) -> tuple[str, ...]:
    schemes = tuple(schemes)
    if not schemes:
        raise ConfigError("schemes must name at least one scheme")
    bad = [s for s in schemes if s not in SCHEMES]
    if bad:
        raise ConfigError(f"schemes must be among {', '.join(SCHEMES)}; got {bad[0]!r}")
    return tuple(dict.fromkeys(schemes))


def _fraction(hit: NDArray[np.bool_], mask: NDArray[np.bool_]) -> float:
    total = int(mask.sum())
    return float(hit[mask].sum()) / total if total else np.nan


def _check_positive_int(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ConfigError(f"{name} must be an integer >= 1, got {value!r}")
