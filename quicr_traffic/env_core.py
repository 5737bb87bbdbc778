"""The logic of the PettingZoo environments, one class per kind of model (:mod:`quicr_traffic.envs`).

A model's :meth:`~quicr_traffic.models.Model.environment` names one of these
classes and its arguments; :func:`quicr_traffic.envs.parallel_env` mixes it with
PettingZoo's ``ParallelEnv``. They sit below the models so that a model can name
its env without importing the surface.

* :class:`RoadEnvCore`: the road models (abstract and SUMO), drivers on roads,
  rewarded at the last step by the reward layer;
* :class:`GridEnvCore`: the seed's token grid world, agents on squares, rewarded
  at every step by :func:`quicr_traffic.rewards.token_rewards`.
"""

from __future__ import annotations

from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from quicr_traffic.dynamics import RoadDynamics, SumoDynamics, episode_streams
from quicr_traffic.errors import ConfigError, DependencyError
from quicr_traffic.gridworld import ACTIONS, RIGHT, GridProblem, step_outcome
from quicr_traffic.optimum import EpisodeOptimum
from quicr_traffic.rewards import (GRID_SCHEMES, SCHEME_CODES, RewardFunction, occupancy, resolve_reward, token_rewards,
                                   token_step_value, track_sole_observers)
from quicr_traffic.road import RoadProblem, start_roads

OBSERVATIONS: Final[tuple[str, ...]] = ("position", "occupancy")
RENDER_MODES: Final[tuple[str, ...]] = ("ansi", "rgb_array", "human")
#: Frames per second of a ``human`` render's matplotlib window.
RENDER_FPS: Final = 4


def pettingzoo():
    """``(gymnasium, ParallelEnv)``, or a DependencyError naming the extra to install."""
    try:
        import gymnasium
        from pettingzoo import ParallelEnv
    except ImportError as exc:
        raise DependencyError(
            f"the PettingZoo environments need pettingzoo and gymnasium ({exc}); "
            'pip install "quicr-traffic[envs]"'
        ) from exc
    return gymnasium, ParallelEnv


class _AgentsCore:
    """What the road and grid envs share: the global state, and a step's five dicts.

    A subclass sets ``_t``, ``_started``, ``agents`` and ``_index`` and implements
    ``occupancy``, ``_observations`` and ``_infos``.
    """

    def state(self) -> NDArray[np.int64]:
        """The global state: ``[t, *occupancy()]`` (drivers per road, or agents per square).

        Raises:
            ConfigError: before the first :meth:`reset` (there is no state yet).
        """
        if not self._started:
            raise ConfigError("state: no episode has started; call reset() first")
        return np.concatenate([[self._t], self.occupancy()]).astype(np.int64)

    def _name_agents(self, noun: str, count: int) -> None:
        self.possible_agents = [f"{noun}_{i}" for i in range(count)]
        self.agents: list[str] = []
        self._index = {agent: i for i, agent in enumerate(self.possible_agents)}

    @staticmethod
    def _observations_space(observation: str, agents: int, horizon: int, places: int):
        """``(t, own place)``, with the agents per place beside it for ``"occupancy"``."""
        gymnasium, _ = pettingzoo()
        spaces = gymnasium.spaces
        position = spaces.MultiDiscrete([horizon + 1, places])
        if observation == "position":
            return position
        return spaces.Dict({"position": position,
                            "occupancy": spaces.Box(0, agents, shape=(places,), dtype=np.int64)})

    def _step_result(self, values: NDArray[np.float64], last: bool):
        """``(observations, rewards, terminations, truncations, infos)`` of a step; the last one ends the episode."""
        agents = self.agents
        observations, infos = self._observations(), self._infos()
        rewards = {a: float(values[self._index[a]]) for a in agents}
        terminations = {a: last for a in agents}
        truncations = {a: False for a in agents}
        if last:
            self.agents = []
        return observations, rewards, terminations, truncations, infos


