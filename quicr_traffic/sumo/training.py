"""Learning on the SUMO highway: the same learners and reward layer, SUMO as the road model.

A run trains one algorithm for one seed. Each episode:

1. the start lanes are drawn exactly as in the abstract model (same stream:
   trial ``seed`` of the run seed), and the vehicles are inserted there
   (``SumoHighway.reset`` reuses the running simulation through ``load``);
2. at each of the ``T`` decision steps the learners pick stay / lane -1 /
   lane +1 (or any lane in the single-step problem) with the abstract model's
   rule and draws; the requested lanes go to SUMO, which may refuse or delay a
   change. **The state is the lane SUMO actually reports.**
3. the occupancy SUMO reports after the last step goes into
   ``rewards.driver_rewards`` — the very function the abstract engines use —
   and the updates of the scenario's learning rule follow
   (:func:`quicr_traffic.learners.play_episode`, which calls ``apply_rule``).

With ``[learning] eval_every = N``, before training and after every ``N``
episodes, ``eval_episodes`` greedy episodes run: real SUMO episodes, played
with epsilon = 0 and no updates, on draws and SUMO seeds of streams of their
own, so the training episodes are the same bits with or without them. They
become ``phase = "eval"`` rows, with their SUMO measures, as on the abstract model.

If SUMO completed every requested change, a run would reproduce the abstract
run of the same seed exactly; the gap between the two is what real traffic
dynamics cost. Requested and completed shifts are counted per episode, and so
are agents that left the route (``missing``; a warning says so once per run).

On a ring network (:mod:`quicr_traffic.sumo.ring`) each episode also records
SUMO's own utility of the final interval (``measured_utility``), the model's
``G`` of the final counts (``model_utility``) and the DP optimum placed on the
ring and measured (``measured_optimum``, :mod:`quicr_traffic.sumo.measure`).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np
import pandas as pd

from quicr_traffic.tables import RING_COLUMNS, SUMO_COLUMNS, episode_table, with_evaluation
from quicr_traffic.learners import (
    DRAW_CHUNK,
    EVAL_STREAM,
    Episode,
    Evaluation,
    LearningConfig,
    evaluation_generators,
    evaluation_points,
    play_episode,
    scheme_for,
    trial_keys,
)
from quicr_traffic.optimum import EpisodeOptimum, optimal_allocation
from quicr_traffic.rewards import SCHEME_CODES, counterfactual_rewards, measured_terms, objective_weights
from quicr_traffic.streams import episode_draws
from quicr_traffic.sumo.highway import StepResult, SumoHighway
from quicr_traffic.sumo.measure import SEARCH_SEEDS, best_measured_allocation, measure_seeds, measured_optimum
from quicr_traffic.sumo.network import is_ring
from quicr_traffic.sumo.ring import SumoRing
from quicr_traffic.sumo.snapshots import SnapshotRecorder

#: Spawn-key component that separates SUMO's seeds from the learners' draws.
_SUMO_STREAM = 0x5E5E


def sumo_seeds(run_seed: int, seed: int, episodes: int) -> np.ndarray:
    """SUMO ``--seed`` for the start and for each episode's reload, derived from the run seed.

    Returns:
        ``episodes + 1`` ints in ``[0, 2**31)``; index 0 starts SUMO.
    """
    sequence = np.random.SeedSequence(entropy=int(run_seed), spawn_key=(int(seed), _SUMO_STREAM))
    return (sequence.generate_state(episodes + 1, dtype=np.uint32) >> 1).astype(np.int64)


def eval_sumo_seeds(run_seed: int, seed: int, episodes: int) -> np.ndarray:
    """SUMO ``--seed`` of each greedy evaluation episode, apart from the training episodes' (:func:`sumo_seeds`)."""
    sequence = np.random.SeedSequence(entropy=int(run_seed), spawn_key=(int(seed), _SUMO_STREAM, EVAL_STREAM))
    return (sequence.generate_state(episodes, dtype=np.uint32) >> 1).astype(np.int64)


#: The integer ones among the per-episode measures (``SUMO_COLUMNS``).
_COUNTS = ("requested_shifts", "completed_shifts", "collisions", "teleports", "arrived", "missing")


def open_backend(s, *, roads: int, drivers: int, seed: int, use_traci: bool = False) -> SumoHighway:
    """The scenario's SUMO backend: a :class:`SumoRing` on a ring network, else a :class:`SumoHighway`."""
    config = s.sumo.config(drivers)
    backend = SumoRing if is_ring(config.network) else SumoHighway
    return backend(config, roads=roads, drivers=drivers, seed=seed, use_traci=use_traci)


