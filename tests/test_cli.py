"""CLI smoke runs of ``quicr-traffic`` through ``subprocess``, with tiny budgets.

Each run is ``python -m quicr_traffic.cli ...`` in a temporary directory with
PYTHONPATH at the repository root, so the subprocess imports this checkout.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from quicr_traffic import scenario as sio
from quicr_traffic.tables import EPISODE_COLUMNS

REPO = Path(__file__).resolve().parents[1]
TINY = ["--seeds", "2", "--episodes", "30", "--algorithms", "q,quicr", "--workers", "1"]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def cli_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO)
    env.pop("PYTHONWARNINGS", None)
    return env


def cli(*args, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    """Run ``quicr-traffic ARGS`` in ``cwd``; returns the finished process (text output)."""
    return subprocess.run(
        [sys.executable, "-m", "quicr_traffic.cli", *map(str, args)],
        cwd=cwd, env=cli_env(), capture_output=True, text=True, timeout=timeout,
    )


def assert_ok(proc: subprocess.CompletedProcess) -> None:
    assert proc.returncode == 0, f"exit {proc.returncode}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    assert "Traceback" not in proc.stderr


def assert_user_error(proc: subprocess.CompletedProcess, *needles: str) -> str:
    """Exit 2, one ``quicr-traffic: error:`` line on stderr naming every needle, no traceback."""
    assert proc.returncode == 2, f"exit {proc.returncode}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    line = lines[0]
    assert line.startswith("quicr-traffic: error: "), line
    for needle in needles:
        assert needle in line, f"{needle!r} not in {line!r}"
    assert proc.stdout == ""
    return line


def no_progress_bar(stderr: str) -> bool:
    """True when ``stderr`` shows no trace of a tqdm bar."""
    return "\r" not in stderr and "ep/s" not in stderr and "%|" not in stderr and "runs 0/" not in stderr


def run_mtimes(out: Path) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in sorted((out / "runs").iterdir())}


def config_body(path: Path) -> str:
    """config.toml without its comment header (which names the directory)."""
    return "".join(line for line in path.read_text().splitlines(keepends=True) if not line.startswith("#"))


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """One tiny run of the default scenario: ``run traffic_50 --seeds 2 --episodes 30 --algorithms q,quicr``."""
    cwd = tmp_path_factory.mktemp("smoke")
    proc = cli("run", "traffic_50", "--out", "A", *TINY, cwd=cwd)
    assert_ok(proc)
    return cwd, cwd / "A", proc


def copy_of(out: Path, tmp_path: Path) -> Path:
    """A private copy of a results directory (mtimes kept) for tests that change it."""
    dest = tmp_path / out.name
    shutil.copytree(out, dest)
    return dest


# --------------------------------------------------------------------------- B: bad input


def _write(tmp_path: Path, name: str, text: str) -> str:
    (tmp_path / name).write_text(text, encoding="utf-8")
    return name


BAD_FILES = {
    "malformed": ("[learning\nepisodes = 30\n", ["malformed TOML", "line 1"]),
    "unknown_key": ("[roads]\ncapacty = [1, 2]\n", ["[roads].capacty"]),
    "unknown_top_key": ('name = "x"\nepisodes = 30\n', ["'episodes'"]),
    "wrong_type": ('[learning]\nepisodes = "ten"\n', ["[learning].episodes", "'ten'"]),
    "capacity_not_positive": ("[roads]\ncapacity = [10, 0, 5]\nweight = [1, 1, 1]\n", ["[roads].capacity", "> 0"]),
    "length_mismatch": ("[roads]\ncapacity = [10, 20, 30]\nweight = [1, 2]\n", ["[roads].weight", "[roads].capacity"]),
    "unknown_algorithm": ('[learning]\nalgorithms = ["q", "sarsa"]\n', ["[learning].algorithms", "'sarsa'"]),
    "episodes_zero": ("[learning]\nepisodes = 0\n", ["[learning].episodes", "got 0"]),
    "unknown_rule": ('[learning]\nrule = "td"\n', ["[learning].rule", "'td'"]),
    "lambda_out_of_range": ('[learning]\nrule = "q_lambda"\nlambda = 2\n', ["[learning].lambda", "[0, 1]"]),
}


@pytest.mark.parametrize("case", BAD_FILES, ids=list(BAD_FILES))
def test_bad_scenario_file_is_one_line_exit_2(case, tmp_path):
    text, needles = BAD_FILES[case]
    name = _write(tmp_path, f"{case}.toml", text)
    proc = cli("run", name, "--out", "out", cwd=tmp_path)
    assert_user_error(proc, f"{case}.toml", *needles)
    assert not (tmp_path / "out").exists()


def test_missing_scenario_file(tmp_path):
    proc = cli("run", "nope.toml", "--out", "out", cwd=tmp_path)
    assert_user_error(proc, "nope.toml", "not found")
    assert not (tmp_path / "out").exists()


def test_unknown_builtin_name_lists_the_builtins(tmp_path):
    proc = cli("run", "traffic_51", "--out", "out", cwd=tmp_path)
    assert_user_error(proc, "'traffic_51'", "traffic_50", "traffic_scaling")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("args", "needle"),
    [(["--seeds", "0"], "--seeds"), (["--episodes", "-3"], "--episodes"), (["--workers", "0"], "--workers"),
     (["--drivers", "20,x"], "--drivers"), (["--episodes", "many"], "--episodes"),
     (["--drivers", "50,,60"], "no empty item"), (["--drivers", ","], "no empty item"),
     (["--algorithms", "q,,quicr"], "no empty item")],
)
def test_bad_numeric_override_is_an_argparse_error(args, needle, tmp_path):
    proc = cli("run", *args, "--out", "out", cwd=tmp_path)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert needle in proc.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("args", "needles"),
    [(["--algorithms", "q,sarsa"], ["command-line override", "[learning].algorithms", "'sarsa'"]),
     (["--drivers", "20,20"], ["command-line override", "[drivers].count"]),
     (["--scheduler", "example.org:8786"], ["--scheduler", "example.org:8786"])],
)
def test_bad_override_value_is_one_line_exit_2(args, needles, tmp_path):
    proc = cli("run", *args, "--out", "out", cwd=tmp_path)
    assert_user_error(proc, *needles)
    assert not (tmp_path / "out").exists()


def test_out_that_is_not_a_results_directory_is_refused(tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "thesis.tex").write_text("precious")
    proc = cli("run", *TINY, "--out", "out", cwd=tmp_path)
    assert_user_error(proc, "out", "not a quicr-traffic results directory")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["thesis.tex"]


@pytest.mark.parametrize("command", ["plot", "analyze", "export"])
def test_a_results_folder_that_does_not_exist_or_is_a_file_is_named_as_such(command, tmp_path):
    assert_user_error(cli(command, "nowhere", cwd=tmp_path), f"{command}: nowhere: no such folder")
    (tmp_path / "notes.txt").write_text("mine\n")
    assert_user_error(cli(command, "notes.txt", cwd=tmp_path), f"{command}: notes.txt: not a folder")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


@pytest.mark.parametrize("scenario", ["sumo_ring", "traffic_50"])
@pytest.mark.parametrize("flag", ["--uniform", "--near"])
def test_calibrate_refuses_uniform_and_near_without_neighbours(scenario, flag, tmp_path):
    # Before, the flag was ignored and the whole per-lane calibration of sumo_ring started.
    proc = cli("calibrate", scenario, flag, "5", "--out", "cal3", cwd=tmp_path, timeout=60)
    assert_user_error(proc, f"{flag}: only with --neighbours")
    assert list(tmp_path.iterdir()) == []


def test_plot_of_a_directory_without_finished_runs(tmp_path):
    import faulty_tasks
    from quicr_traffic.study import run_study

    s = sio.with_overrides(sio.builtin("traffic_50"), seeds=1, episodes=5, algorithms=("q",))
    result = run_study(s, tmp_path / "out", workers=1, progress=False, task_fn=faulty_tasks.always_fail, retry_delay=0.1)
    assert result.failed == 1 and result.episodes.empty
    proc = cli("plot", "out", cwd=tmp_path)
    assert_user_error(proc, "out", "no runs")


def test_failed_runs_exit_1_and_point_to_failures_csv(tmp_path, monkeypatch, capsys):
    # In-process: a subprocess cannot take an injected task function.
    import functools

    import faulty_tasks
    from quicr_traffic import cli as cli_module
    from quicr_traffic import study

    monkeypatch.setattr(study, "run_study", functools.partial(study.run_study, task_fn=faulty_tasks.always_fail_for_dl, retry_delay=0.1))
    monkeypatch.chdir(tmp_path)
    code = cli_module.main(["run", "--seeds", "1", "--episodes", "10", "--algorithms", "q,dl", "--workers", "1",
                            "--out", "out", "--no-plots"])
    captured = capsys.readouterr()
    assert code == 1
    assert captured.err.strip() == f"quicr-traffic: 1 run failed twice; see {Path('out') / 'failures.csv'}"
    assert [line.split()[1] for line in captured.out.splitlines() if line.startswith("abstract")] == ["q"]
    assert list(pd.read_csv(tmp_path / "out" / "failures.csv")["run"]) == ["dl-n50-s0"]


# --------------------------------------------------------------------------- C: smoke run


def test_run_writes_every_file(smoke):
    _, out, proc = smoke
    assert (out / "config.toml").is_file()
    assert (out / "episodes.parquet").is_file() and (out / "summary.csv").is_file()
    assert (out / "learning_curves.png").read_bytes()[:8] == PNG_MAGIC
    assert not (out / "scaling.png").exists()  # one driver count: no scaling figure
    assert not (out / "failures.csv").exists()
    stems = {f"{a}-n50-s{s}" for a in ("q", "quicr") for s in (0, 1)}
    assert {p.name for p in (out / "runs").iterdir()} == {f"{stem}{ext}" for stem in stems for ext in (".parquet", ".toml")}
    meta = tomllib.loads((out / "runs" / "q-n50-s1.toml").read_text())
    assert (meta["algorithm"], meta["drivers"], meta["seed"]) == ("q", 50, 1)
    assert meta["scenario_digest"] == sio.load(out / "config.toml").run_digest()
    assert sio.loads(meta["scenario"]) == sio.load(out / "config.toml")
    assert "(4 runs computed" in proc.stdout


def test_summary_table_is_printed(smoke):
    _, _, proc = smoke
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("final performance")
    rows = [line.split() for line in lines if line.startswith("abstract")]
    assert [row[1] for row in rows] == ["q", "quicr"]
    for row in rows:
        assert row[2] == "50" and row[3] == "2"
        assert 0.0 < float(row[4]) <= 1.0


def test_no_progress_bar_when_stderr_is_not_a_terminal(smoke):
    _, _, proc = smoke
    assert no_progress_bar(proc.stderr)
    assert proc.stderr.strip() == ""


def test_export_and_run_csv_write_the_episode_table_as_csv(smoke, tmp_path):
    cwd, out, _ = smoke
    out = copy_of(out, tmp_path)
    proc = cli("export", out, cwd=tmp_path)
    assert_ok(proc)
    assert proc.stdout.strip() == str(out / "episodes.csv")
    exported = (out / "episodes.csv").read_text()
    assert exported == pd.read_parquet(out / "episodes.parquet").to_csv(index=False)
    assert_ok(cli("run", "traffic_50", *TINY, "--out", tmp_path / "with-csv", "--no-plots", "--csv", cwd=tmp_path))
    assert (tmp_path / "with-csv" / "episodes.csv").read_text() == exported
    (tmp_path / "empty").mkdir()
    assert_user_error(cli("export", "empty", cwd=tmp_path), "not a quicr-traffic results directory")


def test_episodes_table(smoke):
    _, out, _ = smoke
    episodes = pd.read_parquet(out / "episodes.parquet")
    assert list(episodes.columns[: len(EPISODE_COLUMNS)]) == list(EPISODE_COLUMNS)
    assert list(episodes.columns[len(EPISODE_COLUMNS):]) == [f"k_{j}" for j in range(9)]
    assert len(episodes) == 2 * 2 * 30
    sizes = episodes.groupby(["algorithm", "drivers", "seed"]).size()
    assert sizes.to_dict() == {(a, 50, s): 30 for a in ("q", "quicr") for s in (0, 1)}
    assert (episodes.groupby(["algorithm", "seed"])["episode"].apply(list) == [list(range(30))] * 4).all()
    assert (episodes["model"] == "abstract").all()
    np.testing.assert_allclose(episodes["performance"], episodes["global_reward"] / episodes["optimum"], rtol=1e-12)
    assert episodes["optimum"].nunique() == 1 and episodes["optimum"].iloc[0] > 0
    assert (episodes["global_reward"] <= episodes["optimum"] * (1 + 1e-9)).all()
    k = episodes[[f"k_{j}" for j in range(9)]].to_numpy()
    assert (k >= 0).all() and (k.sum(axis=1) == 50).all()

    summary = pd.read_csv(out / "summary.csv")
    assert list(summary["algorithm"]) == ["q", "quicr"]
    assert (summary["seeds"] == 2).all() and (summary["episodes"] == 30).all()
    # Final performance = per-seed mean over the last 10 % (3 episodes), then mean over seeds.
    for _, row in summary.iterrows():
        last = episodes[(episodes["algorithm"] == row["algorithm"]) & (episodes["episode"] >= 27)]
        assert row["final_performance_mean"] == pytest.approx(last.groupby("seed")["performance"].mean().mean())


def test_plot_regenerates_the_figure_from_the_tables(smoke, tmp_path):
    _, out, _ = smoke
    out = copy_of(out, tmp_path)
    (out / "learning_curves.png").unlink()
    proc = cli("plot", out, cwd=tmp_path)
    assert_ok(proc)
    assert proc.stdout.split() == [str(out / "learning_curves.png")]
    assert (out / "learning_curves.png").read_bytes()[:8] == PNG_MAGIC

    # The tables alone are enough: without runs/ (and config.toml), with --svg.
    shutil.rmtree(out / "runs")
    (out / "config.toml").unlink()
    (out / "learning_curves.png").unlink()
    proc = cli("plot", out, "--svg", cwd=tmp_path)
    assert_ok(proc)
    assert (out / "learning_curves.png").read_bytes()[:8] == PNG_MAGIC
    assert "<svg" in (out / "learning_curves.svg").read_text()[:1000]


def test_scenarios_lists_the_builtins(tmp_path):
    proc = cli("scenarios", cwd=tmp_path)
    assert_ok(proc)
    header, *rows = proc.stdout.splitlines()
    assert header.split() == ["name", "model", "kind", "drivers", "description"]
    listed = {line.split()[0]: line for line in rows}
    assert set(listed) == {p.stem for p in sio.builtin_paths()}
    assert listed["traffic_scaling"].split()[3] == "40,100,200,300,400,500"
    assert "sumo" in listed["sumo_highway"].split()[1]
    # The description is the file's first comment line.
    assert listed["traffic_50"].endswith("Seed paper Fig. 8: 50 drivers, 9 roads, 8 decision steps, reward only at the last step.")


def test_scale_capacity_is_announced_when_it_rescales_the_users_capacities(tmp_path):
    own = tmp_path / "own.toml"
    own.write_text('name = "own"\n[roads]\ncapacity = [5, 10]\nweight = [1, 2]\n[drivers]\ncount = 20\n')
    run = ["--seeds", "1", "--episodes", "5", "--workers", "1", "--no-plots"]
    proc = cli("run", own, *run, "--out", "a", cwd=tmp_path)
    assert_ok(proc)
    assert "note: [roads] scale_capacity = true: capacities are multiplied by drivers / 500" in proc.stderr
    proc = cli("run", "traffic_50", *run, "--out", "b", cwd=tmp_path)  # the documented default set
    assert_ok(proc)
    assert "scale_capacity" not in proc.stderr


def test_run_without_a_scenario_uses_traffic_50(tmp_path):
    proc = cli("run", "--seeds", "1", "--episodes", "20", "--workers", "1", "--no-plots", cwd=tmp_path)
    assert_ok(proc)
    out = tmp_path / "results" / "traffic-50"  # the default --out is results/<scenario name>
    config = sio.load(out / "config.toml")
    assert config.name == "traffic-50"
    assert config == sio.with_overrides(sio.builtin("traffic_50"), seeds=1, episodes=20)
    assert not (out / "learning_curves.png").exists()  # --no-plots
    episodes = pd.read_parquet(out / "episodes.parquet")
    assert sorted(episodes["algorithm"].unique()) == ["dl", "local", "q", "quicr"]
    assert len(episodes) == 4 * 1 * 20


# --------------------------------------------------------------------------- D: overrides and a driver sweep


def test_overrides_and_driver_sweep(tmp_path):
    proc = cli("run", "traffic_scaling", "--out", "sweep", "--seeds", "3", "--episodes", "25",
               "--drivers", "20,40", "--algorithms", "dl,local", "--workers", "1", cwd=tmp_path)
    assert_ok(proc)
    out = tmp_path / "sweep"
    config = sio.load(out / "config.toml")
    assert config.name == "traffic-scaling"
    assert config.learning.seeds == 3 and config.learning.episodes == 25
    assert config.drivers.count == (20, 40)
    assert config.learning.algorithms == ("dl", "local")

    episodes = pd.read_parquet(out / "episodes.parquet")
    assert len(episodes) == 2 * 2 * 3 * 25
    assert set(episodes["algorithm"]) == {"dl", "local"}
    assert set(episodes["drivers"]) == {20, 40}
    assert set(episodes["seed"]) == {0, 1, 2}
    assert episodes["episode"].max() == 24
    k = episodes[[f"k_{j}" for j in range(9)]].to_numpy()
    assert (k.sum(axis=1) == episodes["drivers"].to_numpy()).all()
    # The optimum depends on the driver count only.
    assert episodes.groupby("drivers")["optimum"].nunique().eq(1).all()
    assert episodes.groupby("drivers")["optimum"].first().is_monotonic_increasing

    summary = pd.read_csv(out / "summary.csv")
    assert sorted(zip(summary["algorithm"], summary["drivers"])) == [("dl", 20), ("dl", 40), ("local", 20), ("local", 40)]
    for row in [line.split() for line in proc.stdout.splitlines() if line.startswith("abstract")]:
        assert row[1] in {"dl", "local"} and row[2] in {"20", "40"} and row[3] == "3"
    assert (out / "scaling.png").read_bytes()[:8] == PNG_MAGIC
    assert (out / "learning_curves.png").read_bytes()[:8] == PNG_MAGIC
    assert no_progress_bar(proc.stderr)

    # `plot` redraws both figures of a sweep.
    (out / "scaling.png").unlink()
    proc = cli("plot", out, cwd=tmp_path)
    assert_ok(proc)
    assert set(proc.stdout.split()) == {str(out / "learning_curves.png"), str(out / "scaling.png")}
    assert (out / "scaling.png").read_bytes()[:8] == PNG_MAGIC


def test_sarsa_scenario_runs_and_records_its_rule(smoke, tmp_path):
    name = _write(tmp_path, "sarsa.toml", '[learning]\nrule = "sarsa"\n')
    proc = cli("run", name, "--out", "S", *TINY, "--no-plots", cwd=tmp_path)
    assert_ok(proc)
    out = tmp_path / "S"
    config = sio.load(out / "config.toml")
    assert config.learning.rule == "sarsa"
    assert 'rule = "sarsa"' in (out / "config.toml").read_text()
    episodes = pd.read_parquet(out / "episodes.parquet")
    assert len(episodes) == 2 * 2 * 30
    # Same scenario, same draws, another rule: the learners diverge from the TD(0) smoke run.
    q_run = pd.read_parquet(smoke[1] / "episodes.parquet")
    assert not np.array_equal(episodes["global_reward"].to_numpy(), q_run["global_reward"].to_numpy())


# --------------------------------------------------------------------------- E: reproducibility


def test_config_toml_reproduces_the_run_bit_for_bit(smoke):
    cwd, out, _ = smoke
    proc = cli("run", out / "config.toml", "--out", cwd / "B", "--workers", "1", "--no-plots", cwd=cwd)
    assert_ok(proc)
    b = cwd / "B"
    assert "(4 runs computed" in proc.stdout  # a fresh directory: everything recomputed
    assert (b / "episodes.parquet").read_bytes() == (out / "episodes.parquet").read_bytes()
    assert (b / "summary.csv").read_bytes() == (out / "summary.csv").read_bytes()
    for run in (out / "runs").glob("*.parquet"):
        assert (b / "runs" / run.name).read_bytes() == run.read_bytes()
    assert config_body(b / "config.toml") == config_body(out / "config.toml")
    assert sio.load(b / "config.toml").digest() == sio.load(out / "config.toml").digest()


# --------------------------------------------------------------------------- F: resume, refuse, force


def test_rerun_skips_finished_runs(smoke, tmp_path):
    cwd, out, _ = smoke
    out = copy_of(out, tmp_path)
    before = run_mtimes(out)
    episodes_before = (out / "episodes.parquet").read_bytes()
    # The same command; a different --workers does not change the scenario.
    proc = cli("run", "traffic_50", "--out", out, *TINY[:-1], "2", cwd=tmp_path)
    assert_ok(proc)
    assert "4 runs already finished" in proc.stderr
    assert "not recomputed" in proc.stderr
    assert "(0 runs computed" in proc.stdout
    assert run_mtimes(out) == before
    assert (out / "episodes.parquet").read_bytes() == episodes_before
    assert "q" in proc.stdout and "quicr" in proc.stdout  # the summary is printed again


def test_changed_scenario_is_refused_then_forced(smoke, tmp_path):
    cwd, out, _ = smoke
    out = copy_of(out, tmp_path)
    before = run_mtimes(out)
    config_before = (out / "config.toml").read_text()
    changed = ["run", "traffic_50", "--out", out, "--seeds", "1", "--episodes", "30", "--algorithms", "dl",
               "--workers", "1"]
    proc = cli(*changed, cwd=tmp_path)
    line = assert_user_error(proc, str(out), "different scenario", "--force")
    assert "config.toml" in line
    # Nothing was touched.
    assert run_mtimes(out) == before
    assert (out / "config.toml").read_text() == config_before

    proc = cli(*changed, "--force", cwd=tmp_path)
    assert_ok(proc)
    assert {p.name for p in (out / "runs").iterdir()} == {"dl-n50-s0.parquet", "dl-n50-s0.toml"}
    assert sio.load(out / "config.toml").learning.algorithms == ("dl",)
    episodes = pd.read_parquet(out / "episodes.parquet")
    assert set(episodes["algorithm"]) == {"dl"} and len(episodes) == 30


def test_rerun_resumes_a_scenario_file_without_roads(tmp_path):
    (tmp_path / "short.toml").write_text('name = "short"\n\n[learning]\nalgorithms = ["q"]\nepisodes = 10\nseeds = 1\n')
    command = ["run", "short.toml", "--out", "out", "--workers", "1", "--no-plots"]
    assert_ok(cli(*command, cwd=tmp_path))
    proc = cli(*command, cwd=tmp_path)
    assert_ok(proc)
    assert "1 run already finished" in proc.stderr


# --------------------------------------------------------------------------- G: interrupt and resume

INTERRUPT_SCENARIO = """\
name = "interrupt-me"

