"""Input that passed loading and failed later, or never (issue 23, items 7, 8, 10-15, and Dask's lines on SIGTERM).

Each case is refused when the scenario is read, with one line naming the key, before any
output is written; or, for the run-time estimate, before the study starts.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pandas as pd
import pytest

from quicr_traffic import scenario as sio
from quicr_traffic.errors import ConfigError, ScenarioError
from quicr_traffic.experiment import estimate_memory
from quicr_traffic.study import check_memory

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.faults
HIGHWAY = (REPO / "scenarios" / "sumo_highway.toml").read_text()
TINY = ["--seeds", "1", "--episodes", "5", "--drivers", "6", "--algorithms", "q", "--workers", "1", "--no-plots"]


def cli(*args, cwd: Path, timeout: float = 120, stdin=subprocess.DEVNULL) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    env.pop("PYTHONWARNINGS", None)
    return subprocess.run([sys.executable, "-m", "quicr_traffic.cli", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout, stdin=stdin)


def one_line_error(proc: subprocess.CompletedProcess, *needles: str) -> str:
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr[-3000:])
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("quicr-traffic: error: "), proc.stderr[-3000:]
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


@pytest.fixture
def no_hang():
    """Fail, instead of blocking forever, if the test is still running after 60 s (a FIFO read)."""
    def fail(signum, frame):
        raise AssertionError("blocked for 60 s")

    previous = signal.signal(signal.SIGALRM, fail)
    signal.alarm(60)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, previous)


def highway(**sumo) -> str:
    """sumo_highway.toml with some [sumo] keys replaced."""
    lines = []
    for line in HIGHWAY.splitlines():
        key = line.split("=")[0].strip()
        lines.append(f"{key} = {sio.toml_value(sumo[key])}" if key in sumo and "=" in line else line)
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- 7. deep nesting


@pytest.mark.parametrize("text", ["x = " + "[" * 100_000 + "]" * 100_000, "x = " + "{a = " * 5000 + "1" + "}" * 5000])
def test_a_toml_nested_too_deeply_is_a_scenario_error_not_a_recursion_error(text, tmp_path):
    with pytest.raises(ScenarioError, match="nested too deeply"):
        sio.loads(text)
    (tmp_path / "deep.toml").write_text(text)
    one_line_error(cli("run", "deep.toml", "--out", "out", cwd=tmp_path), "deep.toml", "nested too deeply")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["deep.toml"]


# --------------------------------------------------------------------------- 8, 9. the name's length


def test_a_huge_name_is_refused_in_a_short_message():
    with pytest.raises(ScenarioError, match=r"name: expected at most 100 characters") as info:
        sio.loads(f'name = "{"x" * 10_000_000}"\n')
    assert len(str(info.value)) < 300
    sio.loads(f'name = "{"x" * 100}"\n')  # the longest allowed
    with pytest.raises(ScenarioError, match="bytes in UTF-8"):
        sio.loads(f'name = "{"é" * 101}"\n')


@pytest.mark.parametrize("size", [300, 10_000_000])
@pytest.mark.parametrize("with_out", [False, True])
def test_a_long_name_is_one_line_and_writes_nothing(size, with_out, tmp_path):
    (tmp_path / "long.toml").write_text(f'name = "{"n" * size}"\n')
    out = ["--out", "out"] if with_out else []
    line = one_line_error(cli("run", "long.toml", *out, *TINY, cwd=tmp_path), "name: expected at most 100")
    assert len(line) < 400
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.toml"]  # no results/, no out/


# --------------------------------------------------------------------------- 10. SUMO's minimum step


@pytest.mark.parametrize(("keys", "key"), [({"decision_interval": 1e-300, "step_length": 1e-300}, "step_length"),
                                           ({"step_length": 0.0005, "decision_interval": 0.001}, "step_length"),
                                           ({"step_length": 1e-300, "decision_interval": 10.0}, "step_length")])
def test_a_step_below_sumos_minimum_is_refused_at_load(keys, key, tmp_path):
    (tmp_path / "s.toml").write_text(highway(**keys))
    with pytest.raises(ScenarioError, match=rf"\[sumo\]\.{key}: expected at least SUMO's minimum step of 0.001 s"):
        sio.load(tmp_path / "s.toml")
    one_line_error(cli("run", "s.toml", "--out", "out", cwd=tmp_path), f"[sumo].{key}", "0.001")
    assert not (tmp_path / "out").exists()


def test_the_smallest_step_sumo_takes_is_accepted(tmp_path):
    (tmp_path / "s.toml").write_text(highway(step_length=0.001, decision_interval=0.01))
    assert sio.load(tmp_path / "s.toml").sumo.step_length == 0.001


# --------------------------------------------------------------------------- 11. every weight 0


def test_all_weights_zero_is_refused_at_load(tmp_path):
    text = "[roads]\ncapacity = [10, 20]\nweight = [0, 0]\n"
    with pytest.raises(ScenarioError, match=r"\[roads\]\.weight: expected at least one weight > 0"):
        sio.loads(text)
    sio.loads("[roads]\ncapacity = [10, 20]\nweight = [0, 1]\n")  # one road worth something is enough
    (tmp_path / "z.toml").write_text(text)
    one_line_error(cli("run", "z.toml", *TINY, "--out", "out", cwd=tmp_path), "[roads].weight", "> 0")
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- 12. evaluation in the memory estimate


def test_evaluation_episodes_count_in_the_memory_estimate(tmp_path):
    base = sio.loads("[learning]\nseeds = 2\nepisodes = 100\n")
    greedy = sio.loads("[learning]\nseeds = 2\nepisodes = 100\neval_every = 1\neval_episodes = 1000000000\n")
    assert estimate_memory(greedy, workers=2).per_worker > 1000 * estimate_memory(base, workers=2).per_worker
    assert estimate_memory(greedy, workers=2).per_worker > 2**40  # the TiB the workers would allocate
    with pytest.raises(ConfigError, match="eval_episodes"):
        check_memory(greedy, workers=2)
    (tmp_path / "g.toml").write_text("[learning]\neval_every = 1\neval_episodes = 1000000000\n")
    started = time.monotonic()
    one_line_error(cli("run", "g.toml", "--out", "out", cwd=tmp_path), "memory", "eval_episodes")
    assert time.monotonic() - started < 60 and not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- 13. the network's kind


@pytest.mark.parametrize(("network", "words"), [("DIR", "is a folder"), ("/dev/zero", "is a device"),
                                                ("FIFO", "is a FIFO"), ("missing.net.xml", "does not exist")])
def test_a_network_that_is_not_a_file_is_refused_for_what_it_is(network, words, tmp_path, no_hang):
    if network == "DIR":
        (tmp_path / "net.d").mkdir()
        network = str(tmp_path / "net.d")
    elif network == "FIFO":
        os.mkfifo(tmp_path / "net.fifo")
        network = str(tmp_path / "net.fifo")
    (tmp_path / "s.toml").write_text(highway(network=network))
    with pytest.raises(ScenarioError, match=rf"\[sumo\]\.network: SUMO network file .* {words}"):
        sio.load(tmp_path / "s.toml")


@pytest.mark.parametrize("table", ["/dev/zero", "FIFO"])
def test_a_calibration_table_that_is_not_a_file_is_refused_not_read(table, tmp_path, no_hang):
    if table == "FIFO":
        os.mkfifo(tmp_path / "t.csv")
        table = str(tmp_path / "t.csv")
    text = f'[roads]\nutility = "calibrated"\ncalibration = "{table}"\n'
    with pytest.raises(ScenarioError, match=r"\[roads\]\.calibration: calibration file .* is a (device|FIFO)"):
        sio.loads(text)


@pytest.mark.parametrize("special", ["/dev/zero", "FIFO", "DIR"])
def test_a_scenario_path_that_is_not_a_file_is_refused_not_read(special, tmp_path, no_hang):
    path = {"/dev/zero": Path("/dev/zero"), "FIFO": tmp_path / "s.toml", "DIR": tmp_path / "d.toml"}[special]
    if special == "FIFO":
        os.mkfifo(path)
    if special == "DIR":
        path.mkdir()
    with pytest.raises(ScenarioError, match="(is a device|is a FIFO|is a folder)"):
        sio.load(path)


# --------------------------------------------------------------------------- 14. no [roads]: the defaults, said


def test_a_scenario_without_roads_runs_on_the_default_road_set_and_says_so(tmp_path):
    # The choice: a missing [roads] keeps the documented defaults (minimal scenario files stay valid);
    # the run says so on stderr, and config.toml lists every [roads] value used.
    (tmp_path / "s.toml").write_text('name = "no-roads"\n')
    proc = cli("run", "s.toml", *TINY, "--out", "out", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    notes = [line for line in proc.stderr.splitlines() if "[roads]" in line]
    assert len(notes) == 1 and "default road set" in notes[0] and "config.toml" in notes[0]
    roads = tomllib.loads((tmp_path / "out" / "config.toml").read_text())["roads"]
    defaults = sio.RoadsSection()
    assert roads == {"capacity": list(defaults.capacity), "weight": list(defaults.weight),
                     "scale_capacity": defaults.scale_capacity, "reference_drivers": defaults.reference_drivers,
                     "utility": defaults.utility, "calibration": defaults.calibration}
    (tmp_path / "r.toml").write_text('name = "roads"\n[roads]\ncapacity = [5, 5]\nweight = [1, 2]\nscale_capacity = false\n')
    proc = cli("run", "r.toml", *TINY, "--out", "out2", cwd=tmp_path)
    assert proc.returncode == 0 and "[roads]" not in proc.stderr


# --------------------------------------------------------------------------- 15. the run-time estimate


def test_the_estimate_is_agent_steps_over_the_measured_speed():
    from quicr_traffic import estimate  # the module this item added

    s = sio.with_overrides(sio.builtin("traffic_50"), drivers=(150_000,))
    steps = 4 * 30 * 2000 * 150_000 * 8
    asked = []
    found = estimate.estimate_time(s, workers=2, measure=lambda s, a: asked.append(a) or 1e7)
    assert found.steps == steps and asked == ["q", "local", "quicr", "dl"]
    assert found.seconds == pytest.approx(steps / 2e7) and found.seconds > estimate.THRESHOLD
    assert "h (" in found.text() and "agent-steps/s per worker on 2 workers" in found.text()
    # An ordinary study is not timed at all.
    assert estimate.estimate_time(sio.builtin("traffic_50"), workers=2, measure=lambda s, a: 1 / 0) is None


def test_a_sumo_study_is_costed_in_vehicle_steps():
    from quicr_traffic import estimate  # the module this item added

    s = sio.builtin("sumo_highway")
    assert estimate.study_steps(s) == 4 * 10 * 1000 * 50 * 8 * 10
    huge = sio.with_overrides(s, seeds=1000)
    assert estimate.estimate_time(huge, workers=2).unit == "vehicle-steps"


#: A study estimated at about 10 h on this machine (2.9e12 agent-steps), so far past THRESHOLD that no
#: kernel speed can bring it under: even BEST_RATE on 2 workers needs 2 h. (150,000 drivers at the
#: default 2,000 episodes came to 53-67 min, and a quiet machine started it.)
TEN_HOURS = ("--drivers", "150000", "--episodes", "20000")


def test_a_study_of_hours_needs_yes_when_stdin_is_not_a_terminal(tmp_path):
    started = time.monotonic()
    proc = cli("run", *TEN_HOURS, "--out", "out", cwd=tmp_path)
    line = one_line_error(proc, "would take about", "agent-steps", "--yes")
    assert time.monotonic() - started < 60
    assert not (tmp_path / "out").exists(), line


def test_a_long_study_typed_no_at_the_prompt_is_not_started(tmp_path):
    # A terminal on stdin: the estimate is printed and a yes is asked for; "n" starts nothing.
    import pty

    leader, follower = pty.openpty()
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-m", "quicr_traffic.cli", "run", *TEN_HOURS, "--out", "out"],
                            cwd=tmp_path, env=env, stdin=follower, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    os.close(follower)
    try:
        os.write(leader, b"n\n")
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        os.close(leader)
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, stderr
    assert "would take about" in stderr and "not started" in stderr
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- Dask's lines on SIGTERM


LONG = """\
name = "stop-me"

