"""Executors: in-process, local process pool and Dask give the same results; retries and failures."""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path

import pandas as pd
import pytest

import faulty_tasks
from quicr_traffic import scenario as sio
from quicr_traffic.errors import ConfigError
from quicr_traffic.executors import ATTEMPTS, DaskCluster, InProcess, LocalPool, default_workers, make_executor
from quicr_traffic.experiment import RunId, Task, TaskResult, plan_tasks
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
    for run in (reference.out / "runs").glob("*.csv"):
        assert (result.out / "runs" / run.name).read_bytes() == run.read_bytes()
    assert (result.out / "episodes.csv").read_bytes() == (reference.out / "episodes.csv").read_bytes()


def test_local_pool_gives_the_in_process_results(in_process, tmp_path):
    result = run_study(sweep(), tmp_path / "out", workers=2, progress=False, plots=False)
    _assert_same_study(result, in_process)


@needs_dask
def test_dask_local_cluster_gives_the_in_process_results(in_process, tmp_path):
    result = run_study(sweep(), tmp_path / "out", workers=2, scheduler="local", progress=False, plots=False)
    _assert_same_study(result, in_process)


@needs_dask
def test_dask_reports_a_task_failing_twice(tmp_path):
    s = sweep(name=str(tmp_path / "markers"))
    s = sio.with_overrides(s, algorithms=("q", "dl"), drivers=(20,), seeds=2, episodes=10)
    result = run_study(s, tmp_path / "out", workers=2, scheduler="local", progress=False, plots=False,
                       task_fn=faulty_tasks.always_fail_for_dl)
    assert result.failed == 2 and result.computed == 2
    assert runs_of(result.episodes) == {RunId("q", 20, 0), RunId("q", 20, 1)}
    failures = pd.read_csv(tmp_path / "out" / "failures.csv")
    assert set(failures["run"]) == {"dl-n20-s0", "dl-n20-s1"}
    assert (failures["attempts"] == ATTEMPTS).all()
    assert failures["traceback"].str.contains("RuntimeError: injected failure").all()


# --------------------------------------------------------------------------- retry semantics, in-process


def _fake_result(task: Task) -> TaskResult:
    return TaskResult(tables={run: pd.DataFrame({"episode": [0]}) for run in task.runs},
                      csv={run: "episode\n0\n" for run in task.runs}, provenance={}, seconds=0.0)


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
    outcome = InProcess(flaky).run(_tasks(4), lambda task, result: results.append(task), lambda n: None)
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


# --------------------------------------------------------------------------- a worker process dying


def test_local_pool_survives_a_worker_dying_once(tmp_path):
    s = sio.with_overrides(sweep(name=str(tmp_path / "markers")), drivers=(20,), seeds=4, episodes=10)
    result = run_study(s, tmp_path / "out", workers=2, progress=False, plots=False,
                       task_fn=faulty_tasks.die_on_first_attempt)
    assert (Path(s.name) / "q-n20-s0.attempts").read_text().split()[0] == "died"  # it did die
    # Every run is accounted for: computed, or reported as failed ...
    assert result.computed + result.failed == len(every_run(s))
    # ... and, since only one attempt died, all of them computed.
    assert result.failed == 0 and runs_of(result.episodes) == every_run(s)
