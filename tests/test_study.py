"""run_study, the library form of ``quicr-traffic run``: results, resuming, refusing, failures, progress."""

from __future__ import annotations

import dataclasses
import os
import stat
import sys
from pathlib import Path

import pandas as pd
import pytest

import faulty_tasks
from quicr_traffic import scenario as sio
from quicr_traffic.errors import ScenarioError
from quicr_traffic.tasks import RunId
from quicr_traffic.progress import Progress
from quicr_traffic.results import ResultStore, read_results
from quicr_traffic.study import run_study


def tiny(name: str = "tiny", **overrides) -> sio.Scenario:
    """traffic_50 with a tiny budget: q and dl, 20 drivers, 3 seeds, 20 episodes."""
    base = dataclasses.replace(sio.builtin("traffic_50"), name=name)
    values = {"seeds": 3, "episodes": 20, "drivers": (20,), "algorithms": ("q", "dl")} | overrides
    return sio.with_overrides(base, **values)


def runs_of(episodes: pd.DataFrame) -> set[RunId]:
    keys = episodes[["algorithm", "drivers", "seed"]].drop_duplicates().itertuples(index=False)
    return {RunId(a, int(n), int(s)) for a, n, s in keys}


def all_runs(s: sio.Scenario) -> set[RunId]:
    return {RunId(a, n, seed) for a in s.learning.algorithms for n in s.drivers.count for seed in range(s.learning.seeds)}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The tiny scenario computed in-process with the real task function: the expected numbers."""
    out = tmp_path_factory.mktemp("reference") / "out"
    result = run_study(tiny(), out, workers=1, progress=False, plots=False)
    return result


def test_run_study_result_and_files(reference):
    s = tiny()
    result = reference
    assert (result.computed, result.skipped, result.failed) == (6, 0, 0)
    assert result.seconds > 0
    assert runs_of(result.episodes) == all_runs(s)
    assert len(result.episodes) == 6 * 20
    on_disk, summary = read_results(result.out)
    pd.testing.assert_frame_equal(on_disk, result.episodes)
    pd.testing.assert_frame_equal(summary, result.summary)
    assert list(result.summary["algorithm"]) == ["dl", "q"]
    assert sio.load(result.out / "config.toml") == s
    assert not (result.out / "learning_curves.png").exists()  # plots=False
    assert not (result.out / "failures.csv").exists()


def test_results_files_get_ordinary_permissions(reference):
    # mkstemp makes 0600 files; written results must follow the umask like any other file.
    mask = os.umask(0)
    os.umask(mask)
    expected = 0o666 & ~mask
    for path in [reference.out / "config.toml", reference.out / "episodes.parquet", reference.out / "summary.csv",
                 *(reference.out / "runs").iterdir()]:
        assert stat.S_IMODE(path.stat().st_mode) == expected, path


def test_rerun_skips_and_changes_nothing(reference, tmp_path):
    s = tiny()
    out = tmp_path / "out"
    first = run_study(s, out, workers=1, progress=False, plots=False)
    pd.testing.assert_frame_equal(first.episodes, reference.episodes)  # same scenario, same bits
    mtimes = {p.name: p.stat().st_mtime_ns for p in (out / "runs").iterdir()}
    again = run_study(s, out, workers=1, progress=False, plots=False)
    assert (again.computed, again.skipped, again.failed) == (0, 6, 0)
    assert {p.name: p.stat().st_mtime_ns for p in (out / "runs").iterdir()} == mtimes
    pd.testing.assert_frame_equal(again.episodes, first.episodes)


def test_partial_directory_computes_only_the_missing_runs(reference, tmp_path):
    s = tiny()
    out = tmp_path / "out"
    run_study(s, out, workers=1, progress=False, plots=False)
    (out / "runs" / "q-n20-s1.toml").unlink()  # provenance marks completion: without it the run is pending
    (out / "runs" / "dl-n20-s2.parquet").unlink()
    assert ResultStore(out, s).pending() == {RunId("q", 20, 1), RunId("dl", 20, 2)}
    result = run_study(s, out, workers=1, progress=False, plots=False)
    assert (result.computed, result.skipped) == (2, 4)
    pd.testing.assert_frame_equal(result.episodes, reference.episodes)


def test_a_different_scenario_is_refused_unless_forced(tmp_path):
    out = tmp_path / "out"
    run_study(tiny(), out, workers=1, progress=False)
    assert (out / "learning_curves.png").exists()
    other = tiny(seeds=1, algorithms=("q",))
    with pytest.raises(ScenarioError, match="different scenario"):
        run_study(other, out, workers=1, progress=False)
    assert len(list((out / "runs").glob("*.toml"))) == 6  # untouched

    result = run_study(other, out, workers=1, progress=False, plots=False, force=True)
    assert (result.computed, result.skipped) == (1, 0)
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["q-n20-s0.parquet", "q-n20-s0.toml"]
    assert not (out / "learning_curves.png").exists()  # the old figure went with the old results
    assert sio.load(out / "config.toml") == other


# --------------------------------------------------------------------------- failures (through run_study)


def marked(tmp_path: Path, **overrides) -> sio.Scenario:
    """The tiny scenario named after a marker directory (see faulty_tasks)."""
    return tiny(name=faulty_tasks.marker_name(), **overrides)


def attempts_log(s: sio.Scenario, stem: str) -> list[str]:
    return [line.split()[0] for line in (faulty_tasks.marker_dir_of(s.name) / f"{stem}.attempts").read_text().splitlines()]


@pytest.mark.parametrize("workers", [1, 2], ids=["in-process", "local-pool"])
def test_a_task_failing_once_is_retried(workers, tmp_path, reference):
    s = marked(tmp_path)
    result = run_study(s, tmp_path / "out", workers=workers, progress=False, plots=False,
                       task_fn=faulty_tasks.fail_first_attempt, retry_delay=0.1)
    # The first attempt really failed, and the retry succeeded.
    assert attempts_log(s, "q-n20-s0") == ["failed", "succeeded"]
    assert (result.computed, result.failed) == (6, 0)
    assert not (tmp_path / "out" / "failures.csv").exists()
    assert runs_of(result.episodes) == all_runs(s)
    # A retried task gives the same numbers (only the name, hence the digest, differs).
    pd.testing.assert_frame_equal(result.episodes, reference.episodes)


@pytest.mark.parametrize("workers", [1, 2], ids=["in-process", "local-pool"])
def test_a_task_failing_twice_is_reported_and_the_others_complete(workers, tmp_path, reference):
    s = marked(tmp_path)
    out = tmp_path / "out"
    result = run_study(s, out, workers=workers, progress=False, plots=True, task_fn=faulty_tasks.always_fail_for_dl, retry_delay=0.1)
    dl_runs = {RunId("dl", 20, seed) for seed in range(3)}
    assert result.failed == len(dl_runs) == 3
    assert result.computed == 3
    assert runs_of(result.episodes) == all_runs(s) - dl_runs
    pd.testing.assert_frame_equal(
        result.episodes, reference.episodes[reference.episodes["algorithm"] == "q"].reset_index(drop=True)
    )
    assert (out / "learning_curves.png").exists()  # the finished runs are still plotted

    failures = pd.read_csv(out / "failures.csv")
    assert set(failures["run"]) == {r.stem for r in dl_runs}
    assert set(zip(failures["algorithm"], failures["drivers"], failures["seed"])) == {
        (r.algorithm, r.drivers, r.seed) for r in dl_runs
    }
    assert (failures["attempts"] == 2).all()
    assert failures["error"].str.startswith("RuntimeError: injected failure: dl n=20").all()
    assert failures["traceback"].str.contains("Traceback").all()
    assert failures["traceback"].str.contains("always_fail_for_dl").all()
    assert (failures["scenario"] == sio.to_toml(s)).all()
    assert sio.loads(failures["scenario"].iloc[0]) == s

    # Rerunning with the real task function computes just the failed runs, and failures.csv goes away.
    again = run_study(s, out, workers=1, progress=False, plots=False)
    assert (again.computed, again.skipped, again.failed) == (3, 3, 0)
    assert not (out / "failures.csv").exists()
    assert runs_of(again.episodes) == all_runs(s)
    pd.testing.assert_frame_equal(again.episodes, reference.episodes)


def test_every_task_failing(tmp_path):
    s = marked(tmp_path)
    out = tmp_path / "out"
    result = run_study(s, out, workers=1, progress=False, task_fn=faulty_tasks.always_fail, retry_delay=0.1)
    assert (result.computed, result.failed) == (0, 6)
    assert result.episodes.empty and result.summary.empty
    assert len(pd.read_csv(out / "failures.csv")) == 6
    assert not list(out.glob("*.png"))


# --------------------------------------------------------------------------- progress


def test_progress_is_silent_when_stderr_is_not_a_terminal(capsys):
    assert not sys.stderr.isatty()
    with Progress(total=100, runs=2, label="x") as bar:
        assert not bar.enabled
        bar.advance(50)
        bar.runs_done(1)
    assert capsys.readouterr().err == ""


def test_progress_draws_a_bar_when_asked(capsys):
    with Progress(total=100, runs=2, label="demo", enabled=True) as bar:
        bar.advance(100)
        bar.runs_done(2)
    err = capsys.readouterr().err
    assert "demo" in err and "runs 2/2" in err and "100/100" in err


def test_run_study_is_silent_by_default_off_a_terminal(tmp_path, capsys):
    run_study(tiny(seeds=1, algorithms=("q",)), tmp_path / "out", workers=1, plots=False)
    captured = capsys.readouterr()
    assert captured.err == "" and captured.out == ""


# --------------------------------------------------------------------------- memory, estimated up front


# The peak from VmHWM, not ru_maxrss: Linux carries ru_maxrss over from the forking parent
# (here a pytest that may have grown past the task's own peak) across execve.
MEASURE_TASK = """
import sys
from pathlib import Path
from quicr_traffic import scenario as sio
from quicr_traffic.experiment import execute_task, plan_tasks
s = sio.loads(sys.stdin.read())
execute_task(plan_tasks(s, workers=1)[0])
status = Path("/proc/self/status").read_text()
print(int(next(line for line in status.splitlines() if line.startswith("VmHWM:")).split()[1]) * 1024)
"""


@pytest.mark.faults
@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads the peak from /proc (Linux)")
@pytest.mark.parametrize("drivers", [50, 3000])
def test_the_memory_estimate_of_a_task_bounds_what_it_really_takes(drivers):
    import subprocess

    from quicr_traffic.experiment import estimate_memory

    s = tiny(drivers=(drivers,), seeds=2, episodes=40, algorithms=("quicr",))
    env = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[1])
    proc = subprocess.run([sys.executable, "-c", MEASURE_TASK], input=sio.to_toml(s), capture_output=True,
                          text=True, env=env, timeout=300, check=True)
    peak = int(proc.stdout.split()[-1])
    estimate = estimate_memory(s, workers=1)
    assert peak <= estimate.per_worker, (peak, estimate)
    assert estimate.per_worker < 4 * peak  # an upper bound, but not a useless one


@pytest.mark.faults
def test_a_study_larger_than_the_machine_is_refused_before_the_folder_exists(tmp_path):
    from quicr_traffic.errors import ConfigError
    from quicr_traffic.study import check_memory, machine_memory

    with pytest.raises(ConfigError, match=r"needs about .* GB of memory .* more than 75% of this machine's"):
        run_study(tiny(seeds=100_000_000), tmp_path / "out", workers=2, progress=False)
    assert not (tmp_path / "out").exists()
    assert machine_memory() > 0
    check_memory(tiny(), workers=2)  # a small study passes


def test_the_already_finished_notice_comes_before_any_run(tmp_path) -> None:
    # With --workers 1 the runs execute in-process; the notice must be out before them
    # (and so before the progress bar they drive), not after the study.
    from quicr_traffic import scenario as sio
    from quicr_traffic.experiment import execute_task
    from quicr_traffic.study import run_study

    s = sio.with_overrides(sio.builtin("traffic_50"), seeds=2, episodes=5, drivers=(6,), algorithms=("q",))
    run_study(s, tmp_path / "out", workers=1, progress=False, plots=False)
    for path in (tmp_path / "out" / "runs").glob("q-n6-s1.*"):
        path.unlink()  # one run left to do
    events: list[str] = []

    def task_fn(task, progress=None):
        events.append(f"task {task.algorithm}")
        return execute_task(task, progress)

    run_study(s, tmp_path / "out", workers=1, progress=False, plots=False, task_fn=task_fn, notice=events.append)
    assert events == [f"1 run already finished in {tmp_path / 'out'}, not recomputed", "task q"]


def test_a_finished_study_extends_with_more_seeds_and_episodes_without_force(tmp_path) -> None:
    from quicr_traffic import scenario as sio
    from quicr_traffic.tables import training_rows
    from quicr_traffic.study import run_study

    out = tmp_path / "out"
    base = sio.with_overrides(sio.builtin("traffic_50"), seeds=2, episodes=40, drivers=(8,), algorithms=("q", "quicr"))
    first = run_study(base, out, workers=1, progress=False, plots=False)
    # More seeds: the four finished runs are reused, two per algorithm are added.
    notices: list[str] = []
    wider = run_study(sio.with_overrides(base, seeds=4), out, workers=1, progress=False, plots=False,
                      notice=notices.append)
    assert (wider.skipped, wider.computed) == (4, 4)
    assert notices == [f"4 runs already finished in {out}, not recomputed"]
    old = first.episodes.sort_values(["algorithm", "seed", "episode"]).reset_index(drop=True)
    kept = wider.episodes[wider.episodes["seed"] < 2].sort_values(["algorithm", "seed", "episode"]).reset_index(drop=True)
    pd.testing.assert_frame_equal(kept, old)
    # More episodes: every run is recomputed, saying why, and its first 40 episodes are the old ones bit for bit.
    notices.clear()
    longer = run_study(sio.with_overrides(base, seeds=4, episodes=70), out, workers=1, progress=False, plots=False,
                       notice=notices.append)
    assert longer.computed == 8 and len(notices) == 8
    assert all("now makes 70 per run; recomputing it" in line for line in notices)
    prefix = training_rows(longer.episodes)
    prefix = prefix[(prefix["seed"] < 2) & (prefix["episode"] < 40)].sort_values(["algorithm", "seed", "episode"])
    pd.testing.assert_frame_equal(prefix.reset_index(drop=True), old)
    # Fewer seeds again: the table holds only the scenario's runs, the others stay on disk.
    back = run_study(sio.with_overrides(base, seeds=3, episodes=70), out, workers=1, progress=False, plots=False)
    assert back.computed == 0 and sorted(back.episodes["seed"].unique()) == [0, 1, 2]
    # A different study is still refused without --force.
    with pytest.raises(ScenarioError, match="different scenario"):
        run_study(sio.with_overrides(base, drivers=(9,)), out, workers=1, progress=False, plots=False)


def test_no_plots_removes_figures_the_new_runs_made_stale(tmp_path) -> None:
    from quicr_traffic import scenario as sio
    from quicr_traffic.plots import standard_figures
    from quicr_traffic.study import run_study

    out = tmp_path / "out"
    s = sio.with_overrides(sio.builtin("traffic_50"), seeds=1, episodes=10, drivers=(6,), algorithms=("q",))
    first = run_study(s, out, workers=1, progress=False)
    standard_figures(first.episodes, first.summary, out, svg=True)
    assert (out / "learning_curves.svg").is_file()
    # Nothing computed: the figures still show the tables, and stay.
    run_study(s, out, workers=1, progress=False, plots=False)
    assert (out / "learning_curves.png").is_file() and (out / "learning_curves.svg").is_file()
    # More seeds computed without plots: the old figures go, SVGs too.
    run_study(sio.with_overrides(s, seeds=2), out, workers=1, progress=False, plots=False)
    assert not (out / "learning_curves.png").exists() and not (out / "learning_curves.svg").exists()
    # --force --no-plots clears them as well.
    standard_figures(first.episodes, first.summary, out, svg=True)
    run_study(sio.with_overrides(s, drivers=(7,)), out, workers=1, progress=False, plots=False, force=True)
    assert not list(out.glob("*.svg")) and not list(out.glob("*.png"))


def test_fewer_episodes_than_the_finished_runs_is_refused_without_force(tmp_path) -> None:
    # More episodes extend a folder (the first ones are the old ones bit for bit); fewer would
    # recompute its runs shorter and drop the longer study from its tables, so it is a new study.
    from quicr_traffic.errors import ScenarioError
    from quicr_traffic.study import run_study

    out = tmp_path / "out"
    long = sio.with_overrides(sio.builtin("traffic_50"), seeds=2, episodes=60, drivers=(8,), algorithms=("quicr",))
    run_study(long, out, workers=1, progress=False, plots=False)
    before = sorted((out / "runs").glob("*.parquet"))
    shorter = sio.with_overrides(long, episodes=20)
    with pytest.raises(ScenarioError, match=r"holds 2 finished runs of up to 60 rows; this study makes 20 .*--force"):
        run_study(shorter, out, workers=1, progress=False, plots=False)
    assert sorted((out / "runs").glob("*.parquet")) == before
    forced = run_study(shorter, out, workers=1, progress=False, plots=False, force=True)
    assert forced.computed == 2 and int(forced.episodes["episode"].max()) == 19
