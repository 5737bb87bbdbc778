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

An AEC version comes from PettingZoo's own converter (:func:`aec_env`), not a
second implementation. Needs the ``[envs]`` extra: ``pip install
"quicr-traffic[envs]"``.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np
from numpy.typing import NDArray

from quicr_traffic.dynamics import RoadDynamics, SumoDynamics, episode_streams
from quicr_traffic.errors import ConfigError, DependencyError
from quicr_traffic.optimum import EpisodeOptimum
from quicr_traffic.rewards import RewardFunction, occupancy, resolve_reward
from quicr_traffic.road import RoadProblem, start_roads

if TYPE_CHECKING:
    from pettingzoo import AECEnv, ParallelEnv

OBSERVATIONS: Final[tuple[str, ...]] = ("position", "occupancy")
RENDER_MODES: Final[tuple[str, ...]] = ("ansi", "rgb_array")
#: How a SUMO env drives SUMO (:func:`parallel_env`).
BACKENDS: Final[tuple[str, ...]] = ("auto", "libsumo", "traci")


def _pettingzoo():
    try:
        import gymnasium
        from pettingzoo import ParallelEnv
    except ImportError as exc:
        raise DependencyError(
            f"the PettingZoo environments need pettingzoo and gymnasium ({exc}); "
            'pip install "quicr-traffic[envs]"'
        ) from exc
    return gymnasium, ParallelEnv


