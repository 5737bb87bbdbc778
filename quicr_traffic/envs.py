"""PettingZoo environments of the traffic problem, on the package's own reward layer.

``parallel_env(scenario, reward=...)`` returns a PettingZoo ``ParallelEnv`` in
which every driver is an agent (``driver_0 …``). It is the interoperable way to
plug another learner (your own tabular code, RLlib, TorchRL) into the problem;
the compiled engine (:func:`quicr_traffic.learners.train`) stays the fast path
for the package's own TD learners.

Semantics are the engine's, step for step:

* ``reset(seed=…)`` draws every driver's start road uniformly
  (:func:`quicr_traffic.road.start_roads`); ``options={"start_roads": …}``
  places them instead;
* each step, every live driver picks an action: stay / road −1 / road +1 in the
  multi-step problem (a shift off either end stays), any road in the
  single-step problem; the model moves it (the abstract model moves every
  driver where it asked);
* rewards are 0 before the last of the ``T`` steps, and at the last step come
  from :func:`quicr_traffic.rewards.driver_rewards`, the very function the
  engines run; then every agent terminates;
* the observation is ``(t, own road)`` (a ``MultiDiscrete([T + 1, m])``), or,
  with ``observation="occupancy"``, a ``Dict`` that adds the whole occupancy
  vector;
* ``infos[agent]`` carries ``G`` (system utility of the current occupancy),
  ``G_star`` (the episode's exact optimum), ``occupancy``, ``t``, and on SUMO
  the requested and completed lane changes of the step.

**The grid world** (``parallel_env("grid_edge_40")``, any ``model = "gridworld"``
scenario): agents ``agent_0 …`` start on the centre square and move right / up /
left / down (``Discrete(4)``, :mod:`quicr_traffic.gridworld`); the observation is
``(t, own square)`` (a ``MultiDiscrete([T + 1, N * N])``); the reward comes at every
step from :func:`quicr_traffic.rewards.token_rewards`, the grid engine's own; ``G``
in ``infos`` is the value collected so far and ``G_star`` the normaliser
(:meth:`~quicr_traffic.gridworld.GridProblem.upper_bound`).

An AEC version comes from PettingZoo's own converter (:func:`aec_env`), not a
second implementation. Needs the ``[envs]`` extra: ``pip install
"quicr-traffic[envs]"``.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

from quicr_traffic.dynamics import RoadDynamics, SumoDynamics
from quicr_traffic.env_core import OBSERVATIONS, RENDER_MODES, GridEnvCore, RoadEnvCore, pettingzoo  # noqa: F401 (API)
from quicr_traffic.errors import ConfigError
from quicr_traffic.gridworld import GridProblem
from quicr_traffic.rewards import RewardFunction
from quicr_traffic.road import RoadProblem

if TYPE_CHECKING:
    from pettingzoo import AECEnv, ParallelEnv

#: How a SUMO env drives SUMO (:func:`parallel_env`).
BACKENDS: Final[tuple[str, ...]] = ("auto", "libsumo", "traci")
#: The CLI's algorithm names that differ from the env's scheme names.
ALGORITHM_SCHEMES: Final[dict[str, str]] = {"q": "global"}


@functools.lru_cache(maxsize=None)
def _env_class(core: type) -> type:
    """``core`` (a class of :mod:`quicr_traffic.env_core`) mixed with PettingZoo's ``ParallelEnv``."""
    _, parallel_env_base = pettingzoo()
    name = core.__name__.replace("EnvCore", "ParallelEnv")
    return type(name, (core, parallel_env_base), {"__doc__": core.__doc__})


