"""Executors: in-process, local process pool and Dask give the same results; retries and failures."""

from __future__ import annotations

import dataclasses
import importlib.util
import os
import struct
import time
from pathlib import Path

import pandas as pd
import pytest

import faulty_tasks
from quicr_traffic import scenario as sio
from quicr_traffic.errors import ConfigError
from quicr_traffic.executors import (
    ATTEMPTS,
    DaskCluster,
    InProcess,
    LocalPool,
    _Pool,
    default_workers,
    interruption,
    make_executor,
)
from quicr_traffic.tasks import RunId, Task, TaskResult
from quicr_traffic.experiment import plan_tasks
from quicr_traffic.study import run_study

HAVE_DASK = importlib.util.find_spec("dask") is not None and importlib.util.find_spec("distributed") is not None
needs_dask = pytest.mark.skipif(not HAVE_DASK, reason="dask[distributed] is not installed")


def sweep(name: str = "executors") -> sio.Scenario:
    """Two algorithms x two driver counts x three seeds, 40 episodes."""
    base = dataclasses.replace(sio.builtin("traffic_50"), name=name)
    return sio.with_overrides(base, seeds=3, episodes=40, drivers=(20, 40), algorithms=("q", "quicr"))


def every_run(s: sio.Scenario) -> set[RunId]:
    return {RunId(a, n, seed) for a in s.learning.algorithms for n in s.drivers.count for seed in range(s.learning.seeds)}


def runs_of(episodes: pd.DataFrame) -> set[RunId]:
    keys = episodes[["algorithm", "drivers", "seed"]].drop_duplicates().itertuples(index=False)
    return {RunId(a, int(n), int(s)) for a, n, s in keys}


# --------------------------------------------------------------------------- choosing an executor


def test_make_executor_picks_by_arguments():
    assert isinstance(make_executor(workers=1), InProcess)
    pool = make_executor(workers=3)
    assert isinstance(pool, LocalPool) and pool.workers == 3
    dask = make_executor(scheduler="local", workers=2)
    assert isinstance(dask, DaskCluster) and dask.workers == 2 and dask.address == "local"
    assert isinstance(make_executor(scheduler="tcp://127.0.0.1:8786"), DaskCluster)
    assert default_workers() >= 1


@pytest.mark.parametrize("workers", [0, -1, True])
def test_make_executor_rejects_bad_worker_counts(workers):
    with pytest.raises(ConfigError, match="--workers"):
        make_executor(workers=workers)


@pytest.mark.parametrize("address", ["localhost:8786", "http://127.0.0.1:8786", ""])
def test_make_executor_rejects_bad_scheduler_addresses(address):
    with pytest.raises(ConfigError, match="--scheduler"):
        make_executor(scheduler=address)


def test_the_split_into_tasks_depends_on_workers_but_covers_the_same_runs():
    s = sweep()
    one, two = plan_tasks(s, workers=1), plan_tasks(s, workers=2)
    assert len(one) == 4 and len(two) == 8
    for tasks in (one, two):
        runs = [run for task in tasks for run in task.runs]
        assert len(runs) == len(set(runs)) and set(runs) == every_run(s)
        assert [t.drivers for t in tasks] == sorted((t.drivers for t in tasks), reverse=True)  # largest first


# --------------------------------------------------------------------------- the same results everywhere


@pytest.fixture(scope="module")
def in_process(tmp_path_factory):
    out = tmp_path_factory.mktemp("w1") / "out"
    return run_study(sweep(), out, workers=1, progress=False, plots=False)


def _assert_same_study(result, reference):
    assert (result.computed, result.failed) == (12, 0)
    assert runs_of(result.episodes) == every_run(sweep())
    pd.testing.assert_frame_equal(result.episodes, reference.episodes)
    pd.testing.assert_frame_equal(result.summary, reference.summary)
    for run in (reference.out / "runs").glob("*.parquet"):
        assert (result.out / "runs" / run.name).read_bytes() == run.read_bytes()
    assert (result.out / "episodes.parquet").read_bytes() == (reference.out / "episodes.parquet").read_bytes()


def test_local_pool_gives_the_in_process_results(in_process, tmp_path):
    result = run_study(sweep(), tmp_path / "out", workers=2, progress=False, plots=False)
    _assert_same_study(result, in_process)


