"""The report's study times (§7.3 and the appendix): a resumed study is "resumed, not timed", never its seconds."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import pytest

from analysis.sections import appendix, timings
from analysis.text import Context


def _timing(data: Path, study: str, seconds: float, complete: bool | None) -> None:
    folder = data / study
    folder.mkdir(parents=True)
    record = {"seconds": seconds, "runs": 8, "workers": 1}
    if complete is not None:
        record["complete"] = complete
    (folder / "timing.json").write_text(json.dumps(record))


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
    assert timings.studies_time([{"seconds": 1.5, "complete": True}, {"seconds": 2.0, "complete": True}]) == 3.5
    assert timings.studies_time([{"seconds": 1.5, "complete": True}, {"seconds": 0.0, "complete": False}]) == \
        "resumed, not timed"
    assert math.isnan(timings.studies_time([]))


def _rows(text: str) -> dict[str, list[str]]:
    return {cells[0]: cells[1:] for cells in ([c.strip() for c in line.strip("|").split("|")]
                                              for line in text.splitlines() if line.startswith("| "))}


def test_section_7_3_prints_resumed_studies_as_not_timed_and_totals_the_rest(out: Path) -> None:
    ctx = Context(args=argparse.Namespace(quick=False, svg=False), out=out, specs={})
    text = timings.section(ctx)
    rows = _rows(text)
    assert rows["study"] == ["runs", "wall seconds", "workers"]
    assert rows["abstract_50"] == ["8", "677.7", "1"] and rows["sumo_50"] == ["8", "1852.6", "1"]
    for study in ("abstract_scaling", "abstract_single", "old_study"):
        assert rows[study][1] == "resumed, not timed", study
    assert "138.4" not in text and "| 16.0 |" not in text
    assert "Total of the 2 studies computed in one go: 2530 s." in text
    assert "Resumed, not timed: abstract_scaling, abstract_single, old_study." in text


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
