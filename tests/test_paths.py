"""How shipped files are named: ``package:NAME``, and paths as a scenario file writes them."""

from __future__ import annotations

from pathlib import Path

from quicr_traffic.paths import as_written_in, builtin_paths, canonical, packaged_networks


def test_a_table_is_named_relative_to_the_scenario_file_that_reads_it(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    scenario = Path("my_nets") / "ring3.toml"
    table = Path("my_nets") / "ring3_calibration" / "calibration.csv"
    assert as_written_in(table, scenario) == "ring3_calibration/calibration.csv"
    assert as_written_in(Path("elsewhere") / "t.csv", scenario) == "../elsewhere/t.csv"
    # What the scenario file reads back is the table itself.
    assert canonical(as_written_in(table, scenario), scenario) == str((tmp_path / table).resolve())


def test_a_table_for_a_built_in_is_absolute_and_a_shipped_one_is_packaged(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    builtin = next(p for p in builtin_paths() if p.stem == "sumo_ring")
    table = Path("calibration") / "sumo_ring" / "calibration.csv"
    assert as_written_in(table, builtin) == (tmp_path / table).resolve().as_posix()
    assert as_written_in(table, None) == (tmp_path / table).resolve().as_posix()
    shipped = packaged_networks() / "ring9_calibration.csv"
    assert as_written_in(shipped, tmp_path / "mine.toml") == "package:ring9_calibration.csv"
