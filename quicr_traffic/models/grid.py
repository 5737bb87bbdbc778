"""The seed's multiagent grid world (Sec. 4) as a model: its ``[grid]`` table and its training step.

``[drivers].count`` is the agent count. The trials of a task are trained one after
another, so that only one (possibly 3.2 GB) Q-table is alive at a time.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from quicr_traffic.errors import ConfigError, ScenarioError
from quicr_traffic.gridworld import DISTRIBUTIONS, TOKEN_PAYS, GridProblem, scaled_size
from quicr_traffic.learners.config import GRID_ALGORITHMS, is_discount
from quicr_traffic.models import WRITTEN_WHEN_SET, Trained


#: The largest grid side: 1,024 x 1,024 squares, 16 times the seed's largest; beyond it a grid's
#: token table alone outgrows a machine's memory before any estimate can refuse it.
MAX_SIDE = 1024


@dataclass(frozen=True)
class GridSection:
    """``[grid]``: only for ``model = "gridworld"`` (seed Sec. 4); ``[drivers].count`` is the agent count."""

    distribution: str = "edge"
    """Token values: ``edge`` (seed Fig. 2) or ``random`` (Fig. 5); see :mod:`quicr_traffic.gridworld`."""
    side: int = 20
    """Grid side N at ``reference_agents`` agents, squares, >= 2."""
    horizon: int = 20
    """Steps per episode at ``reference_agents`` agents, >= 1."""
    reference_agents: int = 40
    """Agent count at which ``side`` and ``horizon`` hold, >= 1."""
    scale: bool = True
    """Scale side and horizon with the agent count, holding agents per square and distance per step."""
    observe_time: bool = True
    """The state is (step, square); false: the square alone."""
    attractor_sigma: float = 1.5
    """Width of the ``random`` distribution's Gaussian attractors, squares, > 0."""
    token_seed: int = 0
    """Seed of the ``random`` layout, >= 0 (one instance per scenario)."""
    token_pay: str = field(default="once", metadata=WRITTEN_WHEN_SET)
    """How a token's first observation pays: ``once``, however many agents observe it at that step, or
    ``per_agent``, once per agent on it (seed eq. 11 read literally); see :mod:`quicr_traffic.gridworld`."""
    discount: float = field(default=1.0, metadata=WRITTEN_WHEN_SET)
    """The learners' discount gamma, in (0, 1]: rule ``q``'s target is ``r + gamma max_a Q(s', a)`` (the seed's
    footnote 2 allows one). 1, the default, is undiscounted; below 1 only with ``[learning] rule = "q"``."""

    def __post_init__(self) -> None:
        def fail(key: str, expected: str) -> None:
            raise ScenarioError(f"[grid].{key}: expected {expected}, got {getattr(self, key)!r}")

        if self.distribution not in DISTRIBUTIONS:
            fail("distribution", f"one of {', '.join(DISTRIBUTIONS)}")
        if not 2 <= self.side <= MAX_SIDE:
            fail("side", f"an integer in [2, {MAX_SIDE}] (the seed's largest grid is 63 x 63)")
        for key in ("horizon", "reference_agents"):
            if not 1 <= getattr(self, key) <= MAX_SIDE * MAX_SIDE:
                fail(key, f"an integer in [1, {MAX_SIDE * MAX_SIDE}]")
        if not math.isfinite(self.attractor_sigma) or self.attractor_sigma <= 0:
            fail("attractor_sigma", "a number > 0")
        if self.token_seed < 0:
            fail("token_seed", "an integer >= 0")
        if self.token_pay not in TOKEN_PAYS:
            fail("token_pay", f"one of {', '.join(TOKEN_PAYS)}")
        if not is_discount(self.discount):
            fail("discount", "a number in (0, 1]")


