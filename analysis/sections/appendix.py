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


#: The columns of the appendix's table of sections that a section's rebuild measures.
STUDY_TIME, OWN_TIME, GENERATED = ("its studies: wall s (as last computed)", "the section itself: wall s",
                                   "last generated (UTC)")


def previous_rows(report_text: str) -> dict[str, dict[str, str]]:
    """The appendix's table of sections in an existing report, by key: its cells as printed.

    A data folder is local to a machine (``analysis/data`` is not in git), so on a new clone the sections not
    rebuilt there have no times on disk; their rows are those the report last printed, not blanks."""
    out: dict[str, dict[str, str]] = {}
    header: list[str] = []
    for line in report_text.split("## Appendix B.", 1)[-1].splitlines() if "## Appendix B." in report_text else []:
        if not line.startswith("|"):
            if header:
                break
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if not header:
            header = cells
        elif not set(line) <= set("|-: "):
            out[cells[0]] = dict(zip(header, cells))
    return out


def section(ctx: Context) -> str:
    """The appendix: the sections with their times, and every study's scenario."""
    report = ctx.report()
    quick = " --quick" if ctx.args.quick else ""
    report.add(title("appendix", "The studies and the sections"), "",
               f"Produced by `python -m analysis{quick}`; results under `{_relative(ctx.out / 'data')}` "
               "(one folder per study, resumable). Seeds are trial indices 0 … seeds−1 of run seed 0.", "")
    times = section_times(ctx.out)
    existing = ctx.out / "REPORT.md"
    previous = previous_rows(existing.read_text(encoding="utf-8")) if existing.is_file() else {}
    carried = []

    def study_time(keys: tuple[str, ...]) -> float | str | None:
        # A section whose studies include a resumed one has no study time to print (see timings.RESUMED); one whose
        # studies are not all on disk has none to measure (None).
        files = [ctx.out / "data" / k / "timing.json" for k in keys]
        measured = studies_time([json.loads(f.read_text()) for f in files if f.exists()])
        return measured if measured == RESUMED or all(f.exists() for f in files) else None

    rows = []
    for s in ctx.sections:
        row = {"key": s.key, "section": s.help, "studies": ", ".join(s.studies) or "—",
               STUDY_TIME: study_time(s.studies), OWN_TIME: times.get(s.key, {}).get("seconds", math.nan),
               GENERATED: times.get(s.key, {}).get("at", "—")}
        before = previous.get(s.key, {})
        if row[STUDY_TIME] is None:
            row[STUDY_TIME] = before.get(STUDY_TIME, "—")
        if s.key not in times and before.get(GENERATED, "—") != "—":
            row[OWN_TIME], row[GENERATED] = before.get(OWN_TIME, "—"), before[GENERATED]
            carried.append(s.key)
        rows.append(row)
    report.add("Sections, rebuilt one at a time with `python -m analysis --only KEY [KEY ...]`: wall time of the "
               "studies each reads (when they were computed; a study shared by two sections is listed under both) and "
               "of the section's own work (tests, training of its own, figures) at its last rebuild, measured on this "
               f"shared 2-core machine with other jobs running; \"{RESUMED}\" where a study was resumed from earlier "
               "runs, whose last pass timed only the runs it computed"
               + (f". The rows of {', '.join(f'`{k}`' for k in carried)} were not rebuilt where this appendix was: "
                  "the data folder is local to the machine that computed them, so their times are those the report "
                  "printed when they were" if carried else "") + ":", "")
    report.table(pd.DataFrame(rows), ".0f")
    for key, s in ctx.specs.items():
        report.add(f"<details><summary>{key}</summary>", "", "```toml", to_toml(s).strip(), "```", "</details>", "")
    return report.text()