[roads]
capacity = [167, 83, 33, 17, 9, 17, 33, 83, 167]
weight = [1, 5, 10, 1, 5, 10, 1, 5, 10]

[drivers]
count = [100, 200, 300]

[learning]
algorithms = ["q", "local", "quicr", "dl"]
episodes = 1500
seeds = 3
"""


def test_interrupt_then_resume(tmp_path):
    (tmp_path / "long.toml").write_text(INTERRUPT_SCENARIO)
    command = [sys.executable, "-m", "quicr_traffic.cli", "run", "long.toml", "--out", "out", "--workers", "1",
               "--no-plots"]
    total = 4 * 3 * 3
    runs = tmp_path / "out" / "runs"
    proc = subprocess.Popen(command, cwd=tmp_path, env=cli_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.monotonic() + 90
        while not (runs.is_dir() and any(runs.glob("*.toml"))):
            assert proc.poll() is None, f"finished before it could be interrupted: {proc.communicate()}"
            assert time.monotonic() < deadline, "no run finished within 90 s"
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        started = time.monotonic()
        stdout, stderr = proc.communicate(timeout=15)
        stopped_after = time.monotonic() - started
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, (stdout, stderr)
    assert stopped_after < 5
    assert "Traceback" not in stderr
    assert "interrupted" in stderr and "rerun the same command to resume" in stderr
    assert not list(runs.glob(".*.tmp")), "a temporary file was left behind"

    finished = {p.stem for p in runs.glob("*.toml")}
    assert 1 <= len(finished) < total
    kept = {name: mtime for name, mtime in run_mtimes(tmp_path / "out").items() if Path(name).stem in finished}

    again = subprocess.run(command, cwd=tmp_path, env=cli_env(), capture_output=True, text=True, timeout=180)
    assert_ok(again)
    assert f"{len(finished)} run{'s' if len(finished) != 1 else ''} already finished" in again.stderr
    assert f"({total - len(finished)} runs computed" in again.stdout
    after = run_mtimes(tmp_path / "out")
    assert {name: after[name] for name in kept} == kept  # finished runs were not rewritten

    episodes = pd.read_parquet(tmp_path / "out" / "episodes.parquet")
    sizes = episodes.groupby(["algorithm", "drivers", "seed"]).size()
    assert len(sizes) == total
    assert (sizes == 1500).all()
    assert not episodes.duplicated(["algorithm", "drivers", "seed", "episode"]).any()
    assert len(list(runs.glob("*.toml"))) == total and len(list(runs.glob("*.parquet"))) == total


# --------------------------------------------------------------------------- faults: signals, a killed parent, bad input


def descendants(pid: int) -> set[int]:
    """Every live process below ``pid`` (from /proc)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    found, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.add(child)
            todo.append(child)
    return found


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"  # a zombie has exited; only its exit status waits to be collected


