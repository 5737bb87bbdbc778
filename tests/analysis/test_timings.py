"""The report's study times (§7.3 and the appendix): every study on disk is listed, a resumed one is "resumed, not
timed", never its seconds."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest

from analysis.sections import appendix, timings
from analysis.studies import record_time
from analysis.text import Context


def _study(folder: Path, run_seconds: list[float], timing: dict | None) -> None:
    """A run_study folder: its config, one record per run (with its own seconds) and its ``timing.json``."""
    (folder / "runs").mkdir(parents=True)
    (folder / "config.toml").write_text('name = "x"\n')
    for i, seconds in enumerate(run_seconds):
        (folder / "runs" / f"q-n50-s{i}.toml").write_text(f'run = "q-n50-s{i}"\nseconds = {seconds}\n')
    if timing is not None:
        (folder / "timing.json").write_text(json.dumps(timing))


def _timing(data: Path, study: str, seconds: float, complete: bool | None) -> None:
    record = {"seconds": seconds, "runs": 8, "workers": 1}
    if complete is not None:
        record["complete"] = complete
    _study(data / study, [1.0] * 8, record)


@pytest.fixture
def out(tmp_path: Path) -> Path:
    data = tmp_path / "data"
    _timing(data, "abstract_50", 677.7, True)
    _timing(data, "abstract_scaling", 138.4, False)  # the last pass of a study resumed after an interruption
    _timing(data, "abstract_single", 16.0, False)  # every run reused: the pass computed nothing
    _timing(data, "old_study", 3.0, None)  # written before "complete" was recorded: not known to be whole
    _timing(data, "sumo_50", 1852.6, True)
    return tmp_path


def test_wall_seconds_only_of_a_study_computed_in_one_go() -> None:
    assert timings.wall_seconds({"seconds": 12.5, "complete": True}) == 12.5
    assert timings.wall_seconds({"seconds": 12.5, "complete": False}) is None
    assert timings.wall_seconds({"seconds": 12.5}) is None
    # The ring's and the freeway's records: "complete" where written, else whether the pass computed every run.
    assert timings.wall_seconds({"learning_s": 30.0, "computed": 10}, stored_runs=10) == 30.0
    assert timings.wall_seconds({"learning_s": 30.0, "computed": 4}, stored_runs=10) is None
    assert timings.wall_seconds({"learning_s": 30.0, "computed": 0, "complete": True}, stored_runs=10) is None
    assert timings.wall_seconds({"learning_s": 30.0, "computed": 15, "complete": False}, stored_runs=50) is None
    assert timings.studies_time([{"seconds": 1.5, "complete": True}, {"seconds": 2.0, "complete": True}]) == 3.5
    assert timings.studies_time([{"seconds": 1.5, "complete": True}, {"seconds": 0.0, "complete": False}]) == \
        "resumed, not timed"
    assert math.isnan(timings.studies_time([]))


def _rows(text: str) -> dict[str, list[str]]:
    return {cells[0]: cells[1:] for cells in ([c.strip() for c in line.strip("|").split("|")]
                                              for line in text.splitlines() if line.startswith("| "))}


def _section(out: Path) -> str:
    return timings.section(Context(args=argparse.Namespace(quick=False, svg=False), out=out, specs={}))


def test_section_7_3_prints_resumed_studies_as_not_timed_and_totals_the_rest(out: Path) -> None:
    text = _section(out)
    rows = _rows(text)
    assert rows["study"] == ["runs", "runs' own seconds", "wall seconds", "workers"]
    assert rows["abstract_50"] == ["8", "8", "677.7", "1"] and rows["sumo_50"] == ["8", "8", "1852.6", "1"]
    for study in ("abstract_scaling", "abstract_single", "old_study"):
        assert rows[study][2] == "resumed, not timed", study
    assert "138.4" not in text and "| 16.0 |" not in text
    # Five studies of 8 runs of 1 s each; two of them computed in one go.
    assert "Runs' own seconds, summed over the 5 studies that record them: 40 s (0.0 core-hours)." in text
    assert "Wall seconds of the 2 studies computed in one go: 2530 s." in text
    assert "Resumed, not timed: abstract_scaling, abstract_single, old_study." in text


def test_every_study_on_disk_is_listed_whatever_its_records(out: Path, tmp_path: Path) -> None:
    data = out / "data"
    # The ring's: nested studies with the ring's own timing record.
    _study(data / "ring" / "n50", [100.0, 50.0], {"learning_s": 120.0, "computed": 2})
    _study(data / "ring" / "n500", [10.0] * 4, {"learning_s": 30.0, "computed": 1, "complete": False})
    (data / "ring" / "timing.json").write_text(json.dumps({"50": {"learning_s": 120.0}}))  # a copy of the above
    (data / "ring" / "selfish").mkdir()
    (data / "ring" / "selfish" / "calibration.csv").write_text("x\n1\n")  # a table, not results of learning
    # The robustness grid's: two cells of 3 seeds x 2 learners, their process times, and the passes' wall time.
    grid = data / "robustness" / "n50"
    grid.mkdir(parents=True)
    for cell, cpu in (("a", 1.5), ("b", 2.5)):
        np.savez(grid / f"{cell}.npz", seeds=3, cpu_s=cpu, perf_q=np.zeros((3, 4)), perf_quicr=np.zeros((3, 4)))
    np.savez(grid / "optimum_default_T4.npz", values=np.ones(4))  # the shared optimum: no runs
    (data / "robustness" / "timing.json").write_text(json.dumps({"50,500": 40.0, "50": 2.0}))
    # The learning rules': one in-process pass per driver count and its sweep, and its SUMO ring check.
    (data / "rules").mkdir()
    np.savez(data / "rules" / "results.npz", **{"seconds|50": 4.0, "sweep_seconds|50": 6.0, "final|50|q|td0": [0.9]})
    _study(data / "rules" / "ring-q", [30.0, 40.0], None)
    # A cache of training runs with no record at all, and a study of a kind never seen before.
    (data / "dl_counterfactual").mkdir()
    np.save(data / "dl_counterfactual" / "road0.npy", np.zeros(3))
    (data / "brand_new" / "part").mkdir(parents=True)
    np.save(data / "brand_new" / "part" / "values.npy", np.zeros(3))
    # The freeway's runs outside the data folder, recorded by its section.
    elsewhere = tmp_path / "study" / "freeway"
    _study(elsewhere / "model", [60.0] * 3, {"learning_s": 90.0, "computed": 3, "complete": True, "workers": 2})
    record_time(out, "freeway", 12.0, data=(elsewhere, tmp_path / "study" / "freeway500"))  # the second never ran

    rows = _rows(_section(out))
    # Whole seconds print as integers (analysis.text.markdown_table); the wall column holds words, so it keeps .1f.
    assert rows["ring/n50"] == ["2", "150", "120.0", "—"]  # no "complete": it computed both stored runs
    assert rows["ring/n500"] == ["4", "40", "resumed, not timed", "—"]
    assert rows["robustness (wall: its passes summed)"] == ["12", "4", "42.0", "—"]
    assert rows["rules (50 drivers)"] == ["—", "—", "4.0", "—"]
    assert rows["rules, λ sweep (50 drivers)"] == ["—", "—", "6.0", "—"]
    assert rows["rules/ring-q"] == ["2", "70", "no record of its own", "—"]
    assert rows["dl_counterfactual"] == ["—", "—", "no record of its own", "—"]
    assert rows["brand_new/part"] == ["—", "—", "no record of its own", "—"]
    assert rows["freeway/model"] == ["3", "180", "90.0", "2"]
    # Neither a folder of tables, nor a study's parts, nor a copy of its records is a study of its own.
    for name in ("ring", "ring/selfish", "robustness/n50", "rules", "brand_new", "freeway"):
        assert name not in rows, name


def test_the_freeway_section_records_where_its_runs_are(tmp_path: Path) -> None:
    record_time(tmp_path, "freeway", 12.04, data=(tmp_path / "elsewhere" / "freeway",))
    assert timings.recorded_data(tmp_path) == ((tmp_path / "elsewhere" / "freeway").resolve(),)
    record_time(tmp_path, "freeway", 3.0)  # rebuilt by the report builder, its runs in OUT/data: nothing to record
    assert timings.recorded_data(tmp_path) == ()


def test_the_appendix_gives_no_study_time_to_a_section_with_a_resumed_study(out: Path) -> None:
    from analysis.make_report import SECTIONS

    ctx = Context(args=argparse.Namespace(quick=False, svg=False), out=out, specs={}, sections=SECTIONS)
    rows = _rows(appendix.section(ctx))
    column = rows["key"].index("its studies: wall s (as last computed)")
    assert rows["fig8"][column] == "678"  # abstract_50, computed in one go
    assert rows["scaling"][column] == "resumed, not timed"  # abstract_scaling
    # tragedy reads abstract_50 (timed) and abstract_single (resumed): no sum of the two.
    assert "abstract_single" in rows["tragedy"][1] and rows["tragedy"][column] == "resumed, not timed"
    assert rows["scope"][column] == "—"  # no studies


def test_a_section_not_rebuilt_on_this_machine_keeps_the_times_the_report_printed(tmp_path: Path) -> None:
    from analysis.make_report import SECTIONS

    # A new clone: no data folder, but a report whose appendix printed the times of its sections' last rebuilds.
    (tmp_path / "REPORT.md").write_text(
        "## Appendix B. The studies and the sections\n\nSections:\n\n"
        "| key | section | studies | its studies: wall s (as last computed) | the section itself: wall s | "
        "last generated (UTC) |\n|---|---|---|---|---|---|\n"
        "| fig8 | seed Fig. 8, abstract | abstract_50 | 258 | 4 | 2026-12-18 07:57 |\n"
        "| scope | title | — | — | 0 | 2026-12-18 07:57 |\n", encoding="utf-8")
    record_time(tmp_path, "scope", 0.4)  # rebuilt here: its own time, not the report's
    ctx = Context(args=argparse.Namespace(quick=False, svg=False), out=tmp_path, specs={}, sections=SECTIONS)
    text = appendix.section(ctx)
    rows = _rows(text)
    assert rows["fig8"][2:] == ["258", "4", "2026-12-18 07:57"]
    assert rows["scope"][3] == "0" and rows["scope"][4] != "2026-12-18 07:57"
    assert "The rows of `fig8` were not rebuilt where this appendix was" in text
    # A section the report never printed has nothing to carry over.
    assert rows["sumo"][4] == "—" and "`sumo`" not in text


def test_a_study_whose_data_folder_is_not_on_this_machine_keeps_the_row_the_report_printed(out: Path) -> None:
    # The previous build printed the ring's and the freeway's studies, whose data folders are not here, and
    # abstract_50, which is here and is read afresh.
    carried = timings.CARRIED
    (out / "REPORT.md").write_text(
        "### A.3 Time of the studies\n\nEvery study.\n\n| study | runs | runs' own seconds | wall seconds | workers |\n"
        "|---|---|---|---|---|\n| abstract_50 | 120 | 254.2 | 257.8 | 1 |\n"
        "| freeway/model | 50 | 6671.1 | resumed, not timed | — |\n| ring/n50 | 140 | 3000.0 | 1500.0 | 2 |\n"
        f"| ring/selfish/smoothed ({carried}) | 20 | 2.4 | no record of its own | — |\n\n### A.4 Next\n",
        encoding="utf-8")
    rows = _rows(text := _section(out))
    assert rows["abstract_50"] == ["8", "8.0", "677.7", "1"]  # on disk: its own records, not the report's
    assert rows[f"freeway/model ({carried})"] == ["50", "6671.1", "resumed, not timed", "—"]
    assert rows[f"ring/n50 ({carried})"] == ["140", "3000.0", "1500.0", "2"]
    assert rows[f"ring/selfish/smoothed ({carried})"][2] == "no record of its own"  # the mark once, not twice
    # The totals count them (40 s on disk + 6671.1 + 3000.0 + 2.4), and say that 3 rows are carried.
    assert "summed over the 8 studies that record them: 9714 s (2.7 core-hours)" in text
    assert "Wall seconds of the 3 studies computed in one go: 4030 s." in text
    assert "3 rows, marked, are carried over from the report's previous build" in text
    assert f"freeway/model ({carried})" in text.split("Resumed, not timed:")[1]
