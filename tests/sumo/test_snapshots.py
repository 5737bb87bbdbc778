"""--snapshots: the vehicles at each decision of chosen SUMO episodes, as a table and a picture."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from quicr_traffic.sumo.snapshots import SNAPSHOT_COLUMNS, SnapshotRecorder

REPO = Path(__file__).resolve().parents[2]


def run_cli(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "quicr_traffic.cli", *args], cwd=tmp_path, capture_output=True, text=True,
        timeout=300, env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
    )


def test_recorder_marks_refused_changes_by_hand() -> None:
    rec = SnapshotRecorder([3])
    assert rec.wants(3) and not rec.wants(0)
    # Driver 0 stays; 1 asks 1 -> 2 and gets it; 2 asks 2 -> 1 and stays on 2 (refused).
    rec.add(3, 0, lanes=np.array([0, 1, 2]), positions=np.array([10.0, 20.0, np.nan]),
            target=np.array([0, 2, 1]), after=np.array([0, 2, 2]))
    frame = rec.frame()
    assert tuple(frame.columns) == SNAPSHOT_COLUMNS
    assert frame["refused"].tolist() == [False, False, True]
    assert frame["driver"].tolist() == [0, 1, 2] and (frame["episode"] == 3).all()
    assert np.isnan(frame["position"].iloc[2])
    assert SnapshotRecorder([]).frame().empty


def test_run_with_snapshots_draws_the_chosen_episodes(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = run_cli(tmp_path, "run", "sumo_highway", "--seeds", "1", "--episodes", "3", "--drivers", "60",
                   "--algorithms", "quicr", "--workers", "1", "--snapshots", "0,2", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    for episode in (0, 2):
        assert (out / "snapshots" / f"quicr-n60-s0-e{episode}.png").stat().st_size > 20_000
    assert not (out / "snapshots" / "quicr-n60-s0-e1.png").exists()
    table = pd.read_csv(out / "runs" / "quicr-n60-s0.snapshots.csv")
    episodes = pd.read_parquet(out / "episodes.parquet")
    horizon = 8
    assert sorted(table["episode"].unique()) == [0, 2]
    assert len(table) == 2 * (horizon + 1) * 60
    for episode, frame in table.groupby("episode"):
        row = episodes[episodes["episode"] == episode].iloc[0]
        decisions = frame[frame["step"] < horizon]
        # Refused = requested but not completed: the episode table counts the same changes.
        assert int(decisions["refused"].sum()) == row["requested_shifts"] - row["completed_shifts"]
        assert int((decisions["target"] != decisions["lane"]).sum()) == row["requested_shifts"]
        # The final lanes are the episode's final occupancy; everyone drives forward.
        final = frame[frame["step"] == horizon]
        np.testing.assert_array_equal(np.bincount(final["lane"], minlength=9),
                                      row[[f"k_{j}" for j in range(9)]].to_numpy(dtype=np.int64))
        wide = frame.pivot(index="driver", columns="step", values="position").to_numpy()
        assert np.all(np.diff(wide, axis=1) > 0)
    # `plot` redraws them from the table alone.
    (out / "snapshots" / "quicr-n60-s0-e0.png").unlink()
    proc = run_cli(tmp_path, "plot", str(out))
    assert proc.returncode == 0, proc.stderr
    assert (out / "snapshots" / "quicr-n60-s0-e0.png").exists()


def test_snapshots_need_a_sumo_scenario_and_an_existing_episode(tmp_path: Path) -> None:
    for args, message in (
        (["traffic_50", "--snapshots", "0"], "--snapshots: needs a SUMO scenario"),
        (["sumo_highway", "--episodes", "3", "--snapshots", "3"], "--snapshots: episode 3 is past the last episode 2"),
    ):
        proc = run_cli(tmp_path, "run", *args, "--out", str(tmp_path / "out"))
        assert proc.returncode == 2 and message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "out").exists()
