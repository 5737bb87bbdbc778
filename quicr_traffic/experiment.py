"""Runs and tasks: what one unit of a study computes, as a tidy table.

A **run** is one (scenario, model, algorithm, drivers, sweep point, seed); it is
the unit of a result file and of resuming. A sweep point is one value of each
swept axis (``[learning] epsilon``, ``alpha``, ``[episode] horizon`` given as
lists); a scenario that sweeps none has the one point ``()``, and its runs, file
names and tables are those of an unswept study. A **task** is what one worker executes:

* abstract model: one (algorithm, drivers) and a block of seeds, trained in one
  call. A trial's random stream depends only on (run seed, trial index), so any
  split of the seeds over tasks gives identical results; blocks only amortise
  the kernel's per-call setup;
* SUMO model: exactly one run per task, because libsumo holds one simulation
  per process.
* grid world: like the abstract model, but the trials of a task are trained
  one after another, so that only one (possibly 3.2 GB) Q-table is alive.

Tasks carry the resolved scenario as TOML text, so they are self-contained and
cheap to ship to another process or a Dask worker.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Final

import numpy as np
import pandas as pd

from quicr_traffic import __version__
from quicr_traffic import scenario as scenario_io
from quicr_traffic.learners import train, train_grid

#: Columns every episode table has, in order; per-road occupancy ``k_0..k_{m-1}`` follows,
#: and SUMO runs add ``SUMO_COLUMNS``.
EPISODE_COLUMNS: Final = ("model", "algorithm", "drivers", "seed", "episode", "global_reward", "optimum", "performance")
SUMO_COLUMNS: Final = (
    "requested_shifts", "completed_shifts", "mean_speed", "time_loss", "collisions", "teleports",
    "arrived", "missing",
)
#: Sweep axes, in the order their columns follow ``drivers`` in the tables of a swept study.
AXES: Final = tuple(scenario_io.SWEEP_AXES)
#: Short names of the axes in run file names (``quicr-n50-eps0.1-alpha0.5-s3``).
AXIS_TAGS: Final = {"epsilon": "eps", "alpha": "alpha", "horizon": "T"}
#: Columns SUMO runs on the ring add: SUMO's measured utility of the final interval,
#: the model's G of the final counts, and the DP optimum placed on the ring and measured.
RING_COLUMNS: Final = ("measured_utility", "model_utility", "measured_optimum")


@dataclass(frozen=True)
class RunId:
    """Identity of one run inside a scenario."""

    algorithm: str
    drivers: int
    seed: int
    point: scenario_io.Point = ()
    """The run's sweep point, ``()`` in a study that sweeps nothing."""

    @property
    def stem(self) -> str:
        """File name stem of the run's result files; the swept axes' values come before the seed."""
        axes = "".join(f"-{AXIS_TAGS[axis]}{value!r}" for axis, value in self.point)
        return f"{self.algorithm}-n{self.drivers}{axes}-s{self.seed}"


def axis_columns(frame: pd.DataFrame) -> list[str]:
    """The sweep-axis columns a result table has (none for an unswept study), in ``AXES`` order."""
    return [axis for axis in AXES if axis in frame.columns]


def point_label(point: scenario_io.Point) -> str:
    """``ε = 0.05, α = 0.5, T = 8`` for titles and messages (``""`` for no point)."""
    names = {"epsilon": "ε", "alpha": "α", "horizon": "T"}
    return ", ".join(f"{names[axis]} = {value:g}" for axis, value in point)


@dataclass(frozen=True)
class Task:
    """A unit of work for one worker: one (algorithm, drivers) and some seeds."""

    scenario_toml: str
    algorithm: str
    drivers: int
    seeds: tuple[int, ...]
    snapshots: tuple[int, ...] = ()
    """SUMO only: episodes whose every decision is recorded for a snapshot picture."""
    exclusive: bool = False
    """It needs a process of its own while it runs (libsumo: one simulation per process)."""
    save_q: bool = False
    """Return each run's final Q-tables (abstract model), to be saved as a policy file."""
    point: scenario_io.Point = ()
    """The sweep point of every run of the task."""

    @property
    def runs(self) -> tuple[RunId, ...]:
        """The runs this task produces."""
        return tuple(RunId(self.algorithm, self.drivers, s, self.point) for s in self.seeds)

    @property
    def label(self) -> str:
        """Short human-readable description, for messages."""
        seeds = f"{self.seeds[0]}" if len(self.seeds) == 1 else f"{self.seeds[0]}..{self.seeds[-1]}"
        point = f" ({point_label(self.point)})" if self.point else ""
        return f"{self.algorithm} n={self.drivers}{point} seed {seeds}"


