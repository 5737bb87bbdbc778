"""Report section ``appendix``: the sections with the time of their studies and of their own work, and every study's scenario."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd

from analysis.outline import title
from analysis.sections.timings import RESUMED, studies_time
from analysis.studies import section_times
from analysis.text import ROOT, Context
from quicr_traffic.scenario import to_toml


def _relative(path: Path) -> str:
    """``path`` relative to the repository when it lies inside it (a report names no machine's paths)."""
    try:
        return str(Path(path).resolve().relative_to(ROOT.resolve()))
    except ValueError:
        return Path(path).name


def section(ctx: Context) -> str:
    """The appendix: the sections with their times, and every study's scenario."""
    report = ctx.report()
    quick = " --quick" if ctx.args.quick else ""
    report.add(title("appendix", "The studies and the sections"), "",
               f"Produced by `python -m analysis{quick}`; results under `{_relative(ctx.out / 'data')}` "
               "(one folder per study, resumable). Seeds are trial indices 0 … seeds−1 of run seed 0.", "")
    times = section_times(ctx.out)

    def study_time(keys: tuple[str, ...]) -> float | str:
        # A section whose studies include a resumed one has no study time to print (see timings.RESUMED).
        files = [ctx.out / "data" / k / "timing.json" for k in keys]
        return studies_time([json.loads(f.read_text()) for f in files if f.exists()])

    rows = [{"key": s.key, "section": s.help, "studies": ", ".join(s.studies) or "—",
             "its studies: wall s (as last computed)": study_time(s.studies),
             "the section itself: wall s": times.get(s.key, {}).get("seconds", math.nan),
             "last generated (UTC)": times.get(s.key, {}).get("at", "—")} for s in ctx.sections]
    report.add("Sections, rebuilt one at a time with `python -m analysis --only KEY [KEY ...]`: wall time of the "
               "studies each reads (when they were computed; a study shared by two sections is listed under both) and "
               "of the section's own work (tests, training of its own, figures) at its last rebuild, measured on this "
               f"shared 2-core machine with other jobs running; \"{RESUMED}\" where a study was resumed from earlier "
               "runs, whose last pass timed only the runs it computed:", "")
    report.table(pd.DataFrame(rows), ".0f")
    for key, s in ctx.specs.items():
        report.add(f"<details><summary>{key}</summary>", "", "```toml", to_toml(s).strip(), "```", "</details>", "")
    return report.text()