def run_sumo(
    s, algorithm: str, drivers: int, seed: int, *, progress: Callable[[int], None] | None = None,
    use_traci: bool = False, on_episode: Callable[[int, Episode], None] | None = None,
    snapshots: SnapshotRecorder | None = None, q: np.ndarray | None = None,
) -> tuple[pd.DataFrame, str]:
    """Train one algorithm for one seed on SUMO.

    Args:
        s: a resolved :class:`quicr_traffic.scenario.Scenario` with ``model = "sumo"``.
        algorithm: ``q``, ``local``, ``quicr``, ``dl`` or ``per_driver``.
        drivers: number of agent vehicles.
        seed: trial index (the study's seed column).
        progress: called with 1 after each episode.
        use_traci: drive SUMO over TraCI instead of libsumo (for comparisons).
        on_episode: called with ``(episode index, Episode)`` after each episode, e.g. to
            collect the lanes SUMO produced for an analysis.
        snapshots: records lanes, positions and refused changes at every decision of
            the episodes it wants (one position getter per agent and decision there).
        q: the Q-table to learn into, shape ``(drivers, T, S, A)``, float64, zeros at the
            start; updated in place, so a caller can keep or inspect it (default: a fresh one).

    Returns:
        The run's episode table (with the SUMO measure columns) and SUMO's version string.
    """
    problem = s.problem(drivers)
    config = s.learning_config()
    episodes = s.learning.episodes
    _, weight = problem.roads.arrays()
    sm = s.sumo
    code = SCHEME_CODES[scheme_for(algorithm)]
    # The weights SUMO's measured objective reads: the lanes' weights, or none (throughput).
    objective_weight = objective_weights(weight, sm.objective)
    neighbours = problem.roads.neighbours
    if neighbours is None:
        tables = problem.roads.tables(drivers)
        model_reward = code
    else:  # the lanes' terms read their neighbours: no per-lane tables, the model's own differences
        from quicr_traffic.neighbours import NeighbourRewardFunction

        tables = (None, None)
        model_reward = NeighbourRewardFunction(neighbours, code, weight)
    optimum = EpisodeOptimum(problem)
    (stream_key,) = trial_keys(s.learning.seed, [seed])
    seeds = sumo_seeds(s.learning.seed, seed, episodes)

    n, horizon, m = drivers, problem.horizon, problem.m
    shape = (n, horizon, problem.states, problem.actions)
    if q is None:
        q = np.zeros(shape)
    elif q.shape != shape:
        raise ValueError(f"q must have shape {shape}, got {q.shape}")
    occupancy = np.empty((episodes, m), dtype=np.int64)
    opt = np.empty(episodes)
    measures = {key: np.zeros(episodes) for key in SUMO_COLUMNS}
    warned = False
    points = evaluation_points(episodes, s.learning.eval_every or None)
    per_point = s.learning.eval_episodes
    greedy = _GreedyEpisodes(problem, model_reward, tables, optimum, weight, sm.objective, sm.settle, points.size * per_point,
                             evaluation_generators(s.learning.seed, [seed])[0],
                             eval_sumo_seeds(s.learning.seed, seed, points.size * per_point)) if points.size else None
    with open_backend(s, roads=m, drivers=n, seed=int(seeds[0]), use_traci=use_traci) as highway:
        version = highway.sumo_version
        ring = isinstance(highway, SumoRing)
        if ring:
            # The ring also measures SUMO's own utility: per episode, and once for the
            # DP optimum's allocation (the measured normaliser).
            for key in RING_COLUMNS:
                measures[key] = np.zeros(episodes)
            best = optimum.allocation
            if best is None:  # a horizon too short to reach every lane: optimum of the drawn starts
                best = optimal_allocation(n, *problem.roads.arrays(), speed=optimum.speed)
            if sm.normaliser == "best-measured":
                measures["measured_optimum"][:] = best_measured_allocation(
                    highway, best.occupancy, horizon=horizon, weight=objective_weight,
                    seeds=measure_seeds(s.learning.seed, SEARCH_SEEDS), settle=sm.settle).value
            else:
                measures["measured_optimum"][:] = measured_optimum(
                    highway, best.occupancy, horizon=horizon, weight=objective_weight,
                    seeds=measure_seeds(s.learning.seed), settle=sm.settle)
        reward = (MeasuredRewards(highway, code, weight, sm.objective, joint=sm.counterfactuals == "joint")
                  if sm.rewards == "measured" else model_reward)
        if greedy is not None:
            greedy.play(highway, q, per_point)  # the untrained policy (point 0)
        for first in range(0, episodes, DRAW_CHUNK):
            # The same draws (the trial's counter-based stream) as the abstract engines consume.
            draws = episode_draws(stream_key, first, min(DRAW_CHUNK, episodes - first), n, horizon + 1)
            for offset in range(min(DRAW_CHUNK, episodes - first)):
                e = first + offset
                shifts = [0, 0]

                def start(lanes, e=e):
                    return highway.reset(lanes, episode_seed=int(seeds[e + 1]))

                record = snapshots is not None and snapshots.wants(e)

                def move(t, requested, shifts=shifts, e=e, record=record):
                    if record:
                        lanes, where = highway.lanes, highway.positions()
                    step = _decide(highway, requested, last=t == horizon - 1, settle=sm.settle,
                                   save_state=sm.rewards == "measured")
                    shifts[0] += step.requested
                    shifts[1] += step.completed
                    if record:
                        snapshots.add(e, t, lanes, where, requested, step.lanes)
                        if t == horizon - 1:
                            snapshots.add(e, horizon, step.lanes, highway.positions(), step.lanes, step.lanes)
                    return step.lanes

                played = play_episode(q, draws[offset], problem, config, reward, tables, start=start, move=move)
                occupancy[e] = played.occupancy
                opt[e] = optimum(played.roads[:, 0])
                traffic = highway.episode_measures()
                measures["requested_shifts"][e], measures["completed_shifts"][e] = shifts
                for key in ("mean_speed", "time_loss", "collisions", "teleports", "arrived", "missing"):
                    measures[key][e] = traffic[key]
                measures["throughput"][e] = throughput(highway.last_speeds)
                if ring:
                    measures["measured_utility"][e] = measured_terms(highway.last_flow, weight, sm.objective).sum()
                    measures["model_utility"][e] = problem.roads.utility(played.occupancy)
                if traffic["missing"] and not warned:
                    warned = True
                    warnings.warn(
                        f"SUMO run {algorithm} n={drivers} seed {seed}: {traffic['missing']} of {drivers} agents "
                        f"left the route in episode {e} (arrived at its end, collided or teleporting); their "
                        "lanes are stale from then on (see the missing column of episodes.csv)",
                        RuntimeWarning, stacklevel=2,
                    )
                if on_episode is not None:
                    on_episode(e, played)
                if greedy is not None and e + 1 in points:
                    greedy.play(highway, q, per_point)
                if progress is not None:
                    progress(1)
    for key in _COUNTS:
        measures[key] = measures[key].astype(np.int64)
    table = episode_table(
        model="sumo", algorithm=algorithm, drivers=drivers, seed=seed,
        global_reward=problem.roads.utility(occupancy), optimum=opt, occupancy=occupancy,
        extra=measures,
    )
    if greedy is not None:
        if ring:
            greedy.measures["measured_optimum"][:] = measures["measured_optimum"][0]
        table = with_evaluation(table, greedy.evaluation(points, per_point), 0, extra=greedy.columns(ring))
    return table, version


