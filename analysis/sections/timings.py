"""Report section ``timings`` (7.3): each study's wall time as last computed."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from analysis.text import Context, Report


def _write_timings(report: Report, data_dir: Path) -> None:
    report.add("### 7.3 Time of the studies", "",
               "Wall time of each study's runs as last computed (`timing.json` in its data folder); the machine is "
               "shared, so these are upper bounds of the work:", "")
    rows = []
    for path in sorted(data_dir.glob("*/timing.json")):
        v = json.loads(path.read_text())
        if "seconds" not in v:
            continue
        rows.append({"study": path.parent.name, "runs": float(v["runs"]), "wall seconds": v["seconds"],
                     "workers": float(v["workers"]), "computed in one go": "yes" if v.get("complete") else "no (resumed)"})
    if rows:
        frame = pd.DataFrame(rows)
        report.table(frame, ".1f")
        report.add(f"Total: {frame['wall seconds'].sum():.0f} s.", "")


def section(ctx: Context) -> str:
    """Section 7.3: the wall time of each study as last computed."""
    report = ctx.report()
    _write_timings(report, ctx.out / "data")
    return report.text()
