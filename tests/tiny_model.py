"""A model that lives outside the package: one module and one registry line (the last line).

``model = "tiny"``: ``n`` agents each choose one of ``[tiny].roads`` equal roads once
(a single-step road problem), and the system utility is the seed's road term summed
over the roads. It reuses the package's problem, learners and tables, as a real
plug-in would, and knows nothing of the runner, the results files or the CLI.
Run it with ``quicr-traffic run --plugin tiny_model scenario.toml`` (this folder on
``PYTHONPATH``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quicr_traffic import models
from quicr_traffic.errors import ConfigError, ScenarioError
from quicr_traffic.road import RoadProblem, RoadSet


@dataclass(frozen=True)
class TinyOptions:
    """``[tiny]``."""

    roads: int = 2
    """Number of equal roads, >= 1."""
    capacity: float = 5.0
    """Capacity of each road, vehicles, > 0."""

    def __post_init__(self) -> None:
        if self.roads < 1:
            raise ScenarioError(f"[tiny].roads: expected an integer >= 1, got {self.roads!r}")
        if not math.isfinite(self.capacity) or self.capacity <= 0:
            raise ScenarioError(f"[tiny].capacity: expected a number > 0, got {self.capacity!r}")


class TinyModel:
    name = "tiny"
    section = "tiny"
    options = TinyOptions
    reads = ()
    algorithms = ("q", "local", "quicr", "dl")
    agent_noun = "agents"
    exclusive = False
    saves_q = False

    def check(self, s: Any) -> None:
        pass

    def input_paths(self, s: Any) -> tuple[Path, ...]:
        return ()

    def problem(self, s: Any, agents: int) -> RoadProblem:
        m = s.options.roads
        return RoadProblem(RoadSet((s.options.capacity,) * m, (1.0,) * m), agents, "single-step", 1)

    def extra_columns(self, s: Any, agents: int) -> tuple[str, ...]:
        return tuple(f"k_{j}" for j in range(s.options.roads))

    def task_bytes(self, s: Any, agents: int, seeds: int) -> int:
        return seeds * agents * s.options.roads * 8

    def train(self, s: Any, task: Any, progress) -> models.Trained:
        from quicr_traffic.learners import train
        from quicr_traffic.tables import episode_table

        ln = s.learning
        result = train(self.problem(s, task.drivers), task.algorithm, ln.episodes, seed=ln.seed,
                       trials=list(task.seeds), config=s.learning_config(), engine=ln.engine, progress=progress)
        return models.Trained(tables={
            run: episode_table(model=self.name, algorithm=task.algorithm, drivers=task.drivers, seed=seed,
                               global_reward=result.global_reward[row], optimum=result.optimum[row],
                               occupancy=result.occupancy[row])
            for row, (run, seed) in enumerate(zip(task.runs, task.seeds))
        })

    def simulator_version(self) -> str:
        return "not used"

    def dynamics(self, s: Any, agents: int, *, backend: str = "auto") -> Any:
        raise ConfigError("the tiny model has no dynamics")

    def environment(self, s: Any, agents: int, *, backend: str = "auto") -> tuple[type, dict[str, Any]]:
        from quicr_traffic.dynamics import RoadDynamics
        from quicr_traffic.env_core import RoadEnvCore

        return RoadEnvCore, {"problem": self.problem(s, agents), "dynamics": RoadDynamics()}

    def episode_cost(self, s: Any, agents: int) -> tuple[float, float | None]:
        return agents, None

    def notices(self, s: Any) -> tuple[str, ...]:
        return ()


models.register(TinyModel())