@dataclass(frozen=True)
class TaskResult:
    """What a task returns: per-run episode tables (also as CSV text) and provenance.

    The CSV text is rendered where the task ran: formatting floats is the slow
    part of saving a run, and this way it happens in parallel in the workers.
    """

    tables: dict[RunId, pd.DataFrame]
    csv: dict[RunId, str]
    provenance: dict[str, str]
    seconds: float
    snapshots: dict[RunId, pd.DataFrame] = field(default_factory=dict)
    """SUMO only: each run's snapshot table (``quicr_traffic.sumo.snapshots``), if asked for."""
    q: dict[RunId, np.ndarray] = field(default_factory=dict)
    """Each run's final Q-tables ``(n, T, S, A)``, if the task was asked to save them."""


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
                              exclusive=s.model == "sumo", save_q=save_q, point=point))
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
    if s.model == "sumo":
        return 1
    wanted = max(1, math.ceil(4 * workers / combos))
    return max(1, math.ceil(seeds / wanted))


# --------------------------------------------------------------------------- memory, estimated before anything runs

#: What a worker process holds before its first task (Python, numpy, pandas, numba), bytes.
WORKER_BASE_BYTES: Final = 250 * 2**20
#: What one SUMO simulation adds (libsumo and a small network), bytes.
SUMO_BYTES: Final = 300 * 2**20
#: Bytes per cell of an episode table while it exists as a DataFrame and as CSV text.
_CELL_BYTES: Final = 40


@dataclass(frozen=True)
class MemoryEstimate:
    """Memory a study needs at its peak, in bytes (an upper-bound style estimate).

    Attributes:
        per_worker: the largest task, in the process that runs it.
        main: the main process: the list of runs, and assembling ``episodes.csv``.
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

    A task holds its Q-tables ``(seeds, n, T, states, actions)``, a chunk of random draws,
    the optimum's DP (``O(m n)`` plus bounded blocks) and its episode tables; the main
    process holds one record per run and the assembled table.
    """
    from quicr_traffic.learners import DRAW_CHUNK
    from quicr_traffic.optimum import _BLOCK_CELLS

    points = [s.at(p) for p in s.points()]
    combos = len(s.learning.algorithms) * len(s.drivers.count) * len(points)
    runs = combos * s.learning.seeds
    block = _seed_block(s, s.learning.seeds, combos, workers)
    if s.model == "gridworld":
        return _estimate_grid_memory(s, runs=runs, combos=combos, block=block, workers=workers)
    # The longest horizon of a sweep makes the largest Q-tables.
    s = max(points, key=lambda p: p.episode.horizon)
    m = len(s.roads.capacity)
    columns = len(EPISODE_COLUMNS) + m + (len(SUMO_COLUMNS) if s.model == "sumo" else 0)
    episodes = rows_per_run(s)
    evaluations, greedy = _evaluation_size(s)
    per_worker = 0
    for n in s.drivers.count:
        problem = s.problem(n)
        q = block * n * problem.horizon * problem.states * problem.actions * 8
        draws = DRAW_CHUNK * n * (problem.horizon + 1) * 8
        optimum = m * (n + 1) * 8 + 6 * _BLOCK_CELLS * 8
        tables = block * episodes * columns * _CELL_BYTES
        sim = SUMO_BYTES + n * 20_000 if s.model == "sumo" else 0  # ~20 kB per simulated vehicle
        # The greedy evaluation: occupancy, optimum and value of every evaluation episode, and
        # one evaluation point's draws at once.
        evaluation = block * evaluations * greedy * (m + 2) * 8 + (greedy * n * (problem.horizon + 1) * 8
                                                                    if evaluations else 0)
        per_worker = max(per_worker, WORKER_BASE_BYTES + q + draws + optimum + tables + sim + evaluation)
    main = WORKER_BASE_BYTES + runs * 1_000 + runs * episodes * columns * _CELL_BYTES
    tasks = combos * math.ceil(s.learning.seeds / block)
    return MemoryEstimate(per_worker=per_worker, main=main, workers=max(1, min(workers, tasks)))