LONG_SCENARIO = """\
name = "stop-me"

[drivers]
count = [100]

[learning]
algorithms = ["q", "local", "quicr", "dl"]
episodes = 300
seeds = 40
"""


def start_long_run(tmp_path: Path, workers: int = 2) -> subprocess.Popen:
    """A sweep of many short runs on a local pool, once a run has finished and the pool is busy."""
    (tmp_path / "long.toml").write_text(LONG_SCENARIO)
    proc = subprocess.Popen(
        [sys.executable, "-m", "quicr_traffic.cli", "run", "long.toml", "--out", "out", "--workers", str(workers),
         "--no-plots"], cwd=tmp_path, env=cli_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    runs = tmp_path / "out" / "runs"
    deadline = time.monotonic() + 120
    while not (runs.is_dir() and any(runs.glob("*.toml"))):
        assert proc.poll() is None, f"finished before it could be stopped: {proc.communicate()}"
        assert time.monotonic() < deadline, "no run finished within 120 s"
        time.sleep(0.05)
    return proc


def wait_gone(pids: set[int], seconds: float) -> set[int]:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and any(alive(p) for p in pids):
        time.sleep(0.1)
    return {p for p in pids if alive(p)}


@pytest.mark.faults
def test_sigterm_is_handled_like_ctrl_c_and_leaves_no_process_behind(tmp_path):
    proc = start_long_run(tmp_path)
    try:
        helpers = descendants(proc.pid)
        assert len(helpers) >= 2  # the pool's workers (and the resource tracker)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 143, (stdout, stderr)
    assert stderr.strip().splitlines() == [
        "quicr-traffic: terminated; finished runs are saved; rerun the same command to resume"]
    assert wait_gone(helpers, 10) == set()
    runs = tmp_path / "out" / "runs"
    assert list(runs.glob("*.toml")) and not list(runs.glob(".*.tmp"))


@pytest.mark.faults
def test_workers_exit_when_the_main_process_is_killed(tmp_path):
    proc = start_long_run(tmp_path)
    try:
        helpers = descendants(proc.pid)
        assert len(helpers) >= 2
        proc.kill()  # SIGKILL: no handler runs in the main process
        proc.wait(timeout=10)
        assert wait_gone(helpers, 10) == set()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in descendants(proc.pid) | {p for p in locals().get("helpers", set()) if alive(p)}:
            os.kill(pid, signal.SIGKILL)
    # The kernel released the folder's lock with the process: the next run may take it.
    from quicr_traffic.results import ResultStore

    s = sio.load(tmp_path / "out" / "config.toml")
    with ResultStore(tmp_path / "out", s) as store:
        assert store.finished()


@pytest.mark.faults
def test_a_study_too_large_for_memory_is_refused_before_anything_is_written(tmp_path):
    started = time.monotonic()
    proc = cli("run", "--seeds", "100000000", "--out", "out", cwd=tmp_path)
    line = assert_user_error(proc, "needs about", "GB", "--seeds")
    assert time.monotonic() - started < 30
    assert not (tmp_path / "out").exists(), line


@pytest.mark.faults
@pytest.mark.parametrize("name", ["../../x", "/tmp/quicr-abs", "", "a\\nb", "a\\u0000b"])
def test_a_scenario_name_that_is_not_one_folder_name_is_refused(name, tmp_path):
    (tmp_path / "deep" / "er").mkdir(parents=True)
    (tmp_path / "deep" / "er" / "bad.toml").write_text(f'name = "{name}"\n')
    proc = cli("run", "bad.toml", *TINY, cwd=tmp_path / "deep" / "er")
    assert_user_error(proc, "bad.toml", "name: expected")
    assert sorted(p.name for p in (tmp_path / "deep" / "er").iterdir()) == ["bad.toml"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["deep"]


@pytest.mark.faults
def test_an_unreachable_scheduler_is_one_line_quickly_and_creates_nothing(tmp_path):
    import socket

    with socket.socket() as sock:  # a port nobody listens on
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    started = time.monotonic()
    proc = cli("run", *TINY[:-2], "--scheduler", f"tcp://127.0.0.1:{port}", "--out", "out", cwd=tmp_path)
    assert_user_error(proc, f"--scheduler tcp://127.0.0.1:{port}", "no Dask scheduler answered")
    assert time.monotonic() - started < 30
    assert not (tmp_path / "out").exists()


def _mount_tmpfs(where: Path, options: str) -> bool:
    where.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    return subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)],
                          capture_output=True).returncode == 0