def _decide(highway: SumoHighway, requested: np.ndarray, *, last: bool, settle: bool,
            save_state: bool = False) -> StepResult:
    """One decision on SUMO; the last one is measured: its own interval, or with ``settle`` the
    interval after it in which every pending request is cancelled (the lanes it returns are
    the lanes of that interval)."""
    step = highway.step(requested, measure=last and not settle)
    if last and settle:
        if isinstance(highway, SumoRing):
            highway.settle(save_state=save_state)
        else:
            highway.settle()
    return step


def throughput(speeds: np.ndarray) -> float:
    """The agents' travel over a measured interval, ``3.6 * sum_i v_i`` in veh·km/h (speeds in m/s)."""
    return float(3.6 * np.sum(speeds))


class MeasuredRewards:
    """The rewards of the final decision measured by SUMO (``[sumo] rewards = "measured"``).

    Called by :func:`~quicr_traffic.learners.play_episode` as a
    :data:`~quicr_traffic.rewards.RewardFunction` after the settled interval
    (:meth:`SumoRing.settle` with its state saved). The factual terms are SUMO's measures of
    that interval; QUICR's ``G(k - e_j)`` is re-simulated once per occupied lane ``j`` with one of
    its vehicles removed, DL's ``G(k - e_j + e_p)`` once per lane pair in use with one vehicle
    moved from ``j`` to ``p``; then :func:`~quicr_traffic.rewards.counterfactual_rewards`, the reward
    layer's formula, turns them into each driver's reward.
    """

    def __init__(self, ring: SumoRing, code: int, weight: np.ndarray, objective: str, *, joint: bool = False):
        self.ring, self.code, self.weight, self.objective, self.joint = ring, code, weight, objective, joint
        #: Re-simulations run so far (for cost accounting).
        self.replays = 0

    def _measured(self, flow: np.ndarray) -> float:
        return float(measured_terms(flow, self.weight, self.objective).sum())

    def __call__(self, road, prev_road, k, utility, share) -> np.ndarray:
        ring, m = self.ring, k.shape[0]
        terms = measured_terms(ring.last_flow, self.weight, self.objective)
        factual = float(terms.sum())
        own = ring.last_speeds * (self.weight[road] if self.objective == "weighted" else 1.0)
        removed = np.full(m, np.nan)
        moved = np.full((m, m), np.nan)
        if self.code == SCHEME_CODES["quicr"]:
            lanes = np.unique(road).tolist()
            first = [int(np.flatnonzero(road == j)[0]) for j in lanes]
            if self.joint:
                # One vehicle off every occupied lane at once; lane j's own change stands for
                # removing one of its vehicles alone (the lanes' coupling is neglected).
                without = measured_terms(ring.replay(remove=first), self.weight, self.objective)
                removed[lanes] = factual - (terms[lanes] - without[lanes])
                self.replays += 1
            else:
                for j, agent in zip(lanes, first):
                    removed[j] = self._measured(ring.replay(remove=agent))
                    self.replays += 1
        elif self.code == SCHEME_CODES["dl"]:
            for j, p in sorted({(int(a), int(b)) for a, b in zip(road, prev_road) if a != b}):
                moved[j, p] = self._measured(self._move(road, prev_road, j, p))
                self.replays += 1
        return counterfactual_rewards(self.code, road, prev_road, factual, terms, own, removed, moved)

    def _move(self, road, prev_road, j: int, p: int) -> np.ndarray:
        """A replay with the first driver of lane ``j`` that came from ``p`` put back on ``p``."""
        agent = int(np.flatnonzero((road == j) & (prev_road == p))[0])
        return self.ring.replay(move=(agent, p))