@needs_dask
def test_dask_local_cluster_gives_the_in_process_results(in_process, tmp_path):
    result = run_study(sweep(), tmp_path / "out", workers=2, scheduler="local", progress=False, plots=False)
    _assert_same_study(result, in_process)


@needs_dask
def test_dask_reports_a_task_failing_twice(tmp_path):
    s = sweep(name=faulty_tasks.marker_name())
    s = sio.with_overrides(s, algorithms=("q", "dl"), drivers=(20,), seeds=2, episodes=10)
    result = run_study(s, tmp_path / "out", workers=2, scheduler="local", progress=False, plots=False,
                       task_fn=faulty_tasks.always_fail_for_dl, retry_delay=0.1)
    assert result.failed == 2 and result.computed == 2
    assert runs_of(result.episodes) == {RunId("q", 20, 0), RunId("q", 20, 1)}
    failures = pd.read_csv(tmp_path / "out" / "failures.csv")
    assert set(failures["run"]) == {"dl-n20-s0", "dl-n20-s1"}
    assert (failures["attempts"] == ATTEMPTS).all()
    assert failures["traceback"].str.contains("RuntimeError: injected failure").all()


# --------------------------------------------------------------------------- retry semantics, in-process


def _fake_result(task: Task) -> TaskResult:
    return TaskResult(tables={run: pd.DataFrame({"episode": [0]}) for run in task.runs},
                      files={run: b"" for run in task.runs}, provenance={}, seconds=0.0)


def _tasks(n: int) -> list[Task]:
    return [Task("", "q", 10, (seed,)) for seed in range(n)]


def test_in_process_retries_once_then_reports():
    calls: list[int] = []

    def flaky(task, progress):
        calls.append(task.seeds[0])
        if task.seeds[0] == 1 and calls.count(1) == 1:
            raise ValueError("first attempt at seed 1")
        if task.seeds[0] == 2:
            raise ValueError("seed 2 never works")
        return _fake_result(task)

    results: list[Task] = []
    outcome = InProcess(flaky, retry_delay=0.0).run(_tasks(4), lambda task, result: results.append(task), lambda n: None)
    assert calls == [0, 1, 1, 2, 2, 3]  # one retry each for seeds 1 and 2, none for the others
    assert outcome.finished == 3
    assert [t.seeds for t in results] == [(0,), (1,), (3,)]
    [(task, attempts, trace)] = outcome.failures
    assert task.seeds == (2,) and attempts == ATTEMPTS == 2
    assert "ValueError: seed 2 never works" in trace and "Traceback" in trace


def test_in_process_does_not_swallow_keyboard_interrupt():
    def interrupted(task, progress):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        InProcess(interrupted).run(_tasks(2), lambda task, result: None, lambda n: None)


def test_in_process_stops_a_run_whose_cleanup_failed_during_an_interrupt():
    """Cleanup that fails while an interrupt unwinds raises an ordinary exception; the run was
    stopped, so InProcess re-raises the interrupt itself (the CLI's 130/143) and retries nothing."""
    calls = []

    class Stop(KeyboardInterrupt):
        pass

    stop = Stop()

    def interrupted_then_cleanup_fails(task, progress):
        calls.append(task.seeds)
        try:
            raise stop
        finally:
            raise ValueError("closing a connection whose reply was cut off")

    with pytest.raises(Stop) as caught:
        InProcess(interrupted_then_cleanup_fails, retry_delay=0.0).run(_tasks(2), lambda task, result: None,
                                                                       lambda n: None)
    assert caught.value is stop
    assert calls == [(0,)]


def test_interruption_finds_the_interrupt_anywhere_in_the_chain():
    stop = KeyboardInterrupt()
    try:
        try:
            raise stop
        except KeyboardInterrupt:
            try:
                raise OSError("first cleanup")
            except OSError as exc:
                raise RuntimeError("second cleanup") from exc
    except RuntimeError as exc:
        assert interruption(exc) is stop
    assert interruption(ValueError("plain failure")) is None
    assert interruption(stop) is stop


# --------------------------------------------------------------------------- a worker process dying


