"""`quicr-traffic calibrate` on a real SUMO ring, and the calibrated table in both model paths."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quicr_traffic import scenario as scenario_io
from quicr_traffic.calibration import load_calibration, network_digest
from quicr_traffic.optimum import EpisodeOptimum
from quicr_traffic.rewards import SCHEME_CODES, driver_rewards
from quicr_traffic.sumo.training import run_sumo

REPO = Path(__file__).resolve().parents[2]
RING40 = REPO / "networks" / "ring9_n40.net.xml"


def scenario_text(*, drivers: int = 40, network: str = "ring9_n{drivers}.net.xml", weight: str = "[1, 5, 10]",
                  calibration: str | None = None, model: str = "sumo", horizon: int = 3) -> str:
    roads = f"weight = {weight}\ncapacity = {weight}\n"
    if calibration is not None:
        roads += f'utility = "calibrated"\ncalibration = "{calibration}"\n'
    text = (f'name = "tiny-ring"\nmodel = "{model}"\n\n[roads]\n{roads}\n[drivers]\ncount = {drivers}\n\n'
            f'[episode]\nkind = "multi-step"\nhorizon = {horizon}\n\n'
            '[learning]\nalgorithms = ["quicr", "per_driver"]\nepisodes = 3\nseeds = 1\n')
    if model == "sumo":
        text += f'\n[sumo]\nnetwork = "{REPO / "networks" / network}"\nroute = ["ab", "ba"]\n'
    return text


def cli(*args, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "quicr_traffic.cli", *map(str, args)], cwd=cwd,
                          env={"PYTHONPATH": str(REPO), "PATH": str(Path(sys.executable).parent) + ":/usr/bin:/bin"},
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory) -> Path:
    """A real calibration of 3 lanes of the 40-driver ring (1 seed, 3 intervals per episode), of the
    scenario ``my_nets/tiny.toml`` into ``cal``; the command's output is kept in ``stdout.txt``."""
    folder = tmp_path_factory.mktemp("calibration")
    (folder / "my_nets").mkdir()
    (folder / "my_nets" / "tiny.toml").write_text(scenario_text())
    proc = cli("calibrate", "my_nets/tiny.toml", "--out", "cal", "--seeds", "1", cwd=folder)
    assert proc.returncode == 0, proc.stderr
    assert "R² speed" in proc.stdout
    (folder / "stdout.txt").write_text(proc.stdout)
    return folder


