"""Where tasks run: in this process, a local process pool, or an existing Dask cluster.

The executor never changes results: a task's output depends only on the task
(its scenario text, algorithm, drivers and seeds). Each executor retries a
failing task once; a task that fails twice is reported, and the others go on.

* ``InProcess``: sequential, here. Used for one worker.
* ``LocalPool``: ``concurrent.futures.ProcessPoolExecutor`` with the ``spawn``
  start method (no inherited libsumo or numba state), sized to the machine's
  cores by default. A SUMO task owns its worker process while it runs.
* ``DaskCluster``: ``dask.distributed`` (the ``[dask]`` extra); an address
  ``tcp://HOST:PORT`` of a running scheduler, or ``local`` for a LocalCluster
  bound to 127.0.0.1. Dask schedules; nothing here is a scheduler.
"""

from __future__ import annotations

import os
import signal
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing import get_context
from typing import Protocol

from quicr_traffic.errors import ConfigError, DependencyError
from quicr_traffic.experiment import Task, TaskResult, execute_task

#: Attempts per task: the first, and one retry.
ATTEMPTS = 2

OnResult = Callable[[Task, TaskResult], None]
OnProgress = Callable[[int], None]


@dataclass
class Outcome:
    """What a batch of tasks came to."""

    finished: int
    failures: list[tuple[Task, int, str]]


class Executor(Protocol):
    """Runs tasks and reports each result as soon as it is in."""

    def run(self, tasks: Sequence[Task], on_result: OnResult, on_progress: OnProgress) -> Outcome: ...