def _evaluation_size(s: scenario_io.Scenario) -> tuple[int, int]:
    """(evaluation points, greedy episodes per point) of one run; (0, 0) without evaluation."""
    from quicr_traffic.learners import evaluation_points

    ln = s.learning
    points = evaluation_points(ln.episodes, ln.eval_every or None).size
    return (points, ln.eval_episodes) if points else (0, 0)


def rows_per_run(s: scenario_io.Scenario) -> int:
    """Rows of one run's episode table: its training episodes and its greedy evaluation episodes."""
    points, greedy = _evaluation_size(s)
    return s.learning.episodes + points * greedy


def _estimate_grid_memory(s: scenario_io.Scenario, *, runs: int, combos: int, block: int, workers: int) -> MemoryEstimate:
    """The grid world's share: a task trains its trials one at a time, so one Q-table
    ``(n, T or 1, squares, 4)`` lives at once, beside the episode tables of the block."""
    columns = len(EPISODE_COLUMNS)
    episodes = rows_per_run(s)
    per_worker = 0
    for n in s.drivers.count:
        grid = s.grid_problem(n)
        layers = grid.horizon if s.grid.observe_time else 1
        q = n * layers * grid.squares * 4 * 8
        per_worker = max(per_worker, WORKER_BASE_BYTES + q + block * episodes * columns * _CELL_BYTES)
    main = WORKER_BASE_BYTES + runs * 1_000 + runs * episodes * columns * _CELL_BYTES
    tasks = combos * math.ceil(s.learning.seeds / block)
    return MemoryEstimate(per_worker=per_worker, main=main, workers=max(1, min(workers, tasks)))


def execute_task(task: Task, progress: Callable[[int], None] | None = None) -> TaskResult:
    """Compute a task (in whichever process runs it).

    Args:
        task: the task.
        progress: called with numbers of trial-episodes as they finish.
    """
    study = scenario_io.loads(task.scenario_toml)
    s = study.at(task.point)  # the point's values and run seed; the records name the whole study
    started = time.perf_counter()
    snapshots, q = {}, {}
    if s.model == "sumo":
        from quicr_traffic.sumo.snapshots import SnapshotRecorder
        from quicr_traffic.sumo.training import run_sumo  # libsumo only where it is used

        (seed,) = task.seeds
        (run,) = task.runs
        recorder = SnapshotRecorder(task.snapshots) if task.snapshots else None
        learned = None
        if task.save_q:  # run_sumo learns into the table it is given
            problem = s.problem(task.drivers)
            learned = np.zeros((task.drivers, problem.horizon, problem.states, problem.actions))
        table, sumo_version = run_sumo(s, task.algorithm, task.drivers, seed, progress=progress, snapshots=recorder,
                                       q=learned)
        tables = {run: table}
        if learned is not None:
            q = {run: learned}
        if recorder is not None:
            snapshots[run] = recorder.frame()
    elif s.model == "gridworld":
        tables = _run_gridworld(s, task, progress)
        sumo_version = "not used"
    else:
        tables, q = _run_abstract(s, task, progress)
        sumo_version = "not used"
    provenance = {
        "package_version": __version__,
        "sumo_version": sumo_version,
        "scenario_digest": study.run_digest(),
        "study_digest": study.study_digest(),
    }
    if task.point:
        tables = {run: with_point(table, task.point) for run, table in tables.items()}
    csv = {run: table.to_csv(index=False) for run, table in tables.items()}
    return TaskResult(tables=tables, csv=csv, provenance=provenance, seconds=time.perf_counter() - started,
                      snapshots=snapshots, q=q)


def _run_abstract(s: scenario_io.Scenario, task: Task, progress) -> tuple[dict[RunId, pd.DataFrame], dict]:
    problem = s.problem(task.drivers)
    ln = s.learning
    result = train(
        problem,
        task.algorithm,
        ln.episodes,
        seed=ln.seed,
        trials=list(task.seeds),
        config=s.learning_config(),
        engine=ln.engine,
        progress=progress,
        eval_every=ln.eval_every or None,
        eval_episodes=ln.eval_episodes,
    )
    tables = {}
    for row, seed in enumerate(task.seeds):
        table = episode_table(
            model="abstract",
            algorithm=task.algorithm,
            drivers=task.drivers,
            seed=seed,
            global_reward=result.global_reward[row],
            optimum=result.optimum[row],
            occupancy=result.occupancy[row],
        )
        if result.evaluation is not None:
            table = with_evaluation(table, result.evaluation, row)
        tables[task.runs[row]] = table
    q = {run: result.q[row] for row, run in enumerate(task.runs)} if task.save_q else {}
    return tables, q