def parallel_env(
    scenario: str | Path | Any = "traffic_50",
    *,
    reward: str | RewardFunction = "quicr",
    drivers: int | None = None,
    observation: str = "position",
    render_mode: str | None = None,
    backend: str = "auto",
) -> ParallelEnv:
    """A PettingZoo ``ParallelEnv`` of a scenario's problem: traffic, or the grid world.

    Args:
        scenario: a built-in name (``traffic_50``, ``single_step``, ``sumo_highway``,
            ``grid_edge_40`` …), a scenario file, or a :class:`quicr_traffic.scenario.Scenario`.
        reward: a scheme name (``quicr``, ``global``, ``local``, ``dl``, ``per_driver``; the
            CLI's ``q`` is ``global``) or a
            reward function with the contract of :data:`quicr_traffic.rewards.RewardFunction`;
            the grid world takes ``global``, ``local``, ``quicr`` or ``dl``.
        drivers: driver (or agent) count; must be one of the scenario's counts (default: its first).
        observation: ``"position"`` (``(t, own road)``; the grid world: ``(t, own square)``) or
            ``"occupancy"`` (adds the drivers per road, or agents per square).
        render_mode: ``None``, ``"ansi"``, ``"rgb_array"`` (on SUMO the ``--snapshots`` picture)
            or ``"human"`` (sumo-gui for a SUMO env, else a matplotlib window); see ``render``.
        backend: SUMO scenarios: ``"libsumo"`` (in this process, fastest; one simulation per
            process), ``"traci"`` (a ``sumo`` child process per env, so several envs live side
            by side), or ``"auto"``: libsumo unless a libsumo simulation is already open in this
            process when the env starts SUMO (its first ``reset``), then TraCI, with a warning.

    Returns:
        The environment. SUMO scenarios drive a real SUMO simulation (one per process).

    Raises:
        ConfigError: a bad argument; DependencyError: pettingzoo/gymnasium missing.
    """
    from quicr_traffic.scenario import Scenario, load_scenario

    s = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if drivers is None:
        drivers = s.drivers.count[0]
    elif drivers not in s.drivers.count:
        counts = ", ".join(str(c) for c in s.drivers.count)
        raise ConfigError(f"drivers: {drivers!r} is not one of the scenario's driver counts ({counts})")
    if getattr(s.options, "rewards", "model") == "measured":
        named = f"{str(scenario)!r}" if isinstance(scenario, (str, Path)) else "scenario"
        raise ConfigError('scenario: [sumo] rewards = "measured" runs in quicr-traffic run only (SUMO re-simulates '
                          "each episode after it ends); the env's rewards come from the reward layer. Open it on "
                          f"the model: parallel_env(with_overrides(load_scenario({named}), rewards=\"model\")), "
                          "both from quicr_traffic.scenario")
    if isinstance(reward, str):
        # The CLI's algorithm name for the global reward is q.
        reward = ALGORITHM_SCHEMES.get(reward, reward)
    if backend not in BACKENDS:
        raise ConfigError(f"backend must be one of {', '.join(BACKENDS)}; got {backend!r}")
    # The model names its env's logic (a class of quicr_traffic.env_core) and the arguments it needs.
    core, arguments = s.plugin.environment(s, drivers, backend=backend)
    return _env_class(core)(reward=reward, observation=observation, render_mode=render_mode, **arguments)


def aec_env(*args: Any, **kwargs: Any) -> AECEnv:
    """The AEC (turn-by-turn) version, through PettingZoo's own ``parallel_to_aec``."""
    pettingzoo()
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(*args, **kwargs))


def env_from_problem(problem: RoadProblem | GridProblem, reward: str | RewardFunction = "quicr", **kwargs: Any):
    """A ``ParallelEnv`` of a :class:`~quicr_traffic.road.RoadProblem` or a
    :class:`~quicr_traffic.gridworld.GridProblem` you built yourself."""
    core = GridEnvCore if isinstance(problem, GridProblem) else RoadEnvCore
    return _env_class(core)(problem, reward, **kwargs)


__all__ = ["parallel_env", "aec_env", "env_from_problem", "RoadDynamics", "SumoDynamics"]
