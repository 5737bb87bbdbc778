"""Task functions that inject failures, for the executor and study tests.

Each has the signature of :func:`quicr_traffic.experiment.execute_task` and lives
at module level, so spawned pool workers and Dask workers can import it by name.

A task carries nothing but its scenario text, algorithm, drivers and seeds, so
the functions that must remember earlier attempts (across processes) use the
*scenario name* to find a directory for marker files: a test sets
``name = marker_name()`` (a fresh ``markers-<hex>``; a name is one folder name, never a
path), and the markers live in ``marker_dir_of(name)`` under the system's temporary
folder. Every attempt at a targeted task appends a line to ``<markers>/<stem>.attempts``,
so a test can count attempts.
"""

from __future__ import annotations

import os
import tempfile
import time
import tomllib
import uuid
from pathlib import Path

from quicr_traffic.tasks import Task, TaskResult

from quicr_traffic.experiment import execute_task

#: The run the "once" functions target: algorithm ``TARGET_ALGORITHM``, seed 0 (any drivers).
TARGET_ALGORITHM = "q"
#: The algorithm ``always_fail_for_dl`` always fails.
BROKEN_ALGORITHM = "dl"


def marker_name() -> str:
    """A fresh scenario name whose marker directory no earlier test used."""
    return f"markers-{uuid.uuid4().hex[:12]}"


def marker_dir_of(name: str) -> Path:
    """Where the functions below keep their markers for scenario ``name``."""
    return Path(tempfile.gettempdir()) / "quicr-traffic-markers" / name


def marker_dir(task: Task) -> Path:
    """The marker directory of a task's scenario."""
    return marker_dir_of(tomllib.loads(task.scenario_toml)["name"])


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


def die_on_first_attempt_at_seed_0(task: Task, progress=None) -> TaskResult:
    """Kill the worker on the first attempt at every task holding seed 0: several deaths in one sweep."""
    if 0 in task.seeds:
        if _first_attempt(task):
            _log_attempt(task, "died")
            os._exit(3)
        _log_attempt(task, "succeeded")
    return execute_task(task, progress)


def _siblings() -> list[int]:
    """Other children of this process's parent (pool workers, a progress helper), not the resource tracker."""
    parent, found = os.getppid(), []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == parent and b"resource_tracker" not in cmdline:
            found.append(int(entry.name))
    return found


def kill_siblings_on_first_attempt(task: Task, progress=None) -> TaskResult:
    """On the first attempt at the target, SIGKILL every sibling process (the other workers and any
    progress helper process), then compute normally, reporting progress as usual."""
    if is_target(task) and _first_attempt(task):
        killed = _siblings()
        # Logged before the kills: a pool that sees a worker die may end this process too before a later line runs,
        # and the retry is no longer a first attempt (CI saw the log missing once).
        _log_attempt(task, f"killed={len(killed)}")
        for pid in killed:
            os.kill(pid, 9)
    return execute_task(task, progress)


#: How long the fault of ``fail_for_a_moment`` lasts, seconds.
FAULT_SECONDS = 1.0


def fail_for_a_moment(task: Task, progress=None) -> TaskResult:
    """The target task fails for FAULT_SECONDS after its first attempt (a disk being cleared,
    a network blip), then works."""
    if is_target(task):
        folder = marker_dir(task)
        folder.mkdir(parents=True, exist_ok=True)
        start = folder / f"{_stem(task)}.fault"
        if _first_attempt(task):
            start.write_text(repr(time.time()))
        if time.time() - float(start.read_text()) < FAULT_SECONDS:
            _log_attempt(task, "failed")
            raise RuntimeError(f"injected failure: {task.label} within {FAULT_SECONDS} s of the fault")
        _log_attempt(task, "succeeded")
    return execute_task(task, progress)
