"""Report section ``timings`` (numbered in analysis/outline.py): each study's wall time as last computed.

A study's ``timing.json`` (written by :func:`analysis.studies.run_all`) holds the wall time of
the last pass that computed runs, and ``complete``: whether that pass computed every run. A
pass that resumed a study timed only the runs it computed, so its seconds are not the study's
time: such a study reads :data:`RESUMED` wherever a time is printed, never its seconds.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd

from analysis.outline import subtitle
from analysis.text import Context, Report

#: What a study's time reads when it was not computed in one go.
RESUMED = "resumed, not timed"


def wall_seconds(timing: dict) -> float | None:
    """A study's wall seconds from its ``timing.json``, or ``None`` when it was not computed in one go."""
    return float(timing["seconds"]) if timing.get("complete") else None


def studies_time(timings: list[dict]) -> float | str:
    """The summed wall seconds of studies, :data:`RESUMED` when any of them was resumed, NaN for none."""
    seconds = [wall_seconds(t) for t in timings]
    if not seconds:
        return math.nan
    return RESUMED if None in seconds else float(sum(seconds))


def _write_timings(report: Report, data_dir: Path) -> None:
    report.add(subtitle("timings", "Time of the studies"), "",
               "Wall time of each study's runs as last computed (`timing.json` in its data folder); the machine is "
               f"shared, so these are upper bounds of the work. A study resumed from earlier runs is \"{RESUMED}\": "
               "the pass that finished it timed only the runs it computed.", "")
    rows = []
    for path in sorted(data_dir.glob("*/timing.json")):
        v = json.loads(path.read_text())
        if "seconds" not in v:
            continue
        seconds = wall_seconds(v)
        rows.append({"study": path.parent.name, "runs": float(v["runs"]),
                     "wall seconds": RESUMED if seconds is None else seconds, "workers": float(v["workers"])})
    if rows:
        frame = pd.DataFrame(rows)
        report.table(frame, ".1f")
        timed = [s for s in frame["wall seconds"] if not isinstance(s, str)]
        resumed = frame.loc[frame["wall seconds"] == RESUMED, "study"].tolist()
        total = f"Total of the {len(timed)} studies computed in one go: {sum(timed):.0f} s."
        if resumed:
            total += f" {RESUMED.capitalize()}: {', '.join(resumed)}."
        report.add(total, "")


def section(ctx: Context) -> str:
    """Appendix A.3: the wall time of each study as last computed."""
    report = ctx.report()
    _write_timings(report, ctx.out / "data")
    return report.text()