class GridModel:
    """The token grid world: agents step on squares and collect the tokens there."""

    name = "gridworld"
    section = "grid"
    options = GridSection
    reads = ()
    algorithms = GRID_ALGORITHMS
    agent_noun = "agents"
    exclusive = False
    saves_q = False

    def check(self, s: Any) -> None:
        """The grid of every agent count, scaled, stays within ``MAX_SIDE`` (it reads no file)."""
        g = s.options
        if g.discount < 1 and s.learning.rule != "q":
            raise ScenarioError(f"[grid].discount: {g.discount!r} < 1 needs [learning].rule = \"q\" (the other rules "
                                f"are undiscounted); got rule {s.learning.rule!r}")
        for n in s.drivers.count:
            side = scaled_size(n, g.reference_agents, g.side, g.horizon)[0] if g.scale else g.side
            if side > MAX_SIDE:
                raise ScenarioError(f"[drivers].count: {n} agents scale the grid to {side} x {side} squares; expected "
                                    f"at most {MAX_SIDE} x {MAX_SIDE} (fewer agents, or [grid] scale = false)")

    def input_paths(self, s: Any) -> tuple[Path, ...]:
        return ()

    def problem(self, s: Any, agents: int) -> GridProblem:
        g = s.options
        side, horizon = scaled_size(agents, g.reference_agents, g.side, g.horizon) if g.scale else (g.side, g.horizon)
        return GridProblem.build(g.distribution, side, agents, horizon, token_seed=g.token_seed, sigma=g.attractor_sigma,
                                 token_pay=g.token_pay)

    def extra_columns(self, s: Any, agents: int) -> tuple[str, ...]:
        return ()

    def task_bytes(self, s: Any, agents: int, seeds: int) -> int:
        """One Q-table ``(n, T or 1, squares, 4)`` at a time, whatever the block of seeds."""
        grid = self.problem(s, agents)
        layers = grid.horizon if s.options.observe_time else 1
        return agents * layers * grid.squares * 4 * 8

    def train(self, s: Any, task: Any, progress: Callable[[int], None] | None) -> Trained:
        import numpy as np

        from quicr_traffic.learners import train_grid
        from quicr_traffic.tables import episode_table, with_evaluation

        problem = self.problem(s, task.drivers)
        ln = s.learning
        tables = {}
        # One trial at a time: a time-indexed Q-table of 400 agents on 63 x 63 is 3.2 GB.
        for run, seed in zip(task.runs, task.seeds):
            result = train_grid(
                problem, task.algorithm, ln.episodes, seed=ln.seed, trials=[seed], config=s.learning_config(),
                engine=ln.engine, observe_time=s.options.observe_time, discount=s.options.discount, progress=progress,
                eval_every=ln.eval_every or None, eval_episodes=ln.eval_episodes,
            )
            table = episode_table(
                model=self.name, algorithm=task.algorithm, drivers=task.drivers, seed=seed,
                global_reward=result.global_reward[0], optimum=result.optimum[0],
                occupancy=np.empty((ln.episodes, 0), dtype=np.int64),
            )
            if result.evaluation is not None:
                table = with_evaluation(table, result.evaluation, 0)
            tables[run] = table
            del result  # free this Q-table before the next trial allocates its own
        return Trained(tables=tables)

    def simulator_version(self) -> str:
        return "not used"

    def dynamics(self, s: Any, agents: int, *, backend: str = "auto") -> Any:
        raise ConfigError("the grid world has no road dynamics (policies are the road models'; its "
                          "PettingZoo env is quicr_traffic.env_core.GridEnvCore)")

    def environment(self, s: Any, agents: int, *, backend: str = "auto") -> tuple[type, dict[str, Any]]:
        """Agents on the token grid (:class:`quicr_traffic.env_core.GridEnvCore`)."""
        from quicr_traffic.env_core import GridEnvCore

        if backend != "auto":
            raise ConfigError(f"backend: the grid world runs no simulator; got {backend!r}")
        return GridEnvCore, {"problem": self.problem(s, agents)}

    def episode_cost(self, s: Any, agents: int) -> tuple[float, float | None]:
        return agents * self.problem(s, agents).horizon, None

    def notices(self, s: Any) -> tuple[str, ...]:
        return ()


MODEL = GridModel()