class _EnvBase:
    """The environment's logic; :func:`parallel_env` mixes it with PettingZoo's ``ParallelEnv``."""

    metadata: dict[str, Any] = {
        "name": "quicr_traffic_v0",
        "render_modes": list(RENDER_MODES),
        "is_parallelizable": True,
    }

    def __init__(
        self,
        problem: RoadProblem,
        reward: str | RewardFunction = "quicr",
        *,
        observation: str = "position",
        render_mode: str | None = None,
        dynamics: RoadDynamics | SumoDynamics | None = None,
        tables: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    ) -> None:
        gymnasium, _ = _pettingzoo()
        if not isinstance(problem, RoadProblem):
            raise ConfigError(f"problem: expected a RoadProblem, got {type(problem).__name__}")
        if observation not in OBSERVATIONS:
            raise ConfigError(f"observation must be one of {', '.join(OBSERVATIONS)}; got {observation!r}")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ConfigError(f"render_mode must be None or one of {', '.join(RENDER_MODES)}; got {render_mode!r}")
        self.problem = problem
        self.reward_name, self._reward_fn = resolve_reward(reward)
        self.observation_kind = observation
        self.render_mode = render_mode
        self._dynamics = dynamics if dynamics is not None else RoadDynamics()
        n, m, horizon = problem.drivers, problem.m, problem.horizon
        self._tables = tables if tables is not None else problem.roads.tables(n)
        self._optimum = EpisodeOptimum(problem)
        self.possible_agents = [f"driver_{i}" for i in range(n)]
        self.agents: list[str] = []
        self._index = {agent: i for i, agent in enumerate(self.possible_agents)}
        spaces = gymnasium.spaces
        position = spaces.MultiDiscrete([horizon + 1, m])
        if observation == "position":
            self._observation_space = position
        else:
            self._observation_space = spaces.Dict({
                "position": position,
                "occupancy": spaces.Box(0, n, shape=(m,), dtype=np.int64),
            })
        self._action_space = spaces.Discrete(problem.actions)
        self._observation_spaces = {a: self._observation_space for a in self.possible_agents}
        self._action_spaces = {a: self._action_space for a in self.possible_agents}
        self._rng = np.random.Generator(np.random.SFC64())
        self._dynamics.reseed(np.random.Generator(np.random.SFC64()))
        self._roads = np.zeros(n, dtype=np.int64)
        self._prev = np.zeros(n, dtype=np.int64)
        self._t = 0
        self._g_star = float("nan")

    # -------------------------------------------------------------- spaces

    def observation_space(self, agent: str):
        """The observation space of ``agent`` (the same for every driver)."""
        return self._observation_spaces[agent]

    def action_space(self, agent: str):
        """The action space of ``agent``: ``Discrete(3)`` multi-step, ``Discrete(m)`` single-step."""
        return self._action_spaces[agent]

    # -------------------------------------------------------------- episode

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode.

        Args:
            seed: reseeds the env's generator (start roads; SUMO's seeds); ``None``
                continues the current stream.
            options: ``{"start_roads": array of shape (n,)}`` places the drivers
                instead of drawing their roads.

        Returns:
            ``(observations, infos)``, dicts keyed by agent.
        """
        if seed is not None:
            self._rng, simulator = episode_streams(int(seed))
            self._dynamics.reseed(simulator)
        n, m = self.problem.drivers, self.problem.m
        given = (options or {}).get("start_roads")
        if given is None:
            starts = start_roads(self._rng.random(n), m)
        else:
            starts = np.asarray(given)
            if starts.shape != (n,) or not np.issubdtype(starts.dtype, np.integer) or starts.min() < 0 or starts.max() >= m:
                raise ConfigError(f"options['start_roads'] must be {n} integer roads in [0, {m}), got {given!r}")
            starts = starts.astype(np.int64)
        self._roads = np.asarray(self._dynamics.start(starts), dtype=np.int64).copy()
        self._prev = self._roads.copy()
        self._t = 0
        self._g_star = float(self._optimum(self._roads))
        self.agents = list(self.possible_agents)
        return self._observations(), self._infos()

    def step(self, actions: dict[str, int]):
        """Move every live driver.

        Args:
            actions: an action for every live agent.

        Returns:
            ``(observations, rewards, terminations, truncations, infos)``, dicts keyed by agent.

        Raises:
            ConfigError: an agent is missing, unknown or gives an invalid action,
                or the episode is over (call :meth:`reset`).
        """
        if not self.agents:
            raise ConfigError("step: the episode is over; call reset() first")
        chosen = np.empty(self.problem.drivers, dtype=np.int64)
        missing = set(self.agents) - set(actions)
        if missing:
            raise ConfigError(f"step: no action for {sorted(missing, key=self._index.get)[0]} (every live driver acts)")
        for agent, action in actions.items():
            if agent not in self._index:
                raise ConfigError(f"step: unknown agent {agent!r}")
            a = int(action)
            if a != action or not 0 <= a < self.problem.actions:
                raise ConfigError(f"step: action of {agent} must be an integer in [0, {self.problem.actions}), got {action!r}")
            chosen[self._index[agent]] = a
        requested = self.problem.next_road[self._roads, chosen]
        self._prev = self._roads
        self._roads = np.asarray(self._dynamics.move(self._t, requested), dtype=np.int64).copy()
        self._t += 1
        last = self._t == self.problem.horizon
        if last:
            k = occupancy(self._roads, self.problem.m)
            values = self._reward_fn(self._roads, self._prev, k, *self._tables)
        else:
            values = np.zeros(self.problem.drivers)
        agents = self.agents
        observations, infos = self._observations(), self._infos()
        rewards = {a: float(values[self._index[a]]) for a in agents}
        terminations = {a: last for a in agents}
        truncations = {a: False for a in agents}
        if last:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    # -------------------------------------------------------------- views

    def occupancy(self) -> NDArray[np.int64]:
        """Drivers per road now, shape ``(m,)``."""
        return occupancy(self._roads, self.problem.m)

    def state(self) -> NDArray[np.int64]:
        """The global state: ``[t, k_0, …, k_{m-1}]``."""
        return np.concatenate([[self._t], self.occupancy()]).astype(np.int64)

    def global_reward(self) -> float:
        """``G`` of the current occupancy."""
        return float(self.problem.roads.utility(self.occupancy()))

    @property
    def state_space(self):
        """The space of :meth:`state`: ``[t, k_0, …, k_{m-1}]``, ``t`` in ``0..T``, counts in ``0..n``."""
        gymnasium, _ = _pettingzoo()
        n, m = self.problem.drivers, self.problem.m
        return gymnasium.spaces.MultiDiscrete([self.problem.horizon + 1] + [n + 1] * m)

    def render(self):
        """``ansi``: a text bar per road; ``rgb_array``: an occupancy picture (an RGB array)."""
        if self.render_mode is None:
            gymnasium, _ = _pettingzoo()
            gymnasium.logger.warn(
                "You are calling render method without specifying any render mode. You can specify the "
                f"render_mode at initialization, e.g. parallel_env(..., render_mode={RENDER_MODES[1]!r})"
            )
            return None
        if self.render_mode == "ansi":
            return self._render_text()
        return self._render_image()

    def close(self) -> None:
        """Release the simulator (idempotent)."""
        self._dynamics.close()

    # -------------------------------------------------------------- helpers

    def _observations(self) -> dict[str, Any]:
        t = min(self._t, self.problem.horizon)
        position = np.stack([np.full(self.problem.drivers, t), self._roads], axis=1).astype(np.int64)
        if self.observation_kind == "position":
            return {a: position[i] for a, i in self._index.items()}
        k = self.occupancy()
        return {a: {"position": position[i], "occupancy": k.copy()} for a, i in self._index.items()}

    def _infos(self) -> dict[str, dict[str, Any]]:
        common = {
            "t": self._t,
            "G": self.global_reward(),
            "G_star": self._g_star,
            "occupancy": self.occupancy(),
            "requested_shifts": self._dynamics.requested_shifts,
            "completed_shifts": self._dynamics.completed_shifts,
        }
        return {a: common for a in self.possible_agents}

    def _render_text(self) -> str:
        k = self.occupancy()
        cap, wts = self.problem.roads.arrays()
        width = max(1, int(k.max(initial=1)))
        lines = [f"t = {self._t}/{self.problem.horizon}   G = {self.global_reward():.3f}   G* = {self._g_star:.3f}"]
        labels = [f"road {j} (w={wts[j]:g}" + ("" if self.problem.roads.calibrated else f", c={cap[j]:.3g}") + ")"
                  for j in range(self.problem.m)]
        pad = max(map(len, labels))  # one column for every bar, whatever the labels' widths
        count = len(str(self.problem.drivers))
        for j, label in enumerate(labels):
            lines.append(f"{label:<{pad}} {k[j]:>{count}} {'#' * round(40 * k[j] / width)}")
        return "\n".join(lines)

    def _render_image(self) -> NDArray[np.uint8]:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        k = self.occupancy()
        cap, _ = self.problem.roads.arrays()
        fig = Figure(figsize=(6, 3), dpi=100)
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        ax.bar(np.arange(self.problem.m), k, color="#0072B2", label="drivers")
        ax.plot(np.arange(self.problem.m), cap, "k_", markersize=20, label="capacity c_j")
        ax.set_xlabel("road")
        ax.set_ylabel("drivers")
        ax.set_title(f"t = {self._t}/{self.problem.horizon}, G/G* = {self.global_reward() / self._g_star:.3f}")
        ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="small")
        fig.tight_layout()
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()


@functools.lru_cache(maxsize=1)
def _env_class():
    _, parallel_env_base = _pettingzoo()
    return type("TrafficParallelEnv", (_EnvBase, parallel_env_base), {"__doc__": _EnvBase.__doc__})


def parallel_env(
    scenario: str | Path | Any = "traffic_50",
    *,
    reward: str | RewardFunction = "quicr",
    drivers: int | None = None,
    observation: str = "position",
    render_mode: str | None = None,
    backend: str = "auto",
) -> ParallelEnv:
    """A PettingZoo ``ParallelEnv`` of a scenario's traffic problem.

    Args:
        scenario: a built-in name (``traffic_50``, ``single_step``, ``sumo_highway`` …), a
            scenario file, or a :class:`quicr_traffic.scenario.Scenario`.
        reward: a scheme name (``quicr``, ``global``, ``local``, ``dl``, ``per_driver``) or a
            reward function with the contract of :data:`quicr_traffic.rewards.RewardFunction`.
        drivers: driver count; must be one of the scenario's counts (default: its first).
        observation: ``"position"`` (``(t, own road)``) or ``"occupancy"`` (adds the
            occupancy vector).
        render_mode: ``None``, ``"ansi"`` or ``"rgb_array"``.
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
    problem = s.problem(drivers)
    if getattr(s.options, "rewards", "model") == "measured":
        raise ConfigError('scenario: [sumo] rewards = "measured" runs in quicr-traffic run (it re-simulates SUMO '
                          "after the episode); the env's rewards come from the reward layer's tables: use "
                          'rewards = "model" here')
    if backend not in BACKENDS:
        raise ConfigError(f"backend must be one of {', '.join(BACKENDS)}; got {backend!r}")
    dynamics = s.plugin.dynamics(s, drivers, backend=backend)
    return _env_class()(problem, reward, observation=observation, render_mode=render_mode, dynamics=dynamics)


def aec_env(*args: Any, **kwargs: Any) -> AECEnv:
    """The AEC (turn-by-turn) version, through PettingZoo's own ``parallel_to_aec``."""
    _pettingzoo()
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(*args, **kwargs))


def env_from_problem(problem: RoadProblem, reward: str | RewardFunction = "quicr", **kwargs: Any):
    """A ``ParallelEnv`` of a :class:`~quicr_traffic.road.RoadProblem` you built yourself."""
    return _env_class()(problem, reward, **kwargs)


__all__ = ["parallel_env", "aec_env", "env_from_problem", "RoadDynamics", "SumoDynamics"]
