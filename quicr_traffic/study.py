"""A whole study: a scenario's runs executed somewhere, saved as they finish, then assembled.

This is what ``quicr-traffic run`` does, as a function. Rerunning it on the same
directory skips finished runs; a different scenario is refused unless ``force``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from quicr_traffic import scenario as scenario_io
from quicr_traffic.executors import Outcome, default_workers, make_executor
from quicr_traffic.experiment import Task, TaskResult, execute_task, plan_tasks
from quicr_traffic.progress import Progress
from quicr_traffic.results import ResultStore


@dataclass(frozen=True)
class StudyResult:
    """What a study produced.

    Attributes:
        out: the results directory.
        episodes: the assembled episode table (every finished run).
        summary: final performance per (model, algorithm, drivers).
        skipped: runs found finished and not recomputed.
        computed: runs computed now.
        failed: runs that failed twice (listed in ``failures.csv``).
        seconds: wall time.
    """

    out: Path
    episodes: pd.DataFrame
    summary: pd.DataFrame
    skipped: int
    computed: int
    failed: int
    seconds: float


def run_study(
    s: scenario_io.Scenario,
    out: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    force: bool = False,
    progress: bool | None = None,
    plots: bool = True,
    snapshots: tuple[int, ...] = (),
    task_fn: Callable[[Task, Callable[[int], None] | None], TaskResult] = execute_task,
) -> StudyResult:
    """Run every unfinished run of ``s`` and assemble ``out``.

    Args:
        s: the resolved scenario.
        out: results directory.
        workers: local processes (default: the machine's cores; 1 runs in-process).
        scheduler: a Dask scheduler address, or ``"local"``.
        force: replace results of a different scenario found in ``out``.
        progress: show a progress bar (default: when stderr is a terminal).
        plots: draw the standard figures.
        snapshots: SUMO episodes to picture in each run computed now (``snapshots/``).
        task_fn: what computes a task (tests inject failures through it).
    """
    started = time.perf_counter()
    executor = make_executor(workers=workers, scheduler=scheduler, task_fn=task_fn)
    store = ResultStore(out, s, force=force)
    store.prepare()
    pending = store.pending()
    total = len(s.learning.algorithms) * len(s.drivers.count) * s.learning.seeds
    tasks = plan_tasks(s, pending=pending, workers=workers or default_workers(), snapshots=snapshots)
    computed = 0
    with Progress(total=len(pending) * s.learning.episodes, runs=len(pending), label=s.name, enabled=progress) as bar:
        def on_result(task: Task, result: TaskResult) -> None:
            nonlocal computed
            store.save(result)
            computed += len(result.tables)
            bar.runs_done(len(result.tables))

        outcome: Outcome = executor.run(tasks, on_result, bar.advance)
    store.record_failures(outcome.failures)
    episodes, summary = store.assemble()
    if plots and not episodes.empty:
        from quicr_traffic.plots import standard_figures

        standard_figures(episodes, summary, out, title=s.name)
    if plots and snapshots:
        from quicr_traffic.plots import snapshot_figures

        snapshot_figures(out)
    return StudyResult(
        out=Path(out), episodes=episodes, summary=summary, skipped=total - len(pending), computed=computed,
        failed=sum(len(task.runs) for task, _, _ in outcome.failures), seconds=time.perf_counter() - started,
    )