def _unmount(where: Path) -> None:
    subprocess.run(["umount", str(where)], capture_output=True)


@pytest.mark.faults
def test_a_read_only_output_folder_is_one_line(tmp_path):
    ro = tmp_path / "ro"
    mounted = _mount_tmpfs(ro, "ro,size=1m")
    if not mounted:
        if os.geteuid() == 0:
            pytest.skip("root ignores permissions and tmpfs cannot be mounted here")
        ro.chmod(0o555)
    try:
        proc = cli("run", *TINY, "--out", ro / "out", cwd=tmp_path)
        assert_user_error(proc, str(ro / "out"), "Read-only file system" if mounted else "Permission denied")
    finally:
        if mounted:
            _unmount(ro)
        else:
            ro.chmod(0o755)


@pytest.mark.faults
def test_a_full_disk_is_one_line(tmp_path):
    small = tmp_path / "small"
    if not _mount_tmpfs(small, "size=48k"):
        pytest.skip("needs root to mount a small tmpfs")
    try:
        proc = cli("run", *TINY, "--out", small / "out", cwd=tmp_path)
        assert_user_error(proc, str(small / "out"), "No space left on device")
        assert not list((small / "out").rglob(".*.tmp"))  # no half-written temp file is left
    finally:
        _unmount(small)