def with_point(table: pd.DataFrame, point: scenario_io.Point) -> pd.DataFrame:
    """A run's table with one column per swept axis (its value on every row), right after ``drivers``."""
    table = table.copy()
    at = table.columns.get_loc("drivers") + 1
    for offset, (axis, value) in enumerate(point):
        table.insert(at + offset, axis, value)
    return table


def with_evaluation(table: pd.DataFrame, evaluation, row: int, *, extra: dict[str, np.ndarray] | None = None) -> pd.DataFrame:
    """A run's training rows (``phase = "train"``) followed by its greedy evaluation rows.

    An evaluation row's ``episode`` is the number of training episodes done before it
    and ``eval_episode`` numbers the greedy episodes of that point (empty on training rows).

    Args:
        table: the run's :func:`episode_table`.
        evaluation: :class:`quicr_traffic.learners.Evaluation` of the task's trials.
        row: the run's trial row in ``evaluation``.
        extra: further columns of the evaluation rows, one value per greedy episode in
            ``(point, episode)`` order (the SUMO measures).
    """
    points, per_point = evaluation.global_reward.shape[1:]
    occupancy = evaluation.occupancy[row].reshape(points * per_point, -1)
    first = table.iloc[0]
    evals = episode_table(
        model=first["model"], algorithm=first["algorithm"], drivers=int(first["drivers"]), seed=int(first["seed"]),
        global_reward=evaluation.global_reward[row].ravel(), optimum=evaluation.optimum[row].ravel(),
        occupancy=occupancy, extra=extra,
    )
    evals["episode"] = np.repeat(evaluation.after, per_point)
    evals.insert(5, "phase", "eval")
    evals.insert(6, "eval_episode", np.tile(np.arange(per_point), points))
    train_rows = table.copy()
    train_rows.insert(5, "phase", "train")
    train_rows.insert(6, "eval_episode", pd.array([pd.NA] * len(train_rows), dtype="Int64"))
    return pd.concat([train_rows, evals.astype({"eval_episode": "Int64"})], ignore_index=True)


def training_rows(episodes: pd.DataFrame) -> pd.DataFrame:
    """The training episodes of a table (all of it when it has no greedy evaluation rows)."""
    return episodes[episodes["phase"] == "train"] if "phase" in episodes.columns else episodes


def evaluation_rows(episodes: pd.DataFrame) -> pd.DataFrame:
    """The greedy evaluation episodes of a table (none when it has no ``phase`` column)."""
    return episodes[episodes["phase"] == "eval"] if "phase" in episodes.columns else episodes.iloc[:0]


def _run_gridworld(s: scenario_io.Scenario, task: Task, progress) -> dict[RunId, pd.DataFrame]:
    problem = s.grid_problem(task.drivers)
    tables = {}
    # One trial at a time: a time-indexed Q-table of 400 agents on 63 x 63 is 3.2 GB.
    for run, seed in zip(task.runs, task.seeds):
        result = train_grid(
            problem, task.algorithm, s.learning.episodes, seed=s.learning.seed, trials=[seed],
            config=s.learning_config(), engine=s.learning.engine, observe_time=s.grid.observe_time,
            progress=progress, eval_every=s.learning.eval_every or None, eval_episodes=s.learning.eval_episodes,
        )
        table = episode_table(
            model="gridworld", algorithm=task.algorithm, drivers=task.drivers, seed=seed,
            global_reward=result.global_reward[0], optimum=result.optimum[0],
            occupancy=np.empty((s.learning.episodes, 0), dtype=np.int64),
        )
        if result.evaluation is not None:
            table = with_evaluation(table, result.evaluation, 0)
        tables[run] = table
        del result  # free this Q-table before the next trial allocates its own
    return tables


