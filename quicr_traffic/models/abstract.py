"""The abstract road model (seed Secs. 5 and 6): ``n`` drivers on ``m`` roads, run natively.

Each task trains one (algorithm, drivers) for a block of seeds in one call of
:func:`quicr_traffic.learners.train`. A trial's random stream depends only on
(run seed, trial index), so any split of the seeds over tasks gives identical
results; blocks only amortise the kernel's per-call setup.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, Final

from quicr_traffic.errors import ConfigError, ScenarioError
from quicr_traffic.learners.config import ALGORITHMS, DRAW_CHUNK
from quicr_traffic.learners.trials import evaluation_size
from quicr_traffic.models import Trained
from quicr_traffic.road import RoadProblem

#: Bounded DP blocks the exact optimum holds at once (:mod:`quicr_traffic.optimum`).
_OPTIMUM_BLOCKS: Final = 6


class RoadModel:
    """The abstract road model: every driver gets the road it asks for."""

    name = "abstract"
    section = None
    options = None
    reads = ("roads", "episode")
    algorithms = ALGORITHMS
    agent_noun = "drivers"
    exclusive = False
    saves_q = True

    def check(self, s: Any) -> None:
        """A calibrated utility's table must exist and match the lanes and driver counts."""
        if s.roads.utility == "neighbours":
            raise ScenarioError('[roads].utility: "neighbours" is measured on a SUMO ring and read by SUMO runs '
                                '(model = "sumo"); the abstract model\'s kernels read per-lane tables '
                                '(utility = "calibrated")')
        if s.roads.utility == "calibrated":
            check_calibration(s)

    def input_paths(self, s: Any) -> tuple[Path, ...]:
        """The calibration table of a calibrated road utility, if any."""
        return (s.roads.calibration_path().resolve(),) if s.roads.calibration else ()

    def problem(self, s: Any, agents: int) -> RoadProblem:
        return RoadProblem(s.roads.road_set(agents), agents, s.episode.kind, s.episode.horizon)

    def extra_columns(self, s: Any, agents: int) -> tuple[str, ...]:
        """The final drivers per road, ``k_0 .. k_{m-1}``."""
        return tuple(f"k_{j}" for j in range(len(s.roads.capacity)))

    def task_bytes(self, s: Any, agents: int, seeds: int) -> int:
        """Q-tables ``(seeds, n, T, S, A)``, a chunk of draws, the optimum's DP, and the greedy
        evaluation's occupancy, optimum and value per episode with one point's draws at once."""
        from quicr_traffic.optimum import _BLOCK_CELLS

        problem = self.problem(s, agents)
        m, steps = problem.m, problem.horizon + 1
        q = seeds * agents * problem.horizon * problem.states * problem.actions * 8
        draws = DRAW_CHUNK * agents * steps * 8
        optimum = m * (agents + 1) * 8 + _OPTIMUM_BLOCKS * _BLOCK_CELLS * 8
        ln = s.learning
        points, greedy = evaluation_size(ln.episodes, ln.eval_every, ln.eval_episodes)
        evaluation = seeds * points * greedy * (m + 2) * 8 + (greedy * agents * steps * 8 if points else 0)
        return q + draws + optimum + evaluation

    def train(self, s: Any, task: Any, progress: Callable[[int], None] | None) -> Trained:
        from quicr_traffic.learners import train
        from quicr_traffic.tables import episode_table, with_evaluation

        ln = s.learning
        result = train(
            self.problem(s, task.drivers), task.algorithm, ln.episodes, seed=ln.seed, trials=list(task.seeds),
            config=s.learning_config(), engine=ln.engine, progress=progress,
            eval_every=ln.eval_every or None, eval_episodes=ln.eval_episodes,
        )
        tables = {}
        for row, seed in enumerate(task.seeds):
            table = episode_table(
                model=self.name, algorithm=task.algorithm, drivers=task.drivers, seed=seed,
                global_reward=result.global_reward[row], optimum=result.optimum[row], occupancy=result.occupancy[row],
            )
            if result.evaluation is not None:
                table = with_evaluation(table, result.evaluation, row)
            tables[task.runs[row]] = table
        q = {run: result.q[row] for row, run in enumerate(task.runs)} if task.save_q else {}
        return Trained(tables=tables, q=q)

    def simulator_version(self) -> str:
        return "not used"

    def dynamics(self, s: Any, agents: int, *, backend: str = "auto") -> Any:
        from quicr_traffic.dynamics import RoadDynamics

        if backend != "auto":
            raise ConfigError(f"backend: the abstract model runs no simulator; got {backend!r}")
        return RoadDynamics()

    def environment(self, s: Any, agents: int, *, backend: str = "auto") -> tuple[type, dict[str, Any]]:
        """Drivers on roads, moved by the model's own dynamics (a SUMO model's: SUMO)."""
        from quicr_traffic.env_core import RoadEnvCore

        return RoadEnvCore, {"problem": self.problem(s, agents), "dynamics": self.dynamics(s, agents, backend=backend)}

    def episode_cost(self, s: Any, agents: int) -> tuple[float, float | None]:
        return agents * self.problem(s, agents).horizon, None

    def notices(self, s: Any) -> tuple[str, ...]:
        """The default road set's scaling is documented; a user's own capacities being rescaled can surprise."""
        from quicr_traffic.road import DEFAULT_CAPACITY

        r = s.roads
        notes = []
        # A calibrated utility reads measured speeds, never the capacities: their scaling changes nothing.
        rescaled = r.scale_capacity and r.capacity != DEFAULT_CAPACITY and any(n != r.reference_drivers
                                                                              for n in s.drivers.count)
        if r.utility == "exponential" and rescaled:
            notes.append(f"[roads] scale_capacity = true: capacities are multiplied by drivers / "
                         f"{r.reference_drivers} (the seed's scaling); set it to false to use them as given")
        if _without_roads(s):
            notes.append(f"{s.source} has no [roads] section: the default road set was used (capacity "
                         f"{list(r.capacity)}, weight {list(r.weight)}); the results folder's config.toml lists "
                         "every value used")
        return tuple(notes)


def _without_roads(s: Any) -> bool:
    """Whether the scenario's file left out its [roads] section (the default road set is used)."""
    if s.source is None:
        return False
    import tomllib

    from quicr_traffic.safe_io import read_regular

    try:
        return "roads" not in tomllib.loads(read_regular(s.source, follow=True, limit=2**24).decode("utf-8"))
    except (OSError, ValueError, RecursionError):
        return False


def check_calibration(s: Any, digests: dict[int, str] | None = None, timing: tuple | None = None,
                      driving: tuple | None = None) -> None:
    """The calibration table must exist and match the lanes, drivers and (SUMO: ``digests`` of the
    networks, ``timing`` of the episodes, ``driving``: imperfection and overtake_right) what it was
    measured on."""
    from quicr_traffic.calibration import load_calibration

    try:
        load_calibration(s.roads.calibration_path()).check(len(s.roads.weight), s.drivers.count, digests, timing,
                                                           driving)
    except ConfigError as exc:
        raise ScenarioError(f"[roads].calibration: {exc}") from None


MODEL = RoadModel()