[drivers]
count = [100]

[learning]
algorithms = ["q", "local", "quicr", "dl"]
episodes = 5000
seeds = 40
"""


def test_sigterm_on_a_dask_run_prints_only_the_tools_line(tmp_path):
    pytest.importorskip("dask.distributed")
    (tmp_path / "long.toml").write_text(LONG)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-m", "quicr_traffic.cli", "run", "long.toml", "--out", "out",
                             "--workers", "2", "--scheduler", "local", "--no-plots"], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 180
        while not list((tmp_path / "out" / "runs").glob("*.toml")):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no run finished within 180 s"
            time.sleep(0.1)
        time.sleep(1.0)  # both workers busy with their next tasks
        # The study must still be running: a run that finished first would take the signal while the interpreter
        # shuts down, with the default action (at 300 episodes the 160 runs once ended within that second).
        assert proc.poll() is None, "the study finished before the signal; LONG must run longer"
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 143, stderr
    assert stderr.strip().splitlines() == [
        "quicr-traffic: terminated; finished runs are saved; rerun the same command to resume"]


# --------------------------------------------------------------------------- the black-box campaign's finds


def _small_study(tmp_path):
    from tests.test_cli import assert_ok, cli

    (tmp_path / "s.toml").write_text('name = "s"\n[roads]\ncapacity = [2, 2, 2]\nweight = [1, 5, 10]\n'
                                     '[drivers]\ncount = 10\n[learning]\nalgorithms = ["quicr"]\nepisodes = 5\n'
                                     'seeds = 1\nengine = "numpy"\n')
    assert_ok(cli("run", "s.toml", "--out", "res", "--no-plots", "--workers", "1", cwd=tmp_path))
    return tmp_path / "res"


@pytest.mark.faults
@pytest.mark.parametrize("kind", ["link", "fifo", "file"])
def test_analyze_writes_only_into_a_plain_analysis_folder(tmp_path, kind):
    from tests.test_cli import assert_user_error, cli

    res = _small_study(tmp_path)
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "occupancy.csv").write_text("mine\n")
    if kind == "link":
        (res / "analysis").symlink_to(outside)
    elif kind == "fifo":
        os.mkfifo(res / "analysis")
    else:
        (res / "analysis").write_text("x")
    proc = cli("analyze", "res", "--starts", "2", "--alignment-episodes", "2", cwd=tmp_path)
    assert_user_error(proc, "analysis")
    assert sorted(p.name for p in outside.iterdir()) == ["occupancy.csv"]
    assert (outside / "occupancy.csv").read_text() == "mine\n"


@pytest.mark.faults
def test_analyze_and_plot_refuse_tables_that_are_not_this_tools(tmp_path):
    from tests.test_cli import assert_user_error, cli

    res = _small_study(tmp_path)
    episodes = pd.read_parquet(res / "episodes.parquet")
    pd.DataFrame({"a": [1], "b": [2]}).to_parquet(res / "episodes.parquet")
    assert_user_error(cli("plot", "res", cwd=tmp_path), "lacks the columns")
    assert_user_error(cli("analyze", "res", "--starts", "2", cwd=tmp_path), "lacks the columns")
    episodes.assign(drivers=episodes["drivers"].replace(10, 1000000000)).to_parquet(res / "episodes.parquet")
    assert_user_error(cli("analyze", "res", "--starts", "2", "--alignment-episodes", "2", cwd=tmp_path),
                      "driver counts its config.toml does not run")
    episodes.to_parquet(res / "episodes.parquet")
    (res / ".quicr-traffic").unlink()
    (res / "config.toml").write_text('name = "x"\n')
    assert_user_error(cli("analyze", "res", cwd=tmp_path), "not a quicr-traffic results directory")


@pytest.mark.faults
@pytest.mark.parametrize(("args", "needle"), [
    (["analyze", "res", "--starts", "99999999999999"], "--starts"),
    (["run", "s.toml", "--drivers", "１０"], "--drivers"),
    (["run", "s.toml", "--drivers", "1_0"], "--drivers"),
    (["run", "sumo_freeway", "--snapshots", "0,0"], "distinct episode numbers"),
    (["run", "s.toml", "--plugin", ""], "--plugin: expected an importable module name"),
    (["run", "s.toml", "--plugin", "..foo"], "--plugin: expected an importable module name"),
    (["run", "s.toml", "--plugin", "./evil.py"], "--plugin: expected an importable module name"),
])
def test_flags_a_typo_could_turn_into_a_traceback_or_a_run_for_ever(tmp_path, args, needle):
    from tests.test_cli import assert_user_error, cli

    (tmp_path / "s.toml").write_text('name = "s"\n[drivers]\ncount = 10\n[learning]\nepisodes = 5\nseeds = 1\n')
    (tmp_path / "res").mkdir()
    before = sorted(p.name for p in tmp_path.rglob("*"))
    assert_user_error(cli(*args, "--out", "out", cwd=tmp_path) if args[0] == "run" else cli(*args, cwd=tmp_path),
                      needle)
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


@pytest.mark.faults
@pytest.mark.parametrize(("text", "needle"), [
    ('[roads]\ncapacity = [2, 2]\nweight = [1e308, 1]\n', r"\[roads\]\.weight: expected values <= 1e\+12"),
    ('model = "gridworld"\n[grid]\nside = 10000000\n', r"\[grid\]\.side: expected an integer in \[2, 1024\]"),
    ('model = "gridworld"\n[drivers]\ncount = 10000000\n', r"\[drivers\]\.count: 10000000 agents scale the grid"),
])
def test_values_that_would_overflow_or_outgrow_memory_are_refused_at_load(text, needle):
    from quicr_traffic import scenario as sio
    from quicr_traffic.errors import ScenarioError

    with pytest.raises(ScenarioError, match=needle):
        sio.loads('name = "big"\n' + text)


@pytest.mark.faults
def test_background_vehicles_on_a_ring_are_refused_at_load():
    from quicr_traffic import scenario as sio
    from quicr_traffic.errors import ScenarioError

    text = sio.to_toml(sio.builtin("sumo_freeway")).replace("background_vehicles = 0", "background_vehicles = 5")
    with pytest.raises(ScenarioError, match=r"\[sumo\]\.background_vehicles: a ring has no background traffic"):
        sio.loads(text)


@pytest.mark.faults
@pytest.mark.parametrize(("edit", "needle"), [
    (lambda t: t.assign(episode=t["episode"].replace(4, 999999999999)), "past the 5 episodes"),
    (lambda t: t.assign(drivers=t["drivers"].astype(str).replace("10", "abc")), "drivers column"),
])
def test_plot_refuses_an_edited_table(tmp_path, edit, needle):
    from tests.test_cli import assert_user_error, cli

    res = _small_study(tmp_path)
    table = pd.read_parquet(res / "episodes.parquet")
    edited = edit(table)
    assert not edited.equals(table)
    edited.to_parquet(res / "episodes.parquet")
    assert_user_error(cli("plot", "res", cwd=tmp_path), needle)


@pytest.mark.faults
def test_a_refused_run_leaves_the_lock_file_as_it_was(tmp_path):
    from tests.test_cli import assert_user_error, cli

    res = _small_study(tmp_path)
    lock = res / ".quicr-traffic.lock"
    before = (lock.read_bytes(), lock.stat().st_mtime_ns)
    (res / "config.toml").unlink()
    os.mkfifo(res / "config.toml")
    assert_user_error(cli("run", "s.toml", "--out", "res", "--no-plots", cwd=tmp_path), "config.toml")
    assert (lock.read_bytes(), lock.stat().st_mtime_ns) == before