def episode_table(
    *,
    model: str,
    algorithm: str,
    drivers: int,
    seed: int,
    global_reward: np.ndarray,
    optimum: np.ndarray,
    occupancy: np.ndarray,
    extra: dict[str, np.ndarray] | None = None,
) -> pd.DataFrame:
    """The tidy table of one run: one row per episode.

    Args:
        global_reward: ``G`` per episode, shape ``(episodes,)``.
        optimum: ``G*`` per episode, shape ``(episodes,)``.
        occupancy: final drivers per road, shape ``(episodes, m)``; becomes ``k_0..k_{m-1}``.
        extra: further per-episode columns (the SUMO measures).
    """
    episodes = len(global_reward)
    data: dict[str, object] = {
        "model": model,
        "algorithm": algorithm,
        "drivers": drivers,
        "seed": seed,
        "episode": np.arange(episodes),
        "global_reward": global_reward,
        "optimum": optimum,
        "performance": np.asarray(global_reward) / np.asarray(optimum),
    }
    for j in range(occupancy.shape[1]):
        data[f"k_{j}"] = occupancy[:, j]
    for key, values in (extra or {}).items():
        data[key] = values
    return pd.DataFrame(data)


def summarize(episodes: pd.DataFrame, *, final_fraction: float = 0.1) -> pd.DataFrame:
    """Final performance per (model, algorithm, drivers, swept axes): mean and σ over seeds.

    A seed's final performance is its mean over the last ``final_fraction`` of
    episodes; on the SUMO ring, ``final_measured_*`` is the same for SUMO's measured
    utility over the measured optimum (NaN for other runs). Also reports the mean first episode at which a seed's 20-episode
    running mean reaches 90 % of the optimum (NaN if never; ``reached_90`` counts seeds).
    With greedy evaluation rows, also the greedy policy's performance at the last
    evaluation point (``greedy_final_mean``/``_std`` over seeds, ``greedy_after`` episodes).
    """
    rows = []
    evaluations = evaluation_rows(episodes)
    episodes = training_rows(episodes)
    axes = axis_columns(episodes)
    keys = ["model", "algorithm", "drivers", *axes]
    for values, group in episodes.groupby(keys, sort=True):
        model, algorithm, drivers = values[:3]
        n_episodes = int(group["episode"].max()) + 1
        cutoff = n_episodes - max(1, int(round(final_fraction * n_episodes)))
        per_seed = group[group["episode"] >= cutoff].groupby("seed")["performance"].mean()
        to_90 = []
        for _, seed_rows in group.groupby("seed"):
            running = seed_rows.sort_values("episode")["performance"].rolling(20, min_periods=1).mean().to_numpy()
            hit = np.flatnonzero(running >= 0.9)
            to_90.append(float(hit[0]) if hit.size else math.nan)
        reached = [x for x in to_90 if not math.isnan(x)]
        measured = _final_measured(group, cutoff)
        rows.append({
            "model": model,
            "algorithm": algorithm,
            "drivers": drivers,
            **dict(zip(axes, values[3:])),
            "seeds": int(per_seed.size),
            "episodes": n_episodes,
            "final_performance_mean": float(per_seed.mean()),
            "final_performance_std": float(per_seed.std(ddof=1)) if per_seed.size > 1 else 0.0,
            "peak_performance": float(group.groupby("episode")["performance"].mean().max()),
            "episodes_to_90_mean": float(np.mean(reached)) if reached else math.nan,
            "reached_90": len(reached),
            "final_measured_mean": float(measured.mean()) if measured.size else math.nan,
            "final_measured_std": float(measured.std(ddof=1)) if measured.size > 1 else (0.0 if measured.size else math.nan),
        })
        if not evaluations.empty:
            mine = evaluations[(evaluations[keys] == pd.Series(dict(zip(keys, values)))).all(axis=1)]
            last = mine[mine["episode"] == mine["episode"].max()].groupby("seed")["performance"].mean()
            rows[-1].update({
                "greedy_after": int(mine["episode"].max()),
                "greedy_final_mean": float(last.mean()),
                "greedy_final_std": float(last.std(ddof=1)) if last.size > 1 else 0.0,
            })
    return pd.DataFrame(rows)


def _final_measured(group: pd.DataFrame, cutoff: int) -> np.ndarray:
    """Per-seed final ``measured_utility / measured_optimum`` (ring runs), else empty."""
    if "measured_utility" not in group or group["measured_utility"].isna().all():
        return np.zeros(0)
    last = group[group["episode"] >= cutoff]
    ratio = last["measured_utility"] / last["measured_optimum"]
    return ratio.groupby(last["seed"]).mean().to_numpy()
