"""Report section ``gridworld`` (numbered in analysis/outline.py): the grid-world studies (:mod:`analysis.gridworld`) and the kernel's speed."""

from __future__ import annotations

import sys

import pandas as pd

from analysis import gridworld
from analysis.studies import run_all
from analysis.text import Context, run_benchmark


def section(ctx: Context) -> str:
    """Section 8: the grid world, its studies and the kernel's speed."""
    report = ctx.report()
    grid_specs = gridworld.grid_studies(ctx.args.quick)
    grid_data, grid_timings = run_all(grid_specs, ctx.out / "data", ctx.args.workers)
    gridworld.section(report, grid_data, grid_specs, ctx.args.quick)
    report.add("### 8.7 Speed", "")
    if not ctx.args.skip_benchmarks:
        command = [sys.executable, "benchmarks/bench_grid.py"] + (["--quick"] if ctx.args.quick else [])
        report.add("`python benchmarks/bench_grid.py" + (" --quick" if ctx.args.quick else "") + "` (numba kernel vs the "
                   "vectorised numpy reference, one core):", "")
        report.add("```", run_benchmark(command), "```", "")
    rows = [{"study": k, "runs": v["runs"], "wall seconds": v["seconds"], "workers": v["workers"],
             "computed in one go": "yes" if v.get("complete") else "no (resumed)"} for k, v in grid_timings.items()]
    report.table(pd.DataFrame(rows), ".1f")
    return report.text()