class _GreedyEpisodes:
    """Greedy evaluation episodes on SUMO: epsilon = 0, no updates, their own draws and SUMO seeds."""

    def __init__(self, problem, code, tables, optimum, weight, objective: str, settle: bool, total: int,
                 stream: np.random.Generator, seeds: np.ndarray):
        self.problem, self.code, self.tables, self.optimum, self.weight = problem, code, tables, optimum, weight
        self.objective, self.settle = objective, settle
        self.stream, self.seeds, self.done = stream, seeds, 0
        self.config = LearningConfig(epsilon=0.0)
        self.occupancy = np.zeros((total, problem.m), dtype=np.int64)
        self.opt = np.zeros(total)
        self.measures = {key: np.zeros(total) for key in (*SUMO_COLUMNS, *RING_COLUMNS)}

    def play(self, highway, q: np.ndarray, count: int) -> None:
        """Play ``count`` greedy episodes of the current ``q`` (left unchanged) on ``highway``."""
        ring = isinstance(highway, SumoRing)
        horizon = self.problem.horizon
        n = self.problem.drivers
        for u in self.stream.random((count, n, horizon + 1)):
            i = self.done
            shifts = [0, 0]

            def start(lanes, i=i):
                return highway.reset(lanes, episode_seed=int(self.seeds[i]))

            def move(t, requested, shifts=shifts):
                step = _decide(highway, requested, last=t == horizon - 1, settle=self.settle)
                shifts[0] += step.requested
                shifts[1] += step.completed
                return step.lanes

            played = play_episode(q, u, self.problem, self.config, self.code, self.tables, start=start, move=move,
                                  learn=False)
            self.occupancy[i] = played.occupancy
            self.opt[i] = self.optimum(played.roads[:, 0])
            traffic = highway.episode_measures()
            self.measures["requested_shifts"][i], self.measures["completed_shifts"][i] = shifts
            for key in ("mean_speed", "time_loss", "collisions", "teleports", "arrived", "missing"):
                self.measures[key][i] = traffic[key]
            self.measures["throughput"][i] = throughput(highway.last_speeds)
            if ring:
                self.measures["measured_utility"][i] = measured_terms(highway.last_flow, self.weight,
                                                                      self.objective).sum()
                self.measures["model_utility"][i] = self.problem.roads.utility(played.occupancy)
            self.done += 1

    def evaluation(self, points: np.ndarray, per_point: int) -> Evaluation:
        shape = (1, points.size, per_point)
        return Evaluation(after=points, global_reward=self.problem.roads.utility(self.occupancy).reshape(shape),
                          optimum=self.opt.reshape(shape), occupancy=self.occupancy.reshape(*shape, -1))

    def columns(self, ring: bool) -> dict[str, np.ndarray]:
        """The SUMO measure columns of the evaluation rows, in the training table's order and types."""
        keys = (*SUMO_COLUMNS, *RING_COLUMNS) if ring else SUMO_COLUMNS
        return {key: self.measures[key].astype(np.int64) if key in _COUNTS else self.measures[key] for key in keys}
