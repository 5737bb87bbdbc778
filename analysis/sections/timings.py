"""Report section ``timings`` (numbered in analysis/outline.py): every study on disk, its runs' own times and its
wall time as last computed.

The studies are found, not listed, so that a new one cannot be left out: every folder under the data folder
(and under the data folders a section recorded in ``section_times.json``, as the freeway study does when its
runs live elsewhere) is read by what it holds:

* a study of :func:`quicr_traffic.study.run_study` (a ``config.toml``): its runs from their own records
  (``runs/*.toml``, each charged its share of its task's time), and its ``timing.json``;
* a folder of its own records: a ``timing.json`` of seconds summed over the passes that computed cells, with cell
  files that record their process time (``cpu_s``, the robustness grid), or a ``results.npz`` with ``seconds|n``
  entries (the learning-rules study, which trains in one process);
* any other folder holding results (:data:`RESULTS`) and inside no study above: listed with :data:`UNTIMED`.

A study's ``timing.json`` holds the wall time of the last pass that computed runs, and whether that pass
computed every run; a pass that resumed a study timed only the runs it computed, so its seconds are not the
study's time: such a study reads :data:`RESUMED` wherever a time is printed, never its seconds.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.outline import subtitle
from analysis.studies import section_times
from analysis.text import Context, Report

#: What a study's wall time reads when it was not computed in one go.
RESUMED = "resumed, not timed"
#: What a study without a time record of its own reads: its time, if any, is in its section's.
UNTIMED = "no record of its own"
#: The endings of files that hold learning results: a folder of them inside no study found is listed on its own.
RESULTS = (".parquet", ".npz", ".npy")


@dataclass(frozen=True)
class StudyTime:
    """One row of A.3.

    Attributes:
        study: the folder's path under its data folder's parent (``ring/n50``), with what a row of it covers.
        folder: the folder itself.
        runs: the runs its records count (NaN where they do not say).
        run_seconds: the sum of its runs' own times (NaN where they record none).
        wall: the wall seconds of the last pass that computed it, :data:`RESUMED` or :data:`UNTIMED`.
        workers: worker processes of that pass (NaN where not recorded).
    """

    study: str
    folder: Path
    runs: float = math.nan
    run_seconds: float = math.nan
    wall: float | str = UNTIMED
    workers: float = math.nan


def wall_seconds(timing: dict, stored_runs: int | None = None) -> float | None:
    """A study's wall seconds from its ``timing.json``, or ``None`` when it was not computed in one go.

    Two writers: :func:`analysis.studies.run_all` (``seconds`` and ``complete``) and the ring and freeway studies
    (``learning_s``, the runs ``computed``, and ``complete`` where recorded; where not, the pass is whole when it
    computed all ``stored_runs``).
    """
    if "seconds" in timing:
        return float(timing["seconds"]) if timing.get("complete") else None
    if "learning_s" in timing and timing.get("computed"):
        whole = timing.get("complete", stored_runs is not None and timing["computed"] == stored_runs)
        return float(timing["learning_s"]) if whole else None
    return None


def studies_time(timings: list[dict]) -> float | str:
    """The summed wall seconds of studies, :data:`RESUMED` when any of them was resumed, NaN for none."""
    seconds = [wall_seconds(t) for t in timings]
    if not seconds:
        return math.nan
    return RESUMED if None in seconds else float(sum(seconds))


def _json(path: Path) -> dict | None:
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None


def _run_study(name: str, folder: Path) -> StudyTime:
    records = [tomllib.loads(p.read_text(encoding="utf-8")) for p in sorted((folder / "runs").glob("*.toml"))]
    timing = _json(folder / "timing.json")
    seconds = None if timing is None else wall_seconds(timing, len(records))
    return StudyTime(name, folder, runs=float(len(records)),
                     run_seconds=float(sum(r["seconds"] for r in records)) if records else math.nan,
                     wall=UNTIMED if timing is None else RESUMED if seconds is None else seconds,
                     workers=float((timing or {}).get("workers") or math.nan))


def _own_records(name: str, folder: Path) -> list[StudyTime]:
    """The rows of a folder that is no run_study study but keeps time records of its own (none if it keeps none)."""
    rows = []
    timing = _json(folder / "timing.json")
    if timing and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in timing.values()):
        # The robustness grid's: wall seconds per invocation, summed over the passes that computed cells; each
        # cell file holds its learners' runs (perf_<learner>, one row per seed) and their process time.
        runs, cpu = 0, 0.0
        for path in sorted(folder.rglob("*.npz")):
            with np.load(path) as cell:
                if "cpu_s" in cell.files:
                    runs += int(cell["seeds"]) * sum(k.startswith("perf_") for k in cell.files)
                    cpu += float(cell["cpu_s"])
        rows.append(StudyTime(f"{name} (wall: its passes summed)", folder, runs=float(runs), run_seconds=cpu,
                              wall=float(sum(timing.values()))))
    if (folder / "results.npz").is_file():
        # The learning-rules study's: one in-process pass per driver count, and one for its λ sweep.
        with np.load(folder / "results.npz") as results:
            for key in sorted(results.files):
                kind, _, drivers = key.partition("|")
                if kind in ("seconds", "sweep_seconds"):
                    part = ", λ sweep" if kind == "sweep_seconds" else ""
                    rows.append(StudyTime(f"{name}{part} ({drivers} drivers)", folder, wall=float(results[key])))
    return rows


def _studies(folder: Path, base: Path, covered: bool = False) -> list[StudyTime]:
    """The rows of ``folder`` and the folders under it (named from ``base``); ``covered``: inside a listed study."""
    name = folder.relative_to(base).as_posix()
    if (folder / "config.toml").is_file():
        return [_run_study(name, folder)]
    own = _own_records(name, folder)
    covered = covered or bool(own)
    # Results lying in this folder itself belong to no study below it: listed, unless its own records cover them.
    loose = not covered and any(p.is_file() and p.suffix in RESULTS for p in folder.iterdir())
    rows = own + ([StudyTime(name, folder)] if loose else [])
    for child in sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith(".")):
        rows += _studies(child, base, covered)
    return rows


def study_times(data_dir: Path, elsewhere: tuple[Path, ...] = ()) -> list[StudyTime]:
    """Every study under ``data_dir``, and under the folders ``elsewhere`` (each named by its own name), by name."""
    inside = sorted(p for p in data_dir.iterdir() if p.is_dir()) if data_dir.is_dir() else []
    seen = {p.resolve() for p in inside}
    roots = inside + [p for p in dict.fromkeys(elsewhere) if p.is_dir() and p.resolve() not in seen]
    return sorted((row for root in roots for row in _studies(root, root.parent)), key=lambda r: r.study)


def recorded_data(out: Path) -> tuple[Path, ...]:
    """The data folders the sections recorded in ``section_times.json`` (a section whose runs live elsewhere)."""
    return tuple(Path(p) for entry in section_times(out).values() for p in entry.get("data", ()))


#: What a row carried over from the report's previous build says after its study's name.
CARRIED = "carried over: its data folder is not on this machine"


def previous_rows(report_text: str) -> list[dict[str, str]]:
    """The rows of A.3's table in an existing report, as printed (its cells by column)."""
    if "### A.3 " not in report_text:
        return []
    part = report_text.split("### A.3 ", 1)[1].split("\n### ", 1)[0]
    lines = [line for line in part.splitlines() if line.startswith("|")]
    if len(lines) < 2:
        return []
    cells = [[c.strip() for c in line.strip().strip("|").split("|")] for line in lines]
    return [dict(zip(cells[0], row)) for row in cells[2:]]