class RoadEnvCore(_AgentsCore):
    """The road models' env logic (abstract and SUMO); :func:`quicr_traffic.envs.parallel_env` mixes it
    with PettingZoo's ``ParallelEnv``."""

    metadata: dict[str, Any] = {
        "name": "quicr_traffic_v0",
        "render_modes": list(RENDER_MODES),
        "render_fps": RENDER_FPS,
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
        gymnasium, _ = pettingzoo()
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
        # "human" on SUMO opens sumo-gui (SUMO draws the episode); on the abstract model a matplotlib window.
        self._simulator_shows = self._dynamics.watch(render_mode) if render_mode is not None else False
        self.window = None
        n, m, horizon = problem.drivers, problem.m, problem.horizon
        neighbours = problem.roads.neighbours
        if tables is None and neighbours is not None:
            # A neighbour-aware road set has no per-lane tables: a scheme's rewards are the model's
            # own differences (the same function SUMO's training loop uses).
            if self.reward_name not in SCHEME_CODES:
                raise ConfigError(f'utility = "neighbours": reward {self.reward_name!r} reads per-lane tables, which '
                                  "this road set has none of; use a scheme name")
            from quicr_traffic.neighbours import NeighbourRewardFunction

            self._reward_fn = NeighbourRewardFunction(neighbours, SCHEME_CODES[self.reward_name],
                                                      problem.roads.arrays()[1])
            self._tables = (None, None)
        else:
            self._tables = tables if tables is not None else problem.roads.tables(n)
        self._optimum = EpisodeOptimum(problem)
        self._name_agents("driver", n)
        self._observation_space = self._observations_space(observation, n, horizon, m)
        spaces = gymnasium.spaces
        self._action_space = spaces.Discrete(problem.actions)
        self._observation_spaces = {a: self._observation_space for a in self.possible_agents}
        self._action_spaces = {a: self._action_space for a in self.possible_agents}
        self._rng = np.random.Generator(np.random.SFC64())
        self._dynamics.reseed(np.random.Generator(np.random.SFC64()))
        self._roads = np.zeros(n, dtype=np.int64)
        self._prev = np.zeros(n, dtype=np.int64)
        self._t = 0
        self._started = False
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
        _check_seed(seed)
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
        self._started = True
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
            raise ConfigError(_over_or_not_started(self._started))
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
        return self._step_result(values, last)

    # -------------------------------------------------------------- views

    def occupancy(self) -> NDArray[np.int64]:
        """Drivers per road now, shape ``(m,)``."""
        return occupancy(self._roads, self.problem.m)

    def global_reward(self) -> float:
        """``G`` of the current occupancy."""
        return float(self.problem.roads.utility(self.occupancy()))

    @property
    def state_space(self):
        """The space of :meth:`state`: ``[t, k_0, …, k_{m-1}]``, ``t`` in ``0..T``, counts in ``0..n``."""
        gymnasium, _ = pettingzoo()
        n, m = self.problem.drivers, self.problem.m
        return gymnasium.spaces.MultiDiscrete([self.problem.horizon + 1] + [n + 1] * m)

    def render(self):
        """Draw the current state in the env's ``render_mode``.

        * ``ansi``: a text bar per road (returned);
        * ``rgb_array`` (returned, shape ``(height, width, 3)``): on SUMO the picture
          ``--snapshots`` draws of the episode so far (:meth:`snapshot`), the same PNG's
          pixels; on the abstract model the occupancy picture;
        * ``human``: on SUMO, sumo-gui shows the episode as it runs (it opened at the first
          ``reset``; it needs a display: ``xvfb-run -a`` gives a virtual one); on the abstract
          model the occupancy picture in a matplotlib window (:attr:`window`). Returns None.
        """
        if self.render_mode is None:
            _warn_no_render_mode()
            return None
        if self.render_mode == "ansi":
            return self._render_text()
        if self.render_mode == "human":
            if not self._simulator_shows:
                self.window = _show(self.window, self._draw, (6, 3))
            return None
        frame = self.snapshot()
        if frame is not None:
            refused = int(frame["refused"].sum())
            return snapshot_pixels(frame, f"t = {self._t}/{self.problem.horizon}: agents at each decision, "
                                          f"coloured by driver ({refused} changes refused)")
        return self._render_image()

    def snapshot(self):
        """On a SUMO env rendering ``rgb_array``, this episode so far as ``--snapshots`` records it
        (:data:`quicr_traffic.sumo.snapshots.SNAPSHOT_COLUMNS`); else None."""
        return self._dynamics.snapshot()

    @property
    def simulator(self) -> str | None:
        """What runs the episodes: None (the abstract model), ``"libsumo"``, ``"traci"`` or
        ``"sumo-gui"`` (once SUMO has started, at the first ``reset``)."""
        return self._dynamics.simulator

    def close(self) -> None:
        """Release the simulator and close the window (idempotent)."""
        self._dynamics.close()
        self.window = _close_window(self.window)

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

    def _draw(self, fig) -> None:
        """The occupancy picture: drivers per road as bars, each road's capacity as a tick."""
        k = self.occupancy()
        cap, _ = self.problem.roads.arrays()
        ax = fig.add_subplot()
        ax.bar(np.arange(self.problem.m), k, color="#0072B2", label="drivers")
        ax.plot(np.arange(self.problem.m), cap, "k_", markersize=20, label="capacity c_j")
        ax.set_xlabel("road")
        ax.set_ylabel("drivers")
        ax.set_title(f"t = {self._t}/{self.problem.horizon}, G/G* = {self.global_reward() / self._g_star:.3f}")
        ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="small")

    def _render_image(self) -> NDArray[np.uint8]:
        return _figure_pixels(self._draw, (6, 3))


