"""Regenerate the figures and tables of ``analysis/REPORT.md`` from fresh runs, whole or section by section.

    python -m analysis                       # every section: writes analysis/REPORT.md and analysis/figures/
    python -m analysis --quick               # minutes: writes analysis/quick/REPORT.md (not the report)
    python -m analysis --only fig8 tragedy   # these sections alone, replaced in place inside REPORT.md

The report is a list of sections (:data:`SECTIONS`), each written between the
markers ``<!-- section:KEY -->`` and ``<!-- /section:KEY -->``. This module only
runs the list: it runs the studies the chosen sections read, calls each section,
stamps it and assembles the report. ``--only`` recomputes the named sections and
keeps every other one as it stands in the existing ``REPORT.md``.

A section is a module of ``analysis/sections/`` with ``section(ctx) -> str``
(:class:`analysis.text.Context` in, markdown out, figures saved). The ring (4.5),
robustness and rules sections come from studies that also run on their own
(``analysis.ring_study``, ``analysis.robustness``, ``analysis.rules_study``), each
``report_section(out, quick, workers) -> str``.

Studies run through :func:`quicr_traffic.study.run_study` into ``<out>/data/<study>/``
(resumable: rerunning reuses finished runs). Every number in the report is computed
here from those tables; verdicts follow the rules of :mod:`analysis.curves`, which
the report prints.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from analysis import gridworld, verdicts
from analysis.markers import end_marker, split_sections, start_marker
from analysis.sections import alignment, appendix, benchmarks, fig8, scaling, scope, single, sumo, timings, tragedy
from analysis.sections import gridworld as gridworld_section
from analysis.studies import SUMO, all_specs, record_time, run_all
from analysis.text import ROOT, Context


@dataclass(frozen=True)
class Section:
    """One marker-delimited part of REPORT.md: the studies it reads and the function that writes it."""

    key: str
    studies: tuple[str, ...]
    write: Callable[[Context], str]
    help: str


def _external(module: str) -> Callable[[Context], str]:
    """A section written by another module's ``report_section(out, quick, workers) -> str``."""

    def write(ctx: Context) -> str:
        report = ctx.report()
        if importlib.util.find_spec(f"analysis.{module}") is not None:
            text = importlib.import_module(f"analysis.{module}").report_section(ctx.out, ctx.args.quick, ctx.args.workers)
            report.add(text.rstrip("\n"), "")
        return report.text()

    return write


SECTIONS: tuple[Section, ...] = (
    # In the seed's order (analysis/outline.py numbers them): Sec. 3's alignment, Sec. 4's grid world, the traffic
    # figures of Secs. 5-6, then SUMO, the reward games, robustness and the learning rules; the speed in appendix A.
    Section("scope", (), scope.section, "title, header, scope, definitions and verdict rules"),
    Section("alignment", (), alignment.section, "alignment and sensitivity, seed Fig. 1"),
    Section("gridworld", (), gridworld_section.section, "the grid world, seed Figs. 2-7 (analysis/gridworld.py)"),
    Section("fig8", ("abstract_50",), fig8.section, "seed Fig. 8, abstract"),
    Section("scaling", ("abstract_scaling", "abstract_scaling_unweighted"), scaling.section,
            "seed Fig. 9, abstract, both road sets"),
    Section("single", ("abstract_single",), single.section, "seed Fig. 10, abstract, DL counterfactuals"),
    Section("sumo", SUMO + tuple(k + "_abstract" for k in SUMO), sumo.section, "the SUMO highway"),
    Section("ring", (), _external("ring_study"), "the SUMO ring (analysis/ring_study.py)"),
    Section("freeway", (), _external("freeway_study"), "SUMO that teaches: the freeway (analysis/freeway_study.py)"),
    Section("tragedy", ("abstract_50", "abstract_single", "abstract_single_selfish"), tragedy.section,
            "the reward games and their equilibria"),
    # ---- The robustness grid and the rules study are other modules' sections (Major 7 and the rules issue):
    # ---- analysis.robustness.report_section(out, quick, workers) and analysis.rules_study.report_section(...).
    # ---- Each is called only once its module exists (importlib find_spec), so this branch runs without them.
    Section("robustness", (), _external("robustness"), "robustness grid (analysis/robustness.py)"),
    Section("rules", (), _external("rules_study"), "learning rules (analysis/rules_study.py)"),
    Section("benchmarks", (), benchmarks.section, "appendix A.1-A.2 benchmarks"),
    Section("timings", (), timings.section, "appendix A.3 time of the studies"),
    Section("grid_speed", (), gridworld_section.speed, "appendix A.4 the grid-world kernel and studies"),
    Section("appendix", (), appendix.section, "appendix B: scenarios and section times"),
)

ORDER = tuple(s.key for s in SECTIONS)
BY_KEY = {s.key: s for s in SECTIONS}