def carried_rows(previous: list[dict[str, str]], roots: set[str]) -> list[dict[str, str]]:
    """The rows of ``previous`` (:func:`previous_rows`) whose study's data folder, its first path part, is none of
    ``roots`` (the folders found on disk): a data folder is local to the machine that computed it, so a study
    computed elsewhere keeps the row the report printed, marked :data:`CARRIED`, rather than vanish. A row already
    carried keeps its mark once."""
    out = []
    for row in previous:
        name = row.get("study", "").split(" (")[0]
        if name and name.split("/")[0] not in roots:
            study = row["study"] if CARRIED in row["study"] else f"{row['study']} ({CARRIED})"
            out.append({**row, "study": study})
    return out


def _number(cell: str) -> float:
    try:
        return float(cell)
    except ValueError:
        return math.nan


def _write_timings(report: Report, out: Path) -> None:
    report.add(subtitle("timings", "Time of the studies"), "",
               "Every study found on disk, in the data folder and in the data folders a section recorded in "
               "`section_times.json` (the freeway's, when its runs live elsewhere), so that none is left out. **runs** "
               "and **runs' own seconds** come from the runs' own records: a run's `runs/*.toml` charges it its share "
               "of its task's wall time, and a robustness cell records its process time; summed over workers, they "
               "count a resumed study in full. **wall seconds** is the last pass that computed the study "
               f"(`timing.json`); the machine is shared, so these are upper bounds of the work. \"{RESUMED}\": the "
               f"pass that finished the study resumed it and timed only the runs it computed. \"{UNTIMED}\": the "
               "study keeps no wall time; its runs were timed, if at all, within a rebuild of their section "
               "(appendix B).", "")
    rows = study_times(out / "data", recorded_data(out))
    existing = out / "REPORT.md"
    roots = {r.study.split(" (")[0].split("/")[0] for r in rows}
    carried = carried_rows(previous_rows(existing.read_text(encoding="utf-8")) if existing.is_file() else [], roots)
    if not rows and not carried:
        return
    frame = pd.DataFrame([{"study": r.study, "runs": r.runs, "runs' own seconds": r.run_seconds,
                           "wall seconds": r.wall, "workers": r.workers} for r in rows]
                         + [{"study": c["study"], "runs": _number(c.get("runs", "")),
                             "runs' own seconds": _number(c.get("runs' own seconds", "")),
                             "wall seconds": (c.get("wall seconds", "—") if math.isnan(_number(c.get("wall seconds", "")))
                                              else _number(c["wall seconds"])),
                             "workers": _number(c.get("workers", ""))} for c in carried]).sort_values("study")
    report.table(frame, ".1f")
    own = [x for x in frame["runs' own seconds"] if math.isfinite(x)]
    timed = [x for x in frame["wall seconds"] if not isinstance(x, str) and math.isfinite(x)]
    text = (f"Runs' own seconds, summed over the {len(own)} studies that record them: {sum(own):.0f} s "
            f"({sum(own) / 3600:.1f} core-hours). Wall seconds of the {len(timed)} studies computed in one go: "
            f"{sum(timed):.0f} s.")
    if carried:
        text += (f" {len(carried)} rows, marked, are carried over from the report's previous build: their studies' "
                 "data folders are local to the machine that computed them, and are not on this one.")
    rows = rows + [StudyTime(c["study"], out, wall=c.get("wall seconds", UNTIMED)) for c in carried]
    for word in (RESUMED, UNTIMED):
        if names := [r.study for r in rows if r.wall == word]:
            text += f" {word.capitalize()}: {', '.join(names)}."
    report.add(text, "")


def section(ctx: Context) -> str:
    """Appendix A.3: every study on disk with its runs' own times and its wall time as last computed."""
    report = ctx.report()
    _write_timings(report, ctx.out)
    return report.text()
