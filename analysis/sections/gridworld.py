"""Report sections ``gridworld`` and ``grid_speed`` (numbered in analysis/outline.py): the grid-world studies
(:mod:`analysis.gridworld`), and in appendix A the kernel's speed and the studies' wall times."""

from __future__ import annotations

import sys

import pandas as pd

from analysis import grid_mechanism, gridworld
from analysis.outline import subtitle
from analysis.sections.timings import RESUMED
from analysis.studies import run_all
from analysis.text import Context, run_benchmark


def section(ctx: Context) -> str:
    """The grid-world section: its studies, run (or resumed) now."""
    report = ctx.report()
    grid_specs = gridworld.grid_studies(ctx.args.quick)
    grid_data, _ = run_all(grid_specs, ctx.out / "data", ctx.args.workers)
    gridworld.section(report, grid_data, grid_specs, ctx.args.quick, parts=(grid_mechanism.part,))
    return report.text()


def speed(ctx: Context) -> str:
    """Appendix: the grid-world kernel's benchmark, and the wall time of each grid study as last computed."""
    report = ctx.report()
    grid_specs = gridworld.grid_studies(ctx.args.quick)
    _, grid_timings = run_all(grid_specs, ctx.out / "data", ctx.args.workers)  # the runs the gridworld section stored
    report.add(subtitle("grid_speed", "The grid-world kernel and studies"), "")
    if not ctx.args.skip_benchmarks:
        command = [sys.executable, "benchmarks/bench_grid.py"] + (["--quick"] if ctx.args.quick else [])
        report.add("`python benchmarks/bench_grid.py" + (" --quick" if ctx.args.quick else "") + "` (numba kernel vs the "
                   "vectorised numpy reference, one core):", "")
        report.add("```", run_benchmark(command), "```", "")
    # A resumed study's last pass timed only the runs it computed: its seconds are not the study's (A.3's rule).
    rows = [{"study": k, "runs": v["runs"], "wall seconds (the last pass)": v["seconds"] if v.get("complete") else RESUMED,
             "workers": v["workers"], "computed in one go": "yes" if v.get("complete") else "no (resumed)"}
            for k, v in grid_timings.items()]
    report.table(pd.DataFrame(rows), ".1f")
    return report.text()