@pytest.mark.faults
def test_a_file_too_large_is_one_line_and_finished_runs_survive(tmp_path):
    import resource

    def limit_file_size():
        # Writes past 5.5 kB (a run file is 4.7 kB, episodes.parquet 6.5 kB) fail with EFBIG instead of killing the
        # process with SIGXFSZ.
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (5_500, 5_500))

    args = [sys.executable, "-m", "quicr_traffic.cli", "run", *TINY, "--out", "out", "--no-plots"]
    proc = subprocess.run(args, cwd=tmp_path, env=cli_env(), capture_output=True, text=True, timeout=120,
                          preexec_fn=limit_file_size)
    assert_user_error(proc, "episodes.parquet", "File too large")
    assert len(list((tmp_path / "out" / "runs").glob("*.toml"))) == 4  # every run was saved
    again = cli("run", *TINY, "--out", "out", "--no-plots", cwd=tmp_path)
    assert_ok(again)
    assert "4 runs already finished" in again.stderr


def test_seed_overrides_the_run_seed(tmp_path):
    args = ["--drivers", "6", "--seeds", "1", "--episodes", "5", "--algorithms", "q", "--workers", "1", "--no-plots"]
    assert_ok(cli("run", *args, "--seed", "7", "--out", "a", cwd=tmp_path))
    assert_ok(cli("run", *args, "--out", "b", cwd=tmp_path))
    assert sio.load(tmp_path / "a" / "config.toml").learning.seed == 7
    a, b = (pd.read_parquet(tmp_path / d / "episodes.parquet") for d in ("a", "b"))
    assert not np.array_equal(a["global_reward"], b["global_reward"])  # another run seed, other draws
    proc = cli("run", "--seed", "-1", "--out", "c", cwd=tmp_path)
    assert proc.returncode == 2 and "--seed" in proc.stderr.strip().splitlines()[-1]


