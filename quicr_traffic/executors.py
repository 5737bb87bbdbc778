"""Where tasks run: in this process, a local process pool, or an existing Dask cluster.

The executor never changes results: a task's output depends only on the task
(its scenario text, algorithm, drivers and seeds). Each executor retries a
failing task once, after ``retry_delay`` seconds (a fault that lasts a moment,
such as a full disk being cleared, should not fail every run in flight); a task
that fails twice is reported, and the others go on. A failure is charged only
to a task that was running: a worker process that dies costs one attempt to
each task it might have held, and each of those is retried alone, in a pool of
its own, so one bad task cannot fail its neighbours twice. Progress reports are
best effort and can never fail a run.

* ``InProcess``: sequential, here. Used for one worker.
* ``LocalPool``: ``concurrent.futures.ProcessPoolExecutor`` with the ``spawn``
  start method (no inherited libsumo or numba state), sized to the machine's
  cores by default. A SUMO task owns its worker process while it runs.
* ``DaskCluster``: ``dask.distributed`` (the ``[dask]`` extra); an address
  ``tcp://HOST:PORT`` of a running scheduler, or ``local`` for a LocalCluster
  bound to 127.0.0.1. Dask schedules; nothing here is a scheduler.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing import get_context
from typing import Protocol

from quicr_traffic.errors import ConfigError, DependencyError
from quicr_traffic.tasks import Task, TaskResult
from quicr_traffic.experiment import execute_task

#: Attempts per task: the first, and one retry.
ATTEMPTS = 2
#: Seconds to wait before retrying a failed task.
RETRY_DELAY = 5.0
#: Seconds to wait for a Dask scheduler to answer.
CONNECT_TIMEOUT = 5.0

OnResult = Callable[[Task, TaskResult], None]
OnProgress = Callable[[int], None]


@dataclass
class Outcome:
    """What a batch of tasks came to."""

    finished: int
    failures: list[tuple[Task, int, str]]


class Executor(Protocol):
    """Runs tasks and reports each result as soon as it is in; a context manager that
    connects (Dask) on entering, so a bad address fails before any output is written."""

    def __enter__(self) -> Executor: ...

    def __exit__(self, *exc) -> None: ...

    def run(self, tasks: Sequence[Task], on_result: OnResult, on_progress: OnProgress) -> Outcome: ...


def default_workers() -> int:
    """Cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


TaskFn = Callable[[Task, "OnProgress | None"], TaskResult]


def make_executor(
    *, workers: int | None = None, scheduler: str | None = None, task_fn: TaskFn = execute_task,
    retry_delay: float = RETRY_DELAY,
) -> Executor:
    """The executor for ``--workers`` / ``--scheduler``.

    ``task_fn`` computes a task; it must be importable by name (a module-level
    function) to run in other processes. ``retry_delay``: seconds before a retry.
    """
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise ConfigError(f"--workers must be >= 1, got {workers!r}")
    if scheduler is not None:
        return DaskCluster(scheduler, workers=workers or default_workers(), task_fn=task_fn, retry_delay=retry_delay)
    count = workers or default_workers()
    if count == 1:
        return InProcess(task_fn, retry_delay=retry_delay)
    return LocalPool(count, task_fn, retry_delay=retry_delay)


def interruption(exc: BaseException) -> KeyboardInterrupt | None:
    """The Ctrl-C or SIGTERM (a ``KeyboardInterrupt``) that ``exc`` was raised while unwinding, if any.

    Cleanup that fails during an interrupt (closing a SUMO connection whose reply
    was cut off, say) raises an ordinary exception with the interrupt as its
    ``__context__``; such a run was stopped, not failed, and must not be retried.
    """
    seen: set[int] = set()
    current: BaseException | None = exc
    while current is not None and id(current) not in seen:
        if isinstance(current, KeyboardInterrupt):
            return current
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return None


def _safe(on_progress: OnProgress) -> OnProgress:
    """``on_progress`` that swallows its own failures: a progress bar must not fail a run."""
    def report(count: int) -> None:
        try:
            on_progress(count)
        except Exception:  # noqa: BLE001 - best effort by design
            pass
    return report