def test_calibrate_writes_the_table_samples_fit_and_figure(calibrated: Path) -> None:
    out = calibrated / "cal"
    for name in ("calibration.csv", "samples.csv", "fit.csv"):
        assert (out / name).stat().st_size > 0
    assert (out / "fundamental_diagram.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    cal = load_calibration(out / "calibration.csv")
    assert (cal.lanes, cal.drivers) == (3, (40,))
    assert cal.digests[40] == network_digest(RING40)
    assert cal.sumo_version.startswith("SUMO ")
    assert cal.driving == (0.5, False)  # SUMO's default car's imperfection; no overtaking on the right


def test_the_printed_calibration_key_is_relative_to_the_scenario_file(calibrated: Path) -> None:
    # The scenario is my_nets/tiny.toml and the table cal/calibration.csv, both from the current folder.
    last = (calibrated / "stdout.txt").read_text().strip().splitlines()[-1]
    assert last.endswith('use it with [roads] utility = "calibrated", calibration = "../cal/calibration.csv"')
    # Pasted into the scenario file, the line reads that table.
    key = last.split("calibration = ", 1)[1]
    pasted = calibrated / "my_nets" / "pasted.toml"
    pasted.write_text(scenario_text().replace("[drivers]", f'utility = "calibrated"\ncalibration = {key}\n\n[drivers]'))
    assert scenario_io.load(pasted).roads.calibration_path() == (calibrated / "cal" / "calibration.csv").resolve()


def test_sigterm_during_calibrate_says_that_nothing_was_written(tmp_path: Path) -> None:
    import os
    import signal
    import time

    (tmp_path / "tiny.toml").write_text(scenario_text())
    proc = subprocess.Popen([sys.executable, "-m", "quicr_traffic.cli", "calibrate", "tiny.toml", "--out", "cal",
                             "--seeds", "20"], cwd=tmp_path, env={"PYTHONPATH": str(REPO), "PATH": os.environ["PATH"]},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        # Measuring: libsumo is loaded (calibrate writes nothing before it has measured everything).
        while "libsumo" not in Path(f"/proc/{proc.pid}/maps").read_text():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "calibrate did not start measuring within 60 s"
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 143, (stdout, stderr)
    assert stderr.strip().splitlines() == [
        "quicr-traffic: terminated; nothing was written (a calibration is written when it finishes)"]
    assert not (tmp_path / "cal").exists()


def test_calibration_reproduces_the_fundamental_diagram(calibrated: Path) -> None:
    speed = load_calibration(calibrated / "cal" / "calibration.csv").speed_table(40)
    k = np.arange(42)
    for lane, limit in enumerate((12.0, 20.0, 30.0)):
        v = speed[lane]
        assert np.all(np.diff(v) <= 1e-12)  # speed falls with density
        assert 0.6 * limit < v[1] < 1.2 * limit
        assert v[40] < 0.5 * v[1]  # the fullest lane is below half its free-flow speed
        flow = k[1:41] * v[1:41]
        peak = int(np.argmax(flow)) + 1
        assert 3 < peak < 40  # flow rises, then falls
        assert flow[-1] < 0.8 * flow.max()


def test_a_calibrated_table_drives_rewards_and_the_dp_identically_in_both_paths(calibrated: Path) -> None:
    table = calibrated / "cal" / "calibration.csv"
    sumo = scenario_io.loads(scenario_text(calibration=str(table)), source=calibrated / "a.toml")
    abstract = scenario_io.loads(scenario_text(calibration=str(table), model="abstract"), source=calibrated / "b.toml")
    problem = abstract.problem(40)
    utility, share = problem.roads.tables(40)
    np.testing.assert_array_equal(sumo.problem(40).roads.tables(40)[0], utility)
    assert problem.roads.calibrated
    played = []
    frame, _ = run_sumo(sumo, "quicr", 40, 0, on_episode=lambda e, ep: played.append(ep))
    optimum = EpisodeOptimum(problem)
    assert (frame["optimum"] == optimum.constant).all()
    for e, episode in enumerate(played):
        expected = driver_rewards(SCHEME_CODES["quicr"], episode.roads[:, -1], episode.roads[:, -2],
                                  episode.occupancy, utility, share)
        np.testing.assert_array_equal(episode.rewards, expected)
        assert frame["global_reward"][e] == problem.roads.utility(episode.occupancy)
    assert (frame["model_utility"] == frame["global_reward"]).all()
    assert (frame["measured_utility"] > 0).all() and (frame["measured_optimum"] > 0).all()
    assert frame["measured_optimum"].nunique() == 1


@pytest.mark.parametrize(
    "text, needle",
    [
        (lambda t: scenario_text(drivers=50, calibration=t), "covers drivers [40], not [50]"),
        (lambda t: scenario_text(network="ring9_n50.net.xml", calibration=t), "measured on network 'ring9_n40.net.xml'"),
        (lambda t: scenario_text(weight="[1, 5, 10, 1]", calibration=t), "has 3 lanes, the scenario 4 roads"),
        (lambda t: scenario_text(calibration="missing.csv"), "not found"),
        (lambda t: scenario_text(calibration=t) + "overtake_right = true\n",
         "measured with imperfection 0.5, overtake_right false; the scenario has 0.5, true"),
        (lambda t: scenario_text().replace('[drivers]', 'utility = "calibrated"\n[drivers]'), "needs a calibration"),
        (lambda t: scenario_text().replace('[drivers]', 'utility = "linear"\n[drivers]'), "[roads].utility"),
    ],
)
def test_a_missing_or_mismatched_calibration_is_one_line_exit_2(calibrated: Path, tmp_path: Path, text, needle) -> None:
    (tmp_path / "bad.toml").write_text(text(calibrated / "cal" / "calibration.csv"))
    proc = cli("run", "bad.toml", "--out", "res", cwd=tmp_path, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("quicr-traffic: error: ")
    assert needle in lines[0] and "[roads]" in lines[0]


def test_calibrate_refuses_an_abstract_scenario(tmp_path: Path) -> None:
    proc = cli("calibrate", "traffic_50", cwd=tmp_path, timeout=60)
    assert proc.returncode == 2
    assert "needs a SUMO ring scenario" in proc.stderr and "Traceback" not in proc.stderr


def test_parallel_workers_give_the_same_table_as_one_process(calibrated: Path, tmp_path: Path) -> None:
    import pandas as pd

    from quicr_traffic.sumo.calibrate import calibrate

    s = scenario_io.loads(scenario_text(drivers="[40, 50]"), source=tmp_path / "two.toml")
    result = calibrate(s, tmp_path / "cal", seeds=1, workers=2)
    assert sorted(result.table["drivers"].unique()) == [40, 50]
    serial = pd.read_csv(calibrated / "cal" / "calibration.csv")
    parallel = pd.read_csv(tmp_path / "cal" / "calibration.csv")
    pd.testing.assert_frame_equal(parallel[parallel["drivers"] == 40].reset_index(drop=True), serial)
    assert (parallel[["horizon", "decision_interval", "step_length"]].drop_duplicates().values.tolist()
            == [[3, 10.0, 1.0]])