@pytest.mark.parametrize(
    ("args", "needles"),
    [(["--epsilon", "0.05,,0.1"], ["--epsilon", "no empty item"]), (["--epsilon", "1.5"], ["--epsilon", "[0, 1]"]),
     (["--epsilon", "x"], ["--epsilon", "'x'"]), (["--epsilon", "nan"], ["--epsilon", "'nan'"]),
     (["--alpha", "0"], ["--alpha", "(0, 1]"]), (["--alpha", "0.5,"], ["--alpha", "no empty item"]),
     (["--horizon", "0"], ["--horizon", ">= 1"]), (["--horizon", "4,,8"], ["--horizon", "no empty item"])],
)
def test_bad_sweep_flag_is_an_argparse_error_naming_it(args, needles, tmp_path):
    proc = cli("run", *args, "--out", "out", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    for needle in needles:
        assert needle in proc.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("args", "needles"),
    [(["--alpha", "0.5,0.5"], ["command-line override", "[learning].alpha", "distinct"]),
     (["single_step", "--horizon", "1,2"], ["command-line override", "[episode].horizon", "single-step"])],
)
def test_bad_sweep_value_is_one_line_exit_2(args, needles, tmp_path):
    assert_user_error(cli("run", *args, "--out", "out", cwd=tmp_path), *needles)
    assert not (tmp_path / "out").exists()