class _NoSession:
    """Context-manager methods for executors that have nothing to connect to."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        return None


class InProcess(_NoSession):
    """Run tasks one after another in this process."""

    def __init__(self, task_fn: TaskFn = execute_task, *, retry_delay: float = RETRY_DELAY):
        self.task_fn = task_fn
        self.retry_delay = retry_delay

    def run(self, tasks: Sequence[Task], on_result: OnResult, on_progress: OnProgress) -> Outcome:
        failures = []
        finished = 0
        report = _safe(on_progress)
        for task in tasks:
            for attempt in range(1, ATTEMPTS + 1):
                if attempt > 1:
                    time.sleep(self.retry_delay)
                try:
                    result = self.task_fn(task, report)
                except Exception as exc:  # noqa: BLE001 - any failure of a run is reported, not fatal
                    stop = interruption(exc)
                    if stop is not None:
                        raise stop from exc
                    if attempt == ATTEMPTS:
                        failures.append((task, attempt, traceback.format_exc()))
                    continue
                on_result(task, result)
                finished += 1
                break
        return Outcome(finished, failures)


# --------------------------------------------------------------------------- the local pool

#: The progress queue of this worker process. A multiprocessing queue reaches a pool worker
#: only through inheritance (the initializer), not as a task argument, hence a module variable;
#: it is only ever set inside pool workers.
_worker_queue = None


def _worker_init(queue, parent: int) -> None:
    global _worker_queue
    # The parent handles Ctrl-C and shuts the pool down; workers ignore SIGINT so a
    # terminal's Ctrl-C does not tear them down halfway through writing a result.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # A worker must not outlive a killed parent (SIGKILL, OOM): nobody would ever collect it.
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True, name="parent-watch").start()
    # Exiting must never wait on the queue's feeder thread (a dead reader, a full pipe).
    queue.cancel_join_thread()
    _worker_queue = queue


def _exit_with_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(1)


def _report_progress(count: int) -> None:
    try:
        _worker_queue.put_nowait(count)
    except Exception:  # noqa: BLE001 - progress is best effort; it never fails a run
        pass


def _execute_in_worker(task_fn: TaskFn, task: Task) -> TaskResult:
    return task_fn(task, _report_progress)


class LocalPool(_NoSession):
    """A pool of ``workers`` local processes.

    At most ``workers`` tasks are handed out at a time, so every task a pool holds is
    running. When a worker dies (killed, out of memory, a crash inside SUMO) its pool
    breaks, and only the tasks running in it are charged an attempt; each of those is
    then retried alone, in a one-process pool of its own beside the shared pool, so a
    task that kills its worker again harms nobody else. Tasks that never started go to
    a fresh shared pool unharmed.
    """

    def __init__(self, workers: int, task_fn: TaskFn = execute_task, *, retry_delay: float = RETRY_DELAY):
        self.workers = workers
        self.task_fn = task_fn
        self.retry_delay = retry_delay

    def run(self, tasks: Sequence[Task], on_result: OnResult, on_progress: OnProgress) -> Outcome:
        report = _safe(on_progress)
        attempts = [0] * len(tasks)
        failures: list[tuple[Task, int, str]] = []
        finished = 0
        waiting = deque(range(len(tasks)))  # to run in the shared pool
        later: dict[int, float] = {}  # failed once (an exception): back to the shared pool at this time
        suspects: dict[int, float] = {}  # lost with a broken shared pool: to run alone at this time
        shared: _Pool | None = None
        alone: dict[int, _Pool] = {}
        running: dict[Future, tuple[_Pool, int]] = {}

        def fail(index: int, trace: str) -> None:
            failures.append((tasks[index], attempts[index], trace))

        def settle(future: Future, pool: _Pool, index: int) -> bool:
            """Book a finished future; returns False when it was lost with its pool."""
            nonlocal finished
            try:
                result = future.result()
            except BrokenProcessPool:
                if pool.alone:
                    fail(index, "worker process lost twice (BrokenProcessPool); the second time it ran alone")
                    return True
                return False
            except Exception:  # noqa: BLE001 - a failing run is reported, not fatal
                if attempts[index] >= ATTEMPTS:
                    fail(index, traceback.format_exc())
                else:
                    later[index] = time.monotonic() + self.retry_delay
            else:
                on_result(tasks[index], result)
                finished += 1
            return True

        try:
            while waiting or later or suspects or running:
                now = time.monotonic()
                for index in [i for i, at in later.items() if at <= now]:
                    del later[index]
                    waiting.appendleft(index)
                for index in [i for i, at in suspects.items() if at <= now]:
                    if len(alone) >= self.workers:
                        break
                    del suspects[index]
                    pool = alone[index] = _Pool(1, alone=True)
                    attempts[index] += 1
                    running[pool.submit(self.task_fn, tasks[index])] = (pool, index)
                broken = False
                in_shared = sum(1 for pool, _ in running.values() if not pool.alone)
                while waiting and in_shared < self.workers - len(alone):
                    if shared is None:
                        shared = _Pool(self.workers)
                    try:
                        future = shared.submit(self.task_fn, tasks[waiting[0]])
                    except BrokenProcessPool:  # a worker died since the last look
                        broken = True
                        break
                    index = waiting.popleft()
                    attempts[index] += 1
                    running[future] = (shared, index)
                    in_shared += 1
                if running:
                    done, _ = wait(set(running), timeout=0.2, return_when=FIRST_COMPLETED)
                else:
                    due = [*later.values(), *suspects.values()]
                    time.sleep(max(0.0, min(due) - time.monotonic()) if due else 0.0)
                    done = set()
                for pool in {shared, *alone.values()} - {None}:
                    pool.drain(report)
                for future in done:
                    pool, index = running.pop(future)
                    if not settle(future, pool, index):
                        broken = True
                        suspects[index] = time.monotonic() + self.retry_delay
                    if pool.alone:
                        pool.close()
                        del alone[index]
                if broken and shared is not None:
                    # A broken pool resolves all its futures at once: every task still running in it
                    # went down with it, is charged, and will be retried alone.
                    mine = [f for f, (pool, _) in running.items() if pool is shared]
                    wait(mine)
                    for future in mine:
                        pool, index = running.pop(future)
                        if not settle(future, pool, index):
                            suspects[index] = time.monotonic() + self.retry_delay
                    shared.drain(report)
                    shared.close()
                    shared = None
                for index in [i for i in suspects if attempts[i] >= ATTEMPTS]:
                    del suspects[index]
                    fail(index, "worker process lost (BrokenProcessPool)")
        except BaseException:
            for pool in {shared, *alone.values()} - {None}:
                pool.abandon()
            raise
        finally:
            for pool in {shared, *alone.values()} - {None}:
                pool.close()
        return Outcome(finished, failures)


class _Pool:
    """A ``ProcessPoolExecutor`` of spawned workers with its own progress queue.

    A queue per pool: a worker killed in the middle of a put may leave its queue unusable.
    """

    def __init__(self, size: int, *, alone: bool = False):
        ctx = get_context("spawn")
        self.alone = alone
        self.closed = False
        self.queue = ctx.Queue()
        self.executor = ProcessPoolExecutor(size, mp_context=ctx, initializer=_worker_init,
                                            initargs=(self.queue, os.getpid()))

    def submit(self, task_fn: TaskFn, task: Task) -> Future:
        return self.executor.submit(_execute_in_worker, task_fn, task)

    def drain(self, on_progress: OnProgress) -> None:
        _drain(self.queue, on_progress)

    def abandon(self) -> None:
        """Kill the workers now and do not wait for the pool's threads (Ctrl-C, SIGTERM).

        A worker killed halfway through sending its result leaves the pool's result
        reader blocked on the rest of the message, so waiting for it could hang forever.
        """
        _terminate(self.executor)
        self.executor.shutdown(wait=False, cancel_futures=True)
        self.closed = True

    def close(self) -> None:
        if not self.closed:
            self.executor.shutdown(wait=True, cancel_futures=True)
            self.queue.close()
            self.closed = True


def _terminate(pool: ProcessPoolExecutor) -> None:
    # On Ctrl-C, stop the workers now instead of letting their tasks run to the end
    # (a SUMO run can take minutes); finished runs were saved as they came in.
    # ProcessPoolExecutor has no public terminate, hence the private attribute.
    processes = list(getattr(pool, "_processes", {}).values())
    for process in processes:
        process.terminate()
    # A worker killed halfway through sending its result leaves the pool's manager thread
    # in recv(), waiting for the rest of the message, and the interpreter joins that thread
    # at exit. With the workers gone, closing this process's own copy of the result pipe's
    # writing end leaves no writer at all, so recv() ends (EOF) and the thread exits.
    for process in processes:
        process.join(timeout=5)
    writer = getattr(getattr(pool, "_result_queue", None), "_writer", None)
    if writer is not None:
        writer.close()


def _drain(queue, on_progress: OnProgress) -> None:
    while True:
        try:
            count = queue.get_nowait()
        except Exception:  # noqa: BLE001 - queue.Empty, or a queue broken by a killed worker
            return
        on_progress(count)


#: Dask's loggers that warn while a stopped local cluster shuts down (in this process).
_SHUTDOWN_LOGGERS = ("distributed", "distributed.nanny", "distributed.worker", "distributed.scheduler",
                     "distributed.core", "distributed.client", "distributed.worker.state_machine")


@contextlib.contextmanager
def _dask_logs_quiet(quiet: bool):
    """Raise Dask's loggers to CRITICAL for the block (if ``quiet``), then restore their levels.

    CRITICAL, not ERROR: a stop that lands while a result is on its way leaves the scheduler logging "Couldn't
    gather keys" for the abandoned transfer, an error of the stop itself, not of the study."""
    if not quiet:
        yield
        return
    import logging

    loggers = [logging.getLogger(name) for name in _SHUTDOWN_LOGGERS]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for logger, level in zip(loggers, levels):
            logger.setLevel(level)