class GridEnvCore(_AgentsCore):
    """The token grid world's env logic (seed Sec. 4; :mod:`quicr_traffic.gridworld`).

    Every agent starts on the centre square; each step it moves right / up / left /
    down (a move off the grid stays), and every agent is rewarded at every step by
    :func:`quicr_traffic.rewards.token_rewards`, the function the grid engine runs
    (``dl``'s counterfactual is the square "move right" would have reached). After
    ``T`` steps every agent terminates. The episode has no random start, so ``reset``'s
    seed changes nothing, and two envs given the same actions play the same bits.
    """

    metadata: dict[str, Any] = {
        "name": "quicr_gridworld_v0",
        "render_modes": list(RENDER_MODES),
        "render_fps": RENDER_FPS,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        problem: GridProblem,
        reward: str = "quicr",
        *,
        observation: str = "position",
        render_mode: str | None = None,
    ) -> None:
        gymnasium, _ = pettingzoo()
        if not isinstance(problem, GridProblem):
            raise ConfigError(f"problem: expected a GridProblem, got {type(problem).__name__}")
        if not isinstance(reward, str) or reward not in GRID_SCHEMES:
            raise ConfigError(f"reward: the grid world's schemes are {', '.join(GRID_SCHEMES)}; got {reward!r}")
        if observation not in OBSERVATIONS:
            raise ConfigError(f"observation must be one of {', '.join(OBSERVATIONS)}; got {observation!r}")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ConfigError(f"render_mode must be None or one of {', '.join(RENDER_MODES)}; got {render_mode!r}")
        self.problem = problem
        self.reward_name = reward
        self._code = SCHEME_CODES[reward]
        self.observation_kind = observation
        self.render_mode = render_mode
        n, squares, horizon = problem.agents, problem.squares, problem.horizon
        self._name_agents("agent", n)
        self._observation_space = self._observations_space(observation, n, horizon, squares)
        spaces = gymnasium.spaces
        self._action_space = spaces.Discrete(ACTIONS)
        self._bound = float(problem.upper_bound())
        self._squares = np.full(n, problem.start, dtype=np.int64)
        self._remaining = problem.token_values.copy()
        self._sole = np.full(squares, -1, dtype=np.int64)  # quicr_episode's per-token state
        self._t = 0
        self._started = False
        self._value = 0.0
        self.window = None

    def observation_space(self, agent: str):
        """The observation space of ``agent`` (the same for every agent)."""
        return self._observation_space

    def action_space(self, agent: str):
        """``Discrete(4)``: right, up, left, down."""
        return self._action_space

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode: every agent on the centre square, every token unobserved.

        Args:
            seed: accepted for the API; the grid world draws nothing.
            options: none are read.

        Returns:
            ``(observations, infos)``, dicts keyed by agent.
        """
        _check_seed(seed)
        self._squares = np.full(self.problem.agents, self.problem.start, dtype=np.int64)
        self._remaining = self.problem.token_values.copy()
        self._sole = np.full(self.problem.squares, -1, dtype=np.int64)
        self._t = 0
        self._started = True
        self._value = 0.0
        self.agents = list(self.possible_agents)
        return self._observations(), self._infos()

    def step(self, actions: dict[str, int]):
        """Move every agent and pay this step's token rewards.

        Returns:
            ``(observations, rewards, terminations, truncations, infos)``, dicts keyed by agent.

        Raises:
            ConfigError: an agent is missing, unknown or gives an invalid action, or the
                episode is over (call :meth:`reset`).
        """
        if not self.agents:
            raise ConfigError(_over_or_not_started(self._started))
        missing = set(self.agents) - set(actions)
        if missing:
            raise ConfigError(f"step: no action for {sorted(missing, key=self._index.get)[0]} (every live agent acts)")
        chosen = np.empty(self.problem.agents, dtype=np.int64)
        for agent, action in actions.items():
            if agent not in self._index:
                raise ConfigError(f"step: unknown agent {agent!r}")
            a = int(action)
            if a != action or not 0 <= a < ACTIONS:
                raise ConfigError(f"step: action of {agent} must be an integer in [0, {ACTIONS}), got {action!r}")
            chosen[self._index[agent]] = a
        table = self.problem.next_square
        new = table[self._squares, chosen]
        count, occupied = step_outcome(new, self.problem.squares)
        values = token_rewards(self._code, new, table[self._squares, RIGHT], count, occupied, self._remaining,
                               self.problem.per_agent, self._sole, self.problem.token_values)
        self._value += token_step_value(occupied, self._remaining, count, self.problem.per_agent)
        track_sole_observers(self._sole, new, count, occupied, self._remaining)
        self._remaining[occupied] = 0.0
        self._squares = new
        self._t += 1
        last = self._t == self.problem.horizon
        return self._step_result(values, last)

    def occupancy(self) -> NDArray[np.int64]:
        """Agents per square now, shape ``(N * N,)``."""
        return np.bincount(self._squares, minlength=self.problem.squares)

    def snapshot(self) -> None:
        """None: ``--snapshots`` tables exist for SUMO envs only (as on the abstract model)."""
        return None

    @property
    def simulator(self) -> None:
        """None: the grid world runs in this process, without a simulator."""
        return None

    @property
    def state_space(self):
        """The space of :meth:`state`."""
        gymnasium, _ = pettingzoo()
        return gymnasium.spaces.MultiDiscrete([self.problem.horizon + 1] + [self.problem.agents + 1] * self.problem.squares)

    def global_reward(self) -> float:
        """``G`` so far: the value of the tokens observed in this episode."""
        return self._value

    def render(self):
        """``ansi``: the grid as text; ``rgb_array``: the unobserved tokens and the agents (an RGB
        array); ``human``: that picture in a matplotlib window (:attr:`window`), returns None."""
        if self.render_mode is None:
            _warn_no_render_mode()
            return None
        if self.render_mode == "ansi":
            return self._render_text()
        if self.render_mode == "human":
            self.window = _show(self.window, self._draw, (4, 4))
            return None
        return self._render_image()

    def close(self) -> None:
        """Close the window, if any (idempotent)."""
        self.window = _close_window(self.window)

    def _observations(self) -> dict[str, Any]:
        position = np.stack([np.full(self.problem.agents, self._t), self._squares], axis=1).astype(np.int64)
        if self.observation_kind == "position":
            return {a: position[i] for a, i in self._index.items()}
        k = self.occupancy()
        return {a: {"position": position[i], "occupancy": k.copy()} for a, i in self._index.items()}

    def _infos(self) -> dict[str, dict[str, Any]]:
        common = {"t": self._t, "G": self._value, "G_star": self._bound, "occupancy": self.occupancy()}
        return {a: common for a in self.possible_agents}

    def _render_text(self) -> str:
        """One character per square, top row first: an agent count (``+`` above 9), else the
        unobserved token's value in tenths (``.`` once observed or worth nothing)."""
        side = self.problem.side
        k = self.occupancy().reshape(side, side)
        left = self._remaining.reshape(side, side)
        lines = [f"t = {self._t}/{self.problem.horizon}   G = {self._value:.3f}   bound = {self._bound:.3f}"]
        for y in range(side - 1, -1, -1):
            row = []
            for x in range(side):
                if k[y, x]:
                    row.append(str(k[y, x]) if k[y, x] <= 9 else "+")
                else:
                    row.append("." if left[y, x] <= 0 else "abcdefghij"[min(9, int(left[y, x] * 10))])
            lines.append("".join(row))
        return "\n".join(lines)

    def _draw(self, fig) -> None:
        side = self.problem.side
        ax = fig.add_subplot()
        ax.imshow(self._remaining.reshape(side, side), origin="lower", cmap="Greens", vmin=0.0, vmax=1.0)
        k = self.occupancy()
        squares = np.flatnonzero(k)
        y, x = np.divmod(squares, side)
        ax.scatter(x, y, s=12 + 8 * k[squares], color="#D55E00", edgecolors="k", linewidths=0.3)
        ax.set_title(f"t = {self._t}/{self.problem.horizon}, G/bound = {self._value / self._bound:.3f}", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])

    def _render_image(self) -> NDArray[np.uint8]:
        return _figure_pixels(self._draw, (4, 4))