def test_an_epsilon_by_alpha_sweep_runs_plots_and_analyzes(tmp_path):
    proc = cli("run", "--out", "out", "--drivers", "10", "--epsilon", "0.05,0.2", "--alpha", "0.5,0.1",
               "--seeds", "2", "--episodes", "20", "--algorithms", "q,quicr", "--workers", "1", cwd=tmp_path)
    assert_ok(proc)
    header = next(line for line in proc.stdout.splitlines() if line.startswith("model"))
    assert header.split()[:5] == ["model", "algorithm", "drivers", "epsilon", "alpha"]
    assert "16 runs computed" in proc.stdout
    out = tmp_path / "out"
    assert len(list((out / "runs").glob("*-eps*-alpha*-s*.parquet"))) == 16
    summary = pd.read_csv(out / "summary.csv")
    assert len(summary) == 8 and {"epsilon", "alpha"} <= set(summary.columns)
    assert (out / "sweep.png").read_bytes()[:8] == PNG_MAGIC
    config = tomllib.loads((out / "config.toml").read_text())
    assert config["learning"]["epsilon"] == [0.05, 0.2] and config["learning"]["alpha"] == [0.5, 0.1]
    # Rerunning the resolved config finds every run finished.
    again = cli("run", out / "config.toml", "--out", "out", "--workers", "1", cwd=tmp_path)
    assert_ok(again)
    assert "16 runs already finished" in again.stderr and "0 runs computed" in again.stdout
    plotted = cli("plot", "out", cwd=tmp_path)
    assert_ok(plotted)
    assert plotted.stdout.split() == ["out/learning_curves.png", "out/sweep.png"]
    analyzed = cli("analyze", "out", "--starts", "3", "--alignment-episodes", "5", cwd=tmp_path)
    assert_ok(analyzed)
    assert "10 drivers (ε = 0.2, α = 0.1)" in analyzed.stdout