def default_workers() -> int:
    """Cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


TaskFn = Callable[[Task, "OnProgress | None"], TaskResult]


def make_executor(*, workers: int | None = None, scheduler: str | None = None, task_fn: TaskFn = execute_task) -> Executor:
    """The executor for ``--workers`` / ``--scheduler``.

    ``task_fn`` computes a task; it must be importable by name (a module-level
    function) to run in other processes.
    """
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise ConfigError(f"--workers must be >= 1, got {workers!r}")
    if scheduler is not None:
        return DaskCluster(scheduler, workers=workers or default_workers(), task_fn=task_fn)
    count = workers or default_workers()
    return InProcess(task_fn) if count == 1 else LocalPool(count, task_fn)


class InProcess:
    """Run tasks one after another in this process."""

    def __init__(self, task_fn: TaskFn = execute_task):
        self.task_fn = task_fn

    def run(self, tasks: Sequence[Task], on_result: OnResult, on_progress: OnProgress) -> Outcome:
        failures = []
        finished = 0
        for task in tasks:
            for attempt in range(1, ATTEMPTS + 1):
                try:
                    result = self.task_fn(task, on_progress)
                except Exception:  # noqa: BLE001 - any failure of a run is reported, not fatal
                    if attempt == ATTEMPTS:
                        failures.append((task, attempt, traceback.format_exc()))
                    continue
                on_result(task, result)
                finished += 1
                break
        return Outcome(finished, failures)


def _worker_init() -> None:
    # The parent handles Ctrl-C and shuts the pool down; workers ignore SIGINT so a
    # terminal's Ctrl-C does not tear them down halfway through writing a result.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _execute_with_queue(task_fn: TaskFn, task: Task, queue) -> TaskResult:
    return task_fn(task, queue.put)


class LocalPool:
    """A pool of ``workers`` local processes."""

    def __init__(self, workers: int, task_fn: TaskFn = execute_task):
        self.workers = workers
        self.task_fn = task_fn

    def run(self, tasks: Sequence[Task], on_result: OnResult, on_progress: OnProgress) -> Outcome:
        ctx = get_context("spawn")
        attempts = [0] * len(tasks)
        failures: list[tuple[Task, int, str]] = []
        finished = 0
        todo = list(range(len(tasks)))
        with ctx.Manager() as manager:
            progress = manager.Queue()
            while todo:
                # A new pool per round: a worker that died (killed, out of memory, a crash
                # inside SUMO) breaks the whole pool, and its unfinished tasks go to the next.
                pool = ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=_worker_init)
                try:
                    todo, done_now, failed_now = self._round(pool, tasks, todo, attempts, progress, on_result, on_progress)
                    finished += done_now
                    failures += failed_now
                except BaseException:
                    _terminate(pool)
                    raise
                finally:
                    pool.shutdown(wait=True, cancel_futures=True)
        return Outcome(finished, failures)

    def _round(self, pool, tasks, todo, attempts, progress, on_result, on_progress):
        futures: dict[Future, int] = {}

        def submit(index: int) -> Future:
            attempts[index] += 1
            future = pool.submit(_execute_with_queue, self.task_fn, tasks[index], progress)
            futures[future] = index
            return future

        for index in todo:
            submit(index)
        pending = set(futures)
        lost: list[int] = []
        finished = 0
        failures = []
        while pending:
            done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            _drain(progress, on_progress)
            for future in done:
                index = futures[future]
                try:
                    result = future.result()
                except BrokenProcessPool:
                    lost.append(index)
                except Exception:  # noqa: BLE001 - a failing run is reported, not fatal
                    if attempts[index] >= ATTEMPTS:
                        failures.append((tasks[index], attempts[index], traceback.format_exc()))
                    elif lost:  # the pool is broken: retry in the next round
                        lost.append(index)
                    else:
                        pending.add(submit(index))
                else:
                    on_result(tasks[index], result)
                    finished += 1
            if lost:
                # Every future still pending is lost with the pool; collect them all.
                lost += [futures[f] for f in pending]
                pending = set()
        _drain(progress, on_progress)
        retry = []
        for index in lost:
            if attempts[index] >= ATTEMPTS:
                failures.append((tasks[index], attempts[index], "worker process lost (BrokenProcessPool)"))
            else:
                retry.append(index)
        return retry, finished, failures


def _terminate(pool: ProcessPoolExecutor) -> None:
    # On Ctrl-C, stop the workers now instead of letting their tasks run to the end
    # (a SUMO run can take minutes); finished runs were saved as they came in.
    # ProcessPoolExecutor has no public terminate, hence the private attribute.
    for process in list(getattr(pool, "_processes", {}).values()):
        process.terminate()


def _drain(queue, on_progress: OnProgress) -> None:
    while True:
        try:
            on_progress(queue.get_nowait())
        except Exception:  # noqa: BLE001 - queue.Empty, or the manager going away at shutdown
            return


class DaskCluster:
    """Submit tasks to a Dask distributed scheduler.

    Args:
        address: ``tcp://HOST:PORT`` of an existing scheduler, or ``local`` to
            start a ``LocalCluster`` on 127.0.0.1 for trying it out.
        workers: worker processes of a ``local`` cluster.
    """

    def __init__(self, address: str, *, workers: int, task_fn: TaskFn = execute_task):
        if address != "local" and not address.startswith(("tcp://", "tls://")):
            raise ConfigError(f"--scheduler must be 'local' or an address like tcp://HOST:PORT, got {address!r}")
        self.address = address
        self.workers = workers
        self.task_fn = task_fn

    def run(self, tasks: Sequence[Task], on_result: OnResult, on_progress: OnProgress) -> Outcome:
        try:
            from dask.distributed import Client, LocalCluster, as_completed
        except ImportError as exc:
            raise DependencyError(f"--scheduler needs Dask ({exc}); pip install 'quicr-traffic[dask]'") from exc
        cluster = None
        if self.address == "local":
            cluster = LocalCluster(
                n_workers=self.workers, threads_per_worker=1, processes=True,
                host="127.0.0.1", dashboard_address=None,
            )
            client = Client(cluster)
        else:
            client = Client(self.address)
        failures: list[tuple[Task, int, str]] = []
        finished = 0
        try:
            # pure=False: identical tasks in two sweeps must not be deduplicated by key.
            futures = {client.submit(self.task_fn, task, None, pure=False, retries=ATTEMPTS - 1): task for task in tasks}
            for future in as_completed(futures):
                task = futures[future]
                if future.status == "error":
                    failures.append((task, ATTEMPTS, "".join(traceback.format_exception(future.exception()))))
                    continue
                result = future.result()
                on_result(task, result)
                on_progress(sum(len(t) for t in result.tables.values()))
                finished += 1
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
        return Outcome(finished, failures)