def _check_seed(seed: object) -> None:
    """``reset(seed=…)`` takes None or an integer >= 0 (NumPy's seeding rule), named in one line."""
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
        raise ConfigError(f"reset: seed must be None or an integer >= 0, got {seed!r}")


def _over_or_not_started(started: bool) -> str:
    return ("step: the episode is over; call reset() first" if started
            else "step: no episode has started; call reset() first")


def _warn_no_render_mode() -> None:
    gymnasium, _ = pettingzoo()
    gymnasium.logger.warn(
        "You are calling render method without specifying any render mode. You can specify the "
        f"render_mode at initialization, e.g. parallel_env(..., render_mode={RENDER_MODES[1]!r})"
    )


def _warn_no_window() -> None:
    import matplotlib

    gymnasium, _ = pettingzoo()
    gymnasium.logger.warn(
        f"render_mode='human': matplotlib's backend {matplotlib.get_backend()!r} opens no window (no display?), "
        "so nothing is shown; the figure is kept as env.window. Use render_mode='rgb_array' for frames, or run "
        "with a display")


def _figure_pixels(draw, size: tuple[float, float]) -> NDArray[np.uint8]:
    """An RGB array, shape ``(height, width, 3)``, of a figure ``draw(fig)`` fills (Agg, no window)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=100)
    canvas = FigureCanvasAgg(fig)
    draw(fig)
    fig.tight_layout()
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()


def _show(window, draw, size: tuple[float, float]):
    """Redraw ``draw(fig)`` in a matplotlib window (one per env, reused); returns the figure.

    Under a non-interactive backend (Agg: no display) the figure is drawn but not shown, and a
    new window says so with a warning.
    """
    import matplotlib.pyplot as plt

    if window is None or not plt.fignum_exists(window.number):
        window = plt.figure(figsize=size)
        if not window.canvas.required_interactive_framework:
            _warn_no_window()  # once per window, i.e. per env
    window.clear()
    draw(window)
    window.tight_layout()
    window.canvas.draw()
    if window.canvas.required_interactive_framework:  # a real window, not Agg's canvas
        plt.show(block=False)
        plt.pause(1 / RENDER_FPS)
    return window


def _close_window(window) -> None:
    if window is not None:
        import matplotlib.pyplot as plt

        plt.close(window)
    return None


def snapshot_pixels(frame, title: str) -> NDArray[np.uint8]:
    """The pixels, shape ``(height, width, 3)``, of the PNG ``--snapshots`` writes of a snapshot
    table: :func:`quicr_traffic.plots.snapshot_figure`, saved as :func:`quicr_traffic.plots.save` saves."""
    import io

    from matplotlib.image import imread

    from quicr_traffic import plots

    fig = plots.snapshot_figure(frame, title=title)  # on an Agg canvas of its own, off-screen, in no registry
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=plots.SAVE_DPI, bbox_inches="tight")
    buffer.seek(0)
    return np.round(imread(buffer)[:, :, :3] * 255).astype(np.uint8)
