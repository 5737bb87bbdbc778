"""Task functions that inject failures, for the executor and study tests.

Each has the signature of :func:`quicr_traffic.experiment.execute_task` and lives
at module level, so spawned pool workers and Dask workers can import it by name.

A task carries nothing but its scenario text, algorithm, drivers and seeds, so
the functions that must remember earlier attempts (across processes) use the
*scenario name* as a directory for marker files: a test sets
``name = str(tmp_path / "markers")``. Every attempt at a targeted task appends a
line to ``<markers>/<stem>.attempts``, so a test can count attempts.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

from quicr_traffic.experiment import Task, TaskResult, execute_task

#: The run the "once" functions target: algorithm ``TARGET_ALGORITHM``, seed 0 (any drivers).
TARGET_ALGORITHM = "q"
#: The algorithm ``always_fail_for_dl`` always fails.
BROKEN_ALGORITHM = "dl"


def marker_dir(task: Task) -> Path:
    """The marker directory a test put in the scenario name."""
    return Path(tomllib.loads(task.scenario_toml)["name"])


def _stem(task: Task) -> str:
    return f"{task.algorithm}-n{task.drivers}-s{task.seeds[0]}"


def is_target(task: Task) -> bool:
    """The task holding run (TARGET_ALGORITHM, any drivers, seed 0)."""
    return task.algorithm == TARGET_ALGORITHM and 0 in task.seeds


def _log_attempt(task: Task, what: str) -> None:
    folder = marker_dir(task)
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / f"{_stem(task)}.attempts", "a", encoding="utf-8") as handle:
        handle.write(f"{what} pid={os.getpid()}\n")


def _first_attempt(task: Task) -> bool:
    """True exactly once per targeted task (an exclusive create is atomic across processes)."""
    folder = marker_dir(task)
    folder.mkdir(parents=True, exist_ok=True)
    try:
        with open(folder / f"{_stem(task)}.first", "x", encoding="utf-8"):
            return True
    except FileExistsError:
        return False


def fail_first_attempt(task: Task, progress=None) -> TaskResult:
    """Raise on the first attempt at the target task; compute normally otherwise."""
    if is_target(task):
        if _first_attempt(task):
            _log_attempt(task, "failed")
            raise RuntimeError(f"injected failure: first attempt at {task.label}")
        _log_attempt(task, "succeeded")
    return execute_task(task, progress)


def die_on_first_attempt(task: Task, progress=None) -> TaskResult:
    """Kill the worker process on the first attempt at the target task (like an OOM kill or a crash)."""
    if is_target(task):
        if _first_attempt(task):
            _log_attempt(task, "died")
            os._exit(3)
        _log_attempt(task, "succeeded")
    return execute_task(task, progress)


def always_fail_for_dl(task: Task, progress=None) -> TaskResult:
    """Raise on every attempt at a ``dl`` task; compute the other algorithms normally."""
    if task.algorithm == BROKEN_ALGORITHM:
        raise RuntimeError(f"injected failure: {task.label} always fails")
    return execute_task(task, progress)


def always_fail(task: Task, progress=None) -> TaskResult:
    """Raise on every attempt at every task."""
    raise RuntimeError(f"injected failure: {task.label} always fails")
