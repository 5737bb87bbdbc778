"""A study's work: its runs split into tasks, their memory estimated, and one task executed.

A sweep point is one value of each swept axis (``[learning] epsilon``, ``alpha``,
``[episode] horizon`` given as lists); a scenario that sweeps none has the one point
``()``, and its runs, file names and tables are those of an unswept study. How a
task trains is the model's (:mod:`quicr_traffic.models`): abstract seed blocks in one
kernel call, grid-world trials one after another, one SUMO run per task.
"""

from __future__ import annotations

import importlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

from quicr_traffic import __version__
from quicr_traffic import models
from quicr_traffic import scenario as scenario_io
from quicr_traffic.learners.trials import evaluation_size
from quicr_traffic.table_files import table_bytes
from quicr_traffic.tables import EPISODE_COLUMNS, with_point
from quicr_traffic.tasks import RunId, Task, TaskResult


def plan_tasks(
    s: scenario_io.Scenario, *, pending: set[RunId] | None = None, workers: int = 1, snapshots: tuple[int, ...] = (),
    save_q: bool = False,
) -> list[Task]:
    """Split a scenario's runs into tasks.

    Args:
        s: the resolved scenario.
        pending: runs still to do (default: all).
        workers: how many workers will share the tasks; abstract seed blocks
            are cut so that there are at least about four tasks per worker.
        snapshots: SUMO episodes to record in every run, for snapshot pictures.
        save_q: have every task return its runs' final Q-tables.

    Returns:
        Tasks, largest driver counts first (they take longest).
    """
    text = scenario_io.to_toml(s)
    plugins = models.plugin_modules(s.model)
    tasks: list[Task] = []
    combos = [(a, n, p) for n in sorted(s.drivers.count, reverse=True) for p in s.points() for a in s.learning.algorithms]
    for algorithm, drivers, point in combos:
        seeds = [
            seed for seed in range(s.learning.seeds)
            if pending is None or RunId(algorithm, drivers, seed, point) in pending
        ]
        if not seeds:
            continue
        block = _seed_block(s, len(seeds), len(combos), workers)
        for start in range(0, len(seeds), block):
            tasks.append(Task(text, algorithm, drivers, tuple(seeds[start : start + block]), snapshots=snapshots,
                              exclusive=s.plugin.exclusive, save_q=save_q, point=point,
                              plugins=plugins))
    return tasks


def planned_runs(s: scenario_io.Scenario) -> set[RunId]:
    """Every run of a scenario: algorithms x driver counts x sweep points x seeds."""
    return {
        RunId(a, n, seed, point)
        for a in s.learning.algorithms
        for n in s.drivers.count
        for point in s.points()
        for seed in range(s.learning.seeds)
    }


def _seed_block(s: scenario_io.Scenario, seeds: int, combos: int, workers: int) -> int:
    if s.plugin.exclusive:
        return 1
    wanted = max(1, math.ceil(4 * workers / combos))
    return max(1, math.ceil(seeds / wanted))


# --------------------------------------------------------------------------- memory, estimated before anything runs

#: What a worker process holds before its first task (Python, numpy, pandas, numba, pyarrow; numba
#: also loads SciPy, a dependency since the statistics use it), with the LLVM compiler's peak on a
#: cold kernel cache, bytes. Measured: a 50-driver task peaked at 318 MiB in a fresh environment.
WORKER_BASE_BYTES: Final = 300 * 2**20
#: Bytes per cell of an episode table while it exists as a DataFrame and as CSV text.
_CELL_BYTES: Final = 40


@dataclass(frozen=True)
class MemoryEstimate:
    """Memory a study needs at its peak, in bytes (an upper-bound style estimate).

    Attributes:
        per_worker: the largest task, in the process that runs it.
        main: the main process: the list of runs, and assembling ``episodes.parquet``.
        workers: processes running tasks at once.
    """

    per_worker: int
    main: int
    workers: int

    @property
    def total(self) -> int:
        """Everything at once."""
        return self.main + self.workers * self.per_worker


def estimate_memory(s: scenario_io.Scenario, *, workers: int) -> MemoryEstimate:
    """What a study of ``s`` on ``workers`` processes will need, from the scenario's sizes alone.

    A task holds what its model says (:meth:`quicr_traffic.models.Model.task_bytes`: Q-tables,
    draws, the optimum's DP, a simulation) and its episode tables; the main process holds
    one record per run and the assembled table. Every sweep point is sized (the longest
    horizon makes the largest Q-tables).
    """
    model = s.plugin
    points = [s.at(p) for p in s.points()]
    combos = len(s.learning.algorithms) * len(s.drivers.count) * len(points)
    runs = combos * s.learning.seeds
    block = _seed_block(s, s.learning.seeds, combos, workers)
    rows = rows_per_run(s)
    per_worker = columns = 0
    for point in points:
        for n in s.drivers.count:
            width = len(EPISODE_COLUMNS) + len(model.extra_columns(point, n))
            tables = block * rows * width * _CELL_BYTES
            per_worker = max(per_worker, WORKER_BASE_BYTES + model.task_bytes(point, n, block) + tables)
            columns = max(columns, width)
    main = WORKER_BASE_BYTES + runs * 1_000 + runs * rows * columns * _CELL_BYTES
    tasks = combos * math.ceil(s.learning.seeds / block)
    return MemoryEstimate(per_worker=per_worker, main=main, workers=max(1, min(workers, tasks)))


def rows_per_run(s: scenario_io.Scenario) -> int:
    """Rows of one run's episode table: its training episodes and its greedy evaluation episodes."""
    ln = s.learning
    points, greedy = evaluation_size(ln.episodes, ln.eval_every, ln.eval_episodes)
    return ln.episodes + points * greedy


def execute_task(task: Task, progress: Callable[[int], None] | None = None) -> TaskResult:
    """Compute a task (in whichever process runs it), through its scenario's model.

    Args:
        task: the task.
        progress: called with numbers of trial-episodes as they finish.
    """
    for module in task.plugins:
        importlib.import_module(module)
    study = scenario_io.loads(task.scenario_toml)
    s = study.at(task.point)  # the point's values and run seed; the records name the whole study
    started = time.perf_counter()
    trained = s.plugin.train(s, task, progress)
    provenance = {
        "package_version": __version__,
        "sumo_version": trained.simulator,
        "scenario_digest": study.run_digest(),
        "study_digest": study.study_digest(),
    }
    tables = trained.tables
    if task.point:
        tables = {run: with_point(table, task.point) for run, table in tables.items()}
    files = {run: table_bytes(table) for run, table in tables.items()}
    return TaskResult(tables=tables, files=files, provenance=provenance, seconds=time.perf_counter() - started,
                      snapshots=trained.snapshots, q=trained.q)