def test_the_printed_summary_says_which_score_is_the_lane_models_and_which_is_sumos() -> None:
    # A new user read sumo_freeway's "final 0.990" (the lane model's G/G*) as SUMO's score.
    from quicr_traffic.cli import _summary_text

    row = {"model": "sumo", "algorithm": "quicr", "drivers": 50, "seeds": 1, "episodes": 3,
           "final_performance_mean": 0.99, "final_performance_std": 0.0, "peak_performance": 0.99,
           "peak_episode": 2, "episodes_to_90_median": 0.0, "reached_90": 1,
           "final_measured_mean": 0.816, "final_measured_std": 0.0}
    text = _summary_text(pd.DataFrame([row]))
    assert "final, peak and to 90 % are the lane model's G/G*" in text
    header = next(line for line in text.splitlines() if line.startswith("model"))
    assert header.endswith("SUMO: measured/reference")
    assert text.splitlines()[-1].split()[-3:] == ["0.816", "±", "n/a"]
    grid = _summary_text(pd.DataFrame([{**row, "model": "gridworld", "final_measured_mean": float("nan")}]))
    assert "reaches 90 % of the bound" in grid and "lane model" not in grid
    assert next(line for line in grid.splitlines() if line.startswith("model")).split()[:3] == \
        ["model", "algorithm", "agents"]
    # The algorithm column fits the grid world's longest name, so every column still lines up under its header.
    rows = [{**row, "model": "gridworld", "algorithm": a, "final_measured_mean": float("nan")}
            for a in ("quicr", "quicr_episode")]
    lines = [line for line in _summary_text(pd.DataFrame(rows)).splitlines() if line.startswith(("model", "gridworld"))]
    header, *printed = lines
    ends = {header.index("agents") + len("agents")} | {line.index(" 50 ") + len(" 50") for line in printed}
    assert len(printed) == 2 and len(ends) == 1  # the agent count ends under its right-aligned header


def test_an_interrupted_command_says_what_it_kept_as_that_command_keeps_it() -> None:
    from quicr_traffic.cli import _what_was_kept

    assert _what_was_kept("run") == "finished runs are saved; rerun the same command to resume"
    assert _what_was_kept("calibrate").startswith("nothing was written")
    for command in ("plot", "analyze", "export", "scenarios"):
        assert "finished runs" not in _what_was_kept(command) and "whole or not at all" in _what_was_kept(command)


def test_run_prints_the_figures_the_reports_section_1_table_computes_from_the_same_runs(tmp_path) -> None:
    """The Quickstart's command and the report's §1 table agree on final, peak and episodes to 90 %.

    One small study run twice: ``quicr-traffic run traffic_50`` (the Quickstart's scenario) and the
    report's own ``abstract_50`` spec at the quick report's budget (4 seeds × 400 episodes, greedy
    evaluation every 50), through ``run_study`` as ``python -m analysis`` runs it. The report's
    table is built by the code that writes §1 (``stats_table`` of ``all_stats``, as markdown).
    """
    from analysis import curves
    from analysis.seed_figures import all_stats, random_level_of
    from analysis.studies import studies
    from analysis.text import markdown_table
    from quicr_traffic.study import run_study
    from quicr_traffic.tables import training_rows

    spec = studies(quick=True)["abstract_50"]
    seeds, episodes = spec.learning.seeds, spec.learning.episodes
    assert spec.learning.eval_every and (seeds, episodes) == (4, 400)
    printed = cli("run", "traffic_50", "--seeds", seeds, "--episodes", episodes, "--workers", "1", "--no-plots",
                  "--out", "cli", cwd=tmp_path)
    assert_ok(printed)
    report_runs = run_study(spec, tmp_path / "report", workers=1, progress=False, plots=False)

    # The same training episodes: the report's greedy evaluation draws nothing from the learners' streams.
    cli_rows = training_rows(pd.read_parquet(tmp_path / "cli" / "episodes.parquet"))
    report_rows = training_rows(report_runs.episodes)
    key = ["algorithm", "seed", "episode"]
    assert np.array_equal(cli_rows.sort_values(key)["performance"].to_numpy(),
                          report_rows.sort_values(key)["performance"].to_numpy())

    # The §1 table as the report writes it, row by row.
    stats = all_stats(report_runs.episodes)
    table = markdown_table(curves.stats_table(stats, random_level_of(spec, 50))).splitlines()
    header = [c.strip() for c in table[0].strip("|").split("|")]
    report = {cells[0]: dict(zip(header, cells))
              for cells in ([c.strip() for c in line.strip("|").split("|")] for line in table[2:])}
    line = re.compile(r"^abstract\s+(\w+)\s+50\s+(\d+)\s+(\d\.\d{3}) ± (\d\.\d{3})\s+(\d\.\d{3})\s+(\d+)\s+(.+?)\s*$")
    shown = {m.group(1): m for m in map(line.match, printed.stdout.splitlines()) if m}
    assert sorted(shown) == sorted(report) == ["dl", "local", "q", "quicr"]
    for algorithm, m in shown.items():
        row = report[algorithm]
        assert int(m.group(2)) == seeds
        assert f"{m.group(3)} ± {m.group(4)}" == row["final"]
        assert m.group(5) == row["peak"] and m.group(6) == row["peak episode"]
        assert m.group(7) == row["episodes to 90 % of G* (median)"].replace(" seeds reach it", ""), algorithm
    # Not a vacuous match: at this budget QUICR's median is a number and some learner is censored.
    assert not shown["quicr"].group(7).startswith(">") and any(m.group(7).startswith(">") for m in shown.values())

    # summary.csv stores the same numbers, unrounded.
    summary = pd.read_csv(tmp_path / "cli" / "summary.csv").set_index("algorithm")
    for algorithm, s in stats.items():
        stored = summary.loc[algorithm]
        assert (stored["peak_performance"], stored["peak_episode"]) == (s.peak, s.peak_episode)
        assert stored["episodes_to_90_median"] == curves.censored_median(s.to_level)
        assert stored["reached_90"] == int(np.isfinite(s.to_level).sum())
        assert np.isclose(stored["final_performance_mean"], s.final_mean, rtol=0, atol=1e-15)