def test_local_pool_survives_a_worker_dying_once(tmp_path):
    s = sio.with_overrides(sweep(name=faulty_tasks.marker_name()), drivers=(20,), seeds=4, episodes=10)
    result = run_study(s, tmp_path / "out", workers=2, progress=False, plots=False,
                       task_fn=faulty_tasks.die_on_first_attempt, retry_delay=0.1)
    assert (faulty_tasks.marker_dir_of(s.name) / "q-n20-s0.attempts").read_text().split()[0] == "died"  # it did die
    # Every run is accounted for: computed, or reported as failed ...
    assert result.computed + result.failed == len(every_run(s))
    # ... and, since only one attempt died, all of them computed.
    assert result.failed == 0 and runs_of(result.episodes) == every_run(s)


# --------------------------------------------------------------------------- faults: deaths, a killed helper, short faults


@pytest.mark.faults
def test_two_worker_deaths_fail_no_run_and_charge_only_the_running_tasks(tmp_path):
    # Six tasks on two workers; the first attempts at the two tasks holding seed 0 kill their workers.
    s = sio.with_overrides(sweep(name=faulty_tasks.marker_name()), drivers=(20,), seeds=6, episodes=10)
    tasks = plan_tasks(s, workers=2)
    assert len(tasks) == 6 and sum(0 in t.seeds for t in tasks) == 2
    result = run_study(s, tmp_path / "out", workers=2, progress=False, plots=False,
                       task_fn=faulty_tasks.die_on_first_attempt_at_seed_0, retry_delay=0.1)
    markers = faulty_tasks.marker_dir_of(s.name)
    for stem in ("q-n20-s0", "quicr-n20-s0"):
        assert (markers / f"{stem}.attempts").read_text().split()[0] == "died"
    assert result.failed == 0 and result.computed == 12
    assert runs_of(result.episodes) == every_run(s)
    assert not (tmp_path / "out" / "failures.csv").exists()


@pytest.mark.faults
def test_killing_the_other_processes_of_the_pool_fails_no_run(tmp_path):
    # The target kills every sibling: the other worker, and the progress helper if there is one.
    s = sio.with_overrides(sweep(name=faulty_tasks.marker_name()), drivers=(20,), seeds=6, episodes=10)
    result = run_study(s, tmp_path / "out", workers=2, progress=True, plots=False,
                       task_fn=faulty_tasks.kill_siblings_on_first_attempt, retry_delay=0.1)
    log = (faulty_tasks.marker_dir_of(s.name) / "q-n20-s0.attempts").read_text().split()
    assert log[0].startswith("killed=") and int(log[0].split("=")[1]) >= 1  # it did kill something
    assert result.failed == 0 and runs_of(result.episodes) == every_run(s)


@pytest.mark.faults
def test_a_progress_callback_that_raises_fails_no_run():
    def broken_progress(count: int) -> None:
        raise OSError("the terminal went away")

    def task_fn(task, progress):
        progress(5)
        return _fake_result(task)

    outcome = InProcess(task_fn, retry_delay=0.0).run(_tasks(3), lambda task, result: None, broken_progress)
    assert outcome.finished == 3 and outcome.failures == []


@pytest.mark.faults
@pytest.mark.parametrize("workers", [1, 2], ids=["in-process", "local-pool"])
def test_a_retry_waits_out_a_short_fault(workers, tmp_path):
    s = sio.with_overrides(sweep(name=faulty_tasks.marker_name()), drivers=(20,), seeds=2, episodes=10)
    result = run_study(s, tmp_path / "out", workers=workers, progress=False, plots=False,
                       task_fn=faulty_tasks.fail_for_a_moment, retry_delay=1.5 * faulty_tasks.FAULT_SECONDS)
    log = (faulty_tasks.marker_dir_of(s.name) / "q-n20-s0.attempts").read_text().split()
    assert log[::2] == ["failed", "succeeded"]
    assert result.failed == 0 and runs_of(result.episodes) == every_run(s)


@pytest.mark.faults
def test_without_a_pause_the_retry_lands_inside_the_short_fault(tmp_path):
    # The control of the test above: the injected fault is real, and an immediate retry fails.
    s = sio.with_overrides(sweep(name=faulty_tasks.marker_name()), drivers=(20,), seeds=2, episodes=10)
    result = run_study(s, tmp_path / "out", workers=1, progress=False, plots=False,
                       task_fn=faulty_tasks.fail_for_a_moment, retry_delay=0.0)
    assert result.failed == 1
    log = (faulty_tasks.marker_dir_of(s.name) / "q-n20-s0.attempts").read_text().split()
    assert log[::2] == ["failed", "failed"]


