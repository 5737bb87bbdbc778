"""Saved policies: final Q-tables as ``.npz`` files, loaded back and evaluated.

A policy file holds one run's Q-table (``q``, float64, shape ``(n, T, S, A)``)
and, as plain arrays and strings, what it was learned on: algorithm, driver
count, episode kind and horizon, road capacities and weights, run seed, trial,
episodes and package version. It is a NumPy ``.npz`` archive read with
``allow_pickle=False``: loading a policy never runs code.

:func:`evaluate` plays a policy greedily (or with any epsilon) without learning,
on the abstract model or on SUMO (:mod:`quicr_traffic.dynamics`), and returns
``G / G*`` per episode.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from numpy.typing import NDArray

from quicr_traffic import __version__
from quicr_traffic.errors import ConfigError
from quicr_traffic.learners import LearningConfig, play_episode, scheme_for
from quicr_traffic.optimum import EpisodeOptimum
from quicr_traffic.rewards import SCHEME_CODES
from quicr_traffic.road import RoadProblem, RoadSet

FORMAT = "quicr-traffic policy 1"


@dataclass(frozen=True)
class Policy:
    """One driver population's learned Q-tables and what they were learned on.

    Attributes:
        q: Q-tables, float64, shape ``(n, T, S, A)``.
        algorithm: the learner (``q``, ``local``, ``quicr``, ``dl``, ``per_driver``).
        problem: the road problem it was trained on.
        meta: provenance: run seed, trial, episodes, scenario name, package version.
    """

    q: NDArray[np.float64]
    algorithm: str
    problem: RoadProblem
    meta: dict[str, Any]

    def __post_init__(self) -> None:
        p = self.problem
        expected = (p.drivers, p.horizon, p.states, p.actions)
        if self.q.shape != expected:
            raise ConfigError(f"q: shape {self.q.shape} does not fit the problem, expected {expected}")
        scheme_for(self.algorithm)


def save_policy(path: str | Path, policy: Policy) -> Path:
    """Write ``policy`` as a compressed ``.npz`` (``path`` gains the suffix if it lacks it)."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as handle:
        write_policy(handle, policy)
    return path


def write_policy(handle: BinaryIO, policy: Policy) -> None:
    """Write ``policy`` into an open binary file (for callers that write atomically)."""
    p = policy.problem
    header = {
        "format": FORMAT, "algorithm": policy.algorithm, "drivers": p.drivers, "kind": p.kind, "horizon": p.horizon,
        "meta": policy.meta, "version": __version__,
    }
    capacity, weight = p.roads.arrays()
    np.savez_compressed(handle, q=policy.q, capacity=capacity, weight=weight, header=np.array(json.dumps(header)))


def load_policy(path: str | Path) -> Policy:
    """Read a policy written by :func:`save_policy` (never unpickles).

    Raises:
        ConfigError: missing, not a policy file, or inconsistent.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            header = json.loads(str(data["header"]))
            q, capacity, weight = data["q"], data["capacity"], data["weight"]
    except FileNotFoundError:
        raise ConfigError(f"{path}: policy file not found") from None
    except (KeyError, ValueError, OSError, zipfile.BadZipFile, json.JSONDecodeError) as exc:
        # numpy's own message for a file that is not an .npz suggests allow_pickle, which a policy
        # never needs (and this tool never uses): name the file's problem instead.
        reason = "not an .npz archive" if "allow_pickle" in str(exc) else str(exc)
        raise ConfigError(f"{path}: not a quicr-traffic policy file ({reason})") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ConfigError(f"{path}: not a quicr-traffic policy file (format {header.get('format')!r})")
    problem = RoadProblem(RoadSet(tuple(capacity), tuple(weight)), int(header["drivers"]), header["kind"],
                          int(header["horizon"]))
    return Policy(q=np.asarray(q, dtype=np.float64), algorithm=header["algorithm"], problem=problem,
                  meta=dict(header.get("meta", {})))


def evaluate(
    policy: Policy,
    episodes: int,
    *,
    seed: int = 0,
    epsilon: float = 0.0,
    scenario=None,
) -> NDArray[np.float64]:
    """Play ``policy`` for ``episodes`` episodes without learning; ``G / G*`` of each.

    Args:
        policy: a loaded or freshly built :class:`Policy`.
        episodes: ``>= 1``.
        seed: seed of the start roads and action draws (and of SUMO's seeds).
        epsilon: exploration while playing; 0 is the greedy policy.
        scenario: a :class:`~quicr_traffic.scenario.Scenario` (or a built-in name or file) whose model's dynamics play it
            (its road set and driver count must be the policy's): a SUMO scenario plays it on
            real SUMO vehicles, an abstract one as ``None`` does, on the abstract model.

    Returns:
        Performance per episode, shape ``(episodes,)``.
    """
    from quicr_traffic.dynamics import RoadDynamics, episode_streams

    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ConfigError(f"episodes must be an integer >= 1, got {episodes!r}")
    problem = policy.problem
    n, horizon = problem.drivers, problem.horizon
    if scenario is None:
        dynamics = RoadDynamics()
    else:
        if not hasattr(scenario, "problem"):  # a built-in name or a file, as parallel_env and run take
            from quicr_traffic.scenario import load_scenario

            scenario = load_scenario(scenario)
        if not scenario.plugin.saves_q:
            raise ConfigError(f"scenario: a policy plays the road models (abstract and SUMO); {scenario.name!r} is "
                              f"a {scenario.model!r} scenario")
        if scenario.problem(n) != problem:
            raise ConfigError("scenario: its road problem differs from the one the policy was learned on")
        dynamics = scenario.plugin.dynamics(scenario, n)  # libsumo, or TraCI beside an open one
    rng, simulator = episode_streams(int(seed))
    dynamics.reseed(simulator)
    config = LearningConfig(epsilon=epsilon)
    code = SCHEME_CODES[scheme_for(policy.algorithm)]
    tables = problem.roads.tables(n)
    optimum = EpisodeOptimum(problem)
    g, g_star = np.empty(episodes), np.empty(episodes)
    try:
        for e in range(episodes):
            played = play_episode(policy.q, rng.random((n, horizon + 1)), problem, config, code, tables,
                                  start=dynamics.start, move=dynamics.move, learn=False)
            g[e] = problem.roads.utility(played.occupancy)
            g_star[e] = optimum(played.roads[:, 0])
    finally:
        dynamics.close()
    return g / g_star