def legacy_sections(text: str) -> dict[str, str]:
    """Sections recoverable from a report written before the markers: the ring, the benchmarks, the grid world."""
    from analysis.ring_study import END, START

    out = {}
    if START in text and END in text:
        out["ring"] = START + text.split(START, 1)[1].split(END, 1)[0] + END + "\n"
    if gridworld.HEADING in text:
        tail = text.split(gridworld.HEADING, 1)[1]
        out["gridworld"] = gridworld.HEADING + tail.split("\n## Appendix", 1)[0].rstrip("\n") + "\n"
    if "## 7. Performance of the software" in text and "### 7.3" in text:
        out["benchmarks"] = "## 7. Performance of the software" + \
            text.split("## 7. Performance of the software", 1)[1].split("### 7.3", 1)[0].rstrip("\n") + "\n"
    return out


#: The verdicts' keys: not sections of :data:`SECTIONS`, since they are rebuilt from the others at every
#: assembly (``analysis/verdicts.py``): the glance right after the scope, every claim row after the last section.
VERDICTS = "verdicts"
CLAIM_ROWS = "claim_rows"


def assemble(existing: str, fresh: dict[str, str]) -> str:
    """The report in :data:`ORDER`: fresh sections, else those of ``existing`` (marked or recoverable legacy),
    with the verdicts gathered from them: at a glance after the scope, every claim row at the end."""
    kept = split_sections(existing) or legacy_sections(existing)
    bodies = {}
    for key in ORDER:
        body = fresh.get(key, kept.get(key))
        if body is not None and body.strip():
            bodies[key] = body
    gathered = "\n".join(bodies.values())
    keys = list(bodies)
    keys.insert(keys.index("scope") + 1 if "scope" in keys else 0, VERDICTS)
    bodies[VERDICTS] = verdicts.section(gathered)
    keys.append(CLAIM_ROWS)
    bodies[CLAIM_ROWS] = verdicts.rows_appendix(gathered)
    return "\n".join(f"{start_marker(key)}\n{bodies[key].rstrip(chr(10))}\n{end_marker(key)}\n" for key in keys)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m analysis", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="few seeds and episodes; minutes, not the report")
    parser.add_argument("--out", type=Path, help="output folder (default: analysis/, or analysis/quick/ with --quick)")
    parser.add_argument("--workers", type=int,
                        help="local worker processes (default: the machine's cores; 1 with --quick)")
    parser.add_argument("--svg", action="store_true", help="also write every figure as SVG")
    parser.add_argument("--skip-benchmarks", action="store_true",
                        help="leave out appendix A's benchmark runs (the test suite uses this)")
    parser.add_argument("--only", nargs="+", choices=ORDER, metavar="KEY",
                        help="rebuild these sections and keep the others of the existing REPORT.md "
                             f"(keys: {', '.join(ORDER)})")
    args = parser.parse_args(argv)
    if args.quick and args.workers is None:
        # Quick studies are seconds of work each: spawning a pool of workers (each importing pandas
        # and numba and loading the kernels) cost more than the runs, 5-8 s per study against 0.2-3 s
        # in this process, and SUMO runs were twice as fast here too on a loaded 2-core machine.
        args.workers = 1
    out = args.out or (ROOT / "analysis" / ("quick" if args.quick else ""))
    out.mkdir(parents=True, exist_ok=True)
    wanted = [k for k in ORDER if args.only is None or k in args.only]
    if args.only:
        wanted = list(dict.fromkeys(wanted + ["appendix"]))  # the appendix lists what ran, so it follows
    specs = all_specs(args.quick)
    ctx = Context(args=args, out=out, specs=specs, sections=SECTIONS)
    needed = [k for k in dict.fromkeys(k for key in wanted for k in BY_KEY[key].studies)]
    started = {key: time.perf_counter() for key in wanted}
    for key in needed:
        ctx.data.update(run_all({key: specs[key]}, out / "data", args.workers)[0])
    fresh = {}
    # A section that reads another's output is written after it: the Tragedy cites the robustness grid's cells.
    for key in sorted(wanted, key=lambda k: (k == "tragedy" and "robustness" in wanted)):
        if key == "appendix":
            continue
        section = BY_KEY[key]
        t0 = time.perf_counter()
        text = section.write(ctx)
        stamp = (f"*Section `{key}` generated by `python -m analysis --only {key}{' --quick' if args.quick else ''}` "
                 f"(or a full run) on {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC.*") if key not in ("scope", "appendix") else ""
        if stamp and text.strip():
            text += "\n" + stamp + "\n"
        fresh[key] = text
        record_time(out, key, time.perf_counter() - t0)
    # The appendix lists the section times, so it is written last, after every other time is recorded.
    fresh["appendix"] = appendix.section(ctx)
    path = out / "REPORT.md"
    existing = path.read_text(encoding="utf-8") if path.exists() else ""
    path.write_text(assemble(existing, fresh), encoding="utf-8")
    print(f"analysis: wrote {', '.join(wanted)} into {path} in {time.perf_counter() - min(started.values()):.0f} s",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