@pytest.mark.faults
def test_the_default_pause_before_a_retry_outlasts_a_two_second_fault():
    from quicr_traffic.executors import RETRY_DELAY

    assert RETRY_DELAY > 2.0
    assert make_executor(workers=2).retry_delay == make_executor(workers=1).retry_delay == RETRY_DELAY


# --------------------------------------------------------------------------- SUMO on Dask: one simulation per process


def tiny_sumo(name: str) -> sio.Scenario:
    network = Path(__file__).resolve().parents[1] / "networks" / "highway3.net.xml"
    return sio.loads(f"""
name = "{name}"
model = "sumo"
[roads]
capacity = [10, 5, 3]
weight = [1, 5, 10]
[drivers]
count = 6
[episode]
horizon = 2
[learning]
algorithms = ["quicr"]
episodes = 2
seeds = 4
[sumo]
network = "{network}"
edge = "highway"
""")


@pytest.mark.faults
@needs_dask
def test_sumo_on_a_multithreaded_dask_worker_is_refused_or_given_one_process_per_run(tmp_path):
    from dask.distributed import LocalCluster

    s = tiny_sumo("sumo-dask")
    options = {"n_workers": 1, "threads_per_worker": 2, "processes": True, "host": "127.0.0.1",
               "dashboard_address": None}
    # A plain worker with 2 threads: two SUMO runs would share one libsumo. Refused, before any run.
    with LocalCluster(**options) as cluster:
        with pytest.raises(ConfigError, match=r"runs 2 threads.*--nthreads 1 --resources sumo=1"):
            run_study(s, tmp_path / "plain", scheduler=cluster.scheduler_address, progress=False, plots=False)
    assert not list((tmp_path / "plain" / "runs").glob("*.toml"))
    # The same worker declaring the resource sumo=1: one SUMO run at a time in it, all succeed.
    with LocalCluster(**options, resources={"sumo": 1}) as cluster:
        result = run_study(s, tmp_path / "declared", scheduler=cluster.scheduler_address, progress=False,
                           plots=False)
    assert (result.computed, result.failed) == (4, 0)
    assert len(result.episodes) == 4 * 2 and (result.episodes["model"] == "sumo").all()



def _sleep_then_answer(seconds: float) -> float:
    time.sleep(seconds)
    return seconds


def test_abandoning_a_pool_whose_result_reader_waits_on_half_a_message_does_not_hang():
    # A worker killed halfway through sending its result leaves concurrent.futures'
    # manager thread in recv(), waiting for the rest of the message; the interpreter joins
    # that thread at exit, so the command printed "terminated" and then hung (a CI run did).
    pool = _Pool(1)
    future = pool.executor.submit(_sleep_then_answer, 60.0)
    manager = pool.executor._executor_manager_thread  # started by the first submit
    # The first bytes of a 1,000-byte message, as a killed worker would leave them.
    os.write(pool.executor._result_queue._writer.fileno(), struct.pack("!i", 1000) + b"x" * 10)
    time.sleep(0.5)
    assert manager.is_alive()  # now blocked in recv()
    pool.abandon()
    manager.join(timeout=20)
    assert not manager.is_alive(), "the manager thread still waits for the rest of the message"
    assert future.done()


def test_a_worker_drops_only_the_record_of_a_result_transfer_on_a_closed_comm():
    # A stop that lands mid-transfer closes the client's comm; the worker's "failed during get data" traceback on
    # it followed the CLI's one line on SIGTERM. Any other record, or that message on another error, is kept.
    import logging

    pytest.importorskip("dask.distributed")
    from distributed.comm.core import CommClosedError

    from quicr_traffic.executors import _abandoned_transfer

    def record(message: str, exc: BaseException | None) -> logging.LogRecord:
        info = (type(exc), exc, None) if exc is not None else None
        return logging.LogRecord("distributed.worker", logging.ERROR, __file__, 1, message, (), info)

    closed = CommClosedError("in <TCP (closed)>: Stream is closed")
    assert _abandoned_transfer(record("failed during get data with tcp://127.0.0.1:1 -> None", closed)) is False
    assert _abandoned_transfer(record("failed during get data with tcp://127.0.0.1:1 -> None", OSError("disk"))) is True
    assert _abandoned_transfer(record("Compute Failed", closed)) is True
    assert _abandoned_transfer(record("failed during get data", None)) is True