def _quiet_cancellations() -> None:
    """In a local Dask worker: no warning for a task cancelled by a stop (the CLI prints one line), and no error for
    a result transfer the client abandoned (:func:`_abandoned_transfer`)."""
    import logging

    logging.getLogger("distributed.worker.state_machine").setLevel(logging.ERROR)
    worker = logging.getLogger("distributed.worker")
    if _abandoned_transfer not in worker.filters:
        worker.addFilter(_abandoned_transfer)


def _abandoned_transfer(record) -> bool:
    """A logging filter (False: drop the record) for a worker's "failed during get data" on a closed comm: the client
    stopped waiting for a result mid-transfer (Ctrl-C or SIGTERM in its wait), which the client's own exit reports.
    A transfer that fails for another reason, or a client that did not stop, fails the client's wait and is reported
    there too, so the worker's record adds nothing but a traceback after the tool's one line."""
    from distributed.comm.core import CommClosedError

    exc = record.exc_info[1] if record.exc_info else None
    return not (record.getMessage().startswith("failed during get data") and isinstance(exc, CommClosedError))


class DaskCluster:
    """Submit tasks to a Dask distributed scheduler.

    Entering connects (within ``CONNECT_TIMEOUT`` seconds) or starts the local cluster.
    SUMO tasks (``Task.exclusive``) need a worker *process* each: libsumo holds one
    simulation per process, and a plain ``dask worker`` runs one thread per core. They
    are submitted with the Dask resource ``sumo=1``; the ``local`` cluster declares one
    per worker, and an existing cluster whose workers declare none must run one thread
    per worker, or the study is refused before anything runs.

    Args:
        address: ``tcp://HOST:PORT`` of an existing scheduler, or ``local`` to
            start a ``LocalCluster`` on 127.0.0.1 for trying it out.
        workers: worker processes of a ``local`` cluster.
    """

    def __init__(self, address: str, *, workers: int, task_fn: TaskFn = execute_task,
                 retry_delay: float = RETRY_DELAY):
        if address != "local" and not address.startswith(("tcp://", "tls://")):
            raise ConfigError(f"--scheduler must be 'local' or an address like tcp://HOST:PORT, got {address!r}")
        self.address = address
        self.workers = workers
        self.task_fn = task_fn
        self.retry_delay = retry_delay
        self._client = None
        self._cluster = None

    def __enter__(self) -> DaskCluster:
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as exc:
            raise DependencyError(f"--scheduler needs Dask ({exc}); pip install 'quicr-traffic[dask]'") from exc
        if self.address == "local":
            self._cluster = LocalCluster(
                n_workers=self.workers, threads_per_worker=1, processes=True,
                host="127.0.0.1", dashboard_address=None, resources={"sumo": 1},
            )
            self._client = Client(self._cluster)
            # A stop cancels the tasks the local workers run; they would each log a warning for it.
            self._client.run(_quiet_cancellations)
        else:
            try:
                self._client = Client(self.address, timeout=CONNECT_TIMEOUT)
            except (OSError, TimeoutError) as exc:
                raise ConfigError(
                    f"--scheduler {self.address}: no Dask scheduler answered within {CONNECT_TIMEOUT:g} s ({exc})"
                ) from None
        return self

    def __exit__(self, exc_type, *exc) -> None:
        # On Ctrl-C or SIGTERM the local cluster's nannies kill workers still computing, and say so
        # in warnings: the tool's own line says what happened. Any other exit keeps Dask's logs.
        stopped = exc_type is not None and issubclass(exc_type, KeyboardInterrupt)
        with _dask_logs_quiet(stopped and self._cluster is not None):
            if self._client is not None:
                self._client.close()
                self._client = None
            if self._cluster is not None:
                self._cluster.close()
                self._cluster = None

    def sumo_resources(self) -> dict[str, float]:
        """The resources to ask for a SUMO task on this cluster.

        Raises:
            ConfigError: a worker would run two SUMO tasks at once in one process.
        """
        workers = self._client.scheduler_info().get("workers", {})
        declared = {w.get("name", a): w.get("resources", {}).get("sumo") for a, w in workers.items()}
        for name, amount in declared.items():
            if amount is not None and amount > 1:
                raise ConfigError(f"--scheduler: Dask worker {name} declares sumo={amount:g}; "
                                  "libsumo runs one simulation per process, so declare --resources sumo=1")
        if any(amount is not None for amount in declared.values()):
            return {"sumo": 1}
        threaded = {w.get("name", a): w.get("nthreads", 1) for a, w in workers.items() if w.get("nthreads", 1) > 1}
        if threaded:
            name, threads = next(iter(threaded.items()))
            raise ConfigError(
                f"--scheduler: Dask worker {name} runs {threads} threads, but libsumo holds one simulation per "
                f"process; start the workers with: dask worker {self.address} --nthreads 1 --resources sumo=1"
            )
        return {}

    def run(self, tasks: Sequence[Task], on_result: OnResult, on_progress: OnProgress) -> Outcome:
        from dask.distributed import as_completed

        if self._client is None:
            raise RuntimeError("DaskCluster.run outside its with-block")
        client = self._client
        report = _safe(on_progress)
        resources = self.sumo_resources() if any(t.exclusive for t in tasks) else {}
        failures: list[tuple[Task, int, str]] = []
        finished = 0
        owner: dict = {}  # future -> (task, attempt)

        def submit(task: Task, attempt: int):
            # pure=False: identical tasks in two sweeps must not be deduplicated by key.
            future = client.submit(self.task_fn, task, None, pure=False,
                                   resources=resources if task.exclusive else None)
            owner[future] = (task, attempt)
            return future

        pending = as_completed([submit(task, 1) for task in tasks])
        retries: list[tuple[float, Task, int]] = []  # (when, task, attempt), in time order
        while not pending.is_empty() or retries:
            if retries and retries[0][0] <= time.monotonic():
                _, task, attempt = retries.pop(0)
                pending.add(submit(task, attempt))
            batch = pending.next_batch(block=False) if not pending.is_empty() else []
            if not batch:
                time.sleep(0.05)
                continue
            for future in batch:
                task, attempt = owner.pop(future)
                if future.status == "error":
                    if attempt < ATTEMPTS:
                        # Back off: a fault that lasts a moment should not fail the retry too.
                        retries.append((time.monotonic() + self.retry_delay, task, attempt + 1))
                    else:
                        failures.append((task, attempt, "".join(traceback.format_exception(future.exception()))))
                    continue
                result = future.result()
                on_result(task, result)
                report(sum(len(t) for t in result.tables.values()))
                finished += 1
        return Outcome(finished, failures)
