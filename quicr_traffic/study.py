"""A whole study: a scenario's runs executed somewhere, saved as they finish, then assembled.

This is what ``quicr-traffic run`` does, as a function. Rerunning it on the same
directory skips finished runs and recomputes damaged ones; a different scenario is
refused unless ``force``. Before anything is written it checks the memory the study
will need and connects to the Dask scheduler, if any; the output folder is locked
for the whole study.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from quicr_traffic import scenario as scenario_io
from quicr_traffic.errors import ConfigError, OutputError
from quicr_traffic.executors import RETRY_DELAY, Outcome, default_workers, make_executor
from quicr_traffic.tasks import Task, TaskResult
from quicr_traffic.experiment import estimate_memory, execute_task, plan_tasks
from quicr_traffic.progress import Progress
from quicr_traffic.results import ResultStore


@dataclass(frozen=True)
class StudyResult:
    """What a study produced.

    Attributes:
        out: the results directory.
        episodes: the assembled episode table (every finished run).
        summary: final performance per (model, algorithm, drivers, swept axes).
        skipped: runs found finished and not recomputed.
        computed: runs computed now.
        failed: runs that failed twice (listed in ``failures.csv``).
        damaged: runs whose files did not match their records, recomputed now.
        seconds: wall time.
    """

    out: Path
    episodes: pd.DataFrame
    summary: pd.DataFrame
    skipped: int
    computed: int
    failed: int
    seconds: float
    damaged: int = 0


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
    save_q: bool = False,
    task_fn: Callable[[Task, Callable[[int], None] | None], TaskResult] = execute_task,
    notice: Callable[[str], None] | None = None,
    retry_delay: float = RETRY_DELAY,
) -> StudyResult:
    """Run every unfinished run of ``s`` and assemble ``out``.

    Args:
        s: the resolved scenario.
        out: results directory.
        workers: local processes (default: the machine's cores; 1 runs in-process).
        scheduler: a Dask scheduler address, or ``"local"``.
        force: replace results of a different scenario found in ``out``.
        progress: show a progress bar (default: when stderr is a terminal).
        plots: draw the standard figures; without them, figures of earlier runs are removed
            once runs were computed (they would no longer match the tables).
        snapshots: SUMO episodes to picture in each run computed now (``snapshots/``).
        save_q: save each run computed now as a policy file ``runs/<run>.q.npz`` (abstract model).
        task_fn: what computes a task (tests inject failures through it).
        notice: called with one line per damaged run found (it is recomputed), and with
            the count of runs already finished, before anything runs.
        retry_delay: seconds before a failed task is retried.

    Raises:
        ConfigError: the study would need more memory than this machine should give it,
            or the Dask scheduler does not answer.
        ScenarioError, OutputError: ``out`` cannot take these results.
    """
    started = time.perf_counter()
    count = workers or default_workers()
    check_memory(s, workers=count, remote=scheduler not in (None, "local"))
    executor = make_executor(workers=workers, scheduler=scheduler, task_fn=task_fn, retry_delay=retry_delay)
    with executor, ResultStore(out, s, force=force) as store:
        damaged = len(store.damaged)
        for run, reason in sorted(store.damaged.items(), key=lambda item: item[0].stem):
            if notice is not None:
                notice(f"{run.stem}: {reason}; recomputing it")
        pending = store.pending()
        total = len(store.planned())
        finished = total - len(pending)
        if finished and notice is not None:  # before the progress bar, which would hide it
            notice(f"{finished} run{'s' if finished != 1 else ''} already finished in {out}, not recomputed")
        tasks = plan_tasks(s, pending=pending, workers=count, snapshots=snapshots, save_q=save_q)
        computed = 0
        with Progress(total=len(pending) * s.learning.episodes, runs=len(pending), label=s.name,
                      enabled=progress) as bar:
            def on_result(task: Task, result: TaskResult) -> None:
                nonlocal computed
                store.save(result)
                computed += len(result.tables)
                bar.runs_done(len(result.tables))

            outcome: Outcome = executor.run(tasks, on_result, bar.advance)
        store.record_failures(outcome.failures)
        episodes, summary = store.assemble()
        if not plots and computed:
            store.remove_figures()  # they would show the tables as they were before these runs
        if plots and not episodes.empty:
            from quicr_traffic.plots import standard_figures

            try:
                standard_figures(episodes, summary, out, title=s.name)
            except OSError as exc:
                raise OutputError(f"{out}: cannot write the figures ({exc.strerror or exc})") from None
        if plots and snapshots:
            from quicr_traffic.plots import snapshot_figures

            try:
                snapshot_figures(out)
            except OSError as exc:
                raise OutputError(f"{out}: cannot write the snapshot figures ({exc.strerror or exc})") from None
    return StudyResult(
        out=Path(out), episodes=episodes, summary=summary, skipped=total - len(pending), computed=computed,
        failed=sum(len(task.runs) for task, _, _ in outcome.failures), seconds=time.perf_counter() - started,
        damaged=damaged,
    )


#: The share of the machine's memory a study may plan to use.
MEMORY_SHARE = 0.75


def check_memory(s: scenario_io.Scenario, *, workers: int, remote: bool = False) -> None:
    """Refuse a study whose estimated peak memory exceeds ``MEMORY_SHARE`` of this machine.

    With a remote Dask cluster only the main process (this machine's share) is checked.

    Raises:
        ConfigError: naming the estimate and what to reduce.
    """
    estimate = estimate_memory(s, workers=workers)
    need = estimate.main if remote else estimate.total
    have = machine_memory()
    if have is None or need <= MEMORY_SHARE * have:
        return
    where = "" if remote else f" ({estimate.workers} worker(s) x {_gb(estimate.per_worker)} + {_gb(estimate.main)} main)"
    greedy = ", a smaller [learning].eval_episodes or a larger eval_every" if s.learning.eval_every else ""
    raise ConfigError(
        f"this study needs about {_gb(need)} of memory{where}, more than {MEMORY_SHARE:.0%} of this machine's "
        f"{_gb(have)}; use fewer --seeds, --drivers or --episodes{greedy}, or fewer --workers"
    )


def machine_memory() -> int | None:
    """Bytes of memory this process may use: physical memory, or a smaller cgroup limit."""
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit.isdigit():
            total = min(total, int(limit))
    except OSError:
        pass
    return total


def _gb(count: int) -> str:
    return f"{count / 2**30:.1f} GB"
