"""Report section ``benchmarks`` (appendix A.1-A.2): the core-learner and SUMO benchmarks, run now and quoted as printed."""

from __future__ import annotations

import sys

from analysis.outline import subtitle, title
from analysis.text import Context, Report, run_benchmark


def _write_benchmarks(report: Report, quick: bool, run: bool) -> None:
    report.add(title("benchmarks", "Performance of the software"), "")
    if not run:
        report.add("(Benchmarks skipped: `--skip-benchmarks`.)", "")
        return
    report.add(subtitle("benchmarks", "Core learners", 1), "", "`python benchmarks/bench_core.py" + (" --quick" if quick else "") + "`:", "")
    report.add("```", run_benchmark([sys.executable, "benchmarks/bench_core.py"] + (["--quick"] if quick else [])), "```", "")
    report.add(subtitle("benchmarks", "SUMO: learning loop against raw libsumo, and TraCI", 2), "")
    # A quick run's SUMO benchmark is a smoke check: its time is mostly SUMO's start-ups, one per repetition.
    options = ["--reps", "2", "--episodes", "2"] if quick else ["--reps", "15"]
    command = [sys.executable, "-m", "benchmarks.bench_sumo", *options]
    report.add(f"`python -m benchmarks.bench_sumo {' '.join(options)}`:", "")
    report.add("```", run_benchmark(command), "```", "")


def section(ctx: Context) -> str:
    """Appendix A.1-A.2: the benchmarks, run now (or skipped with ``--skip-benchmarks``)."""
    report = ctx.report()
    _write_benchmarks(report, ctx.args.quick, run=not ctx.args.skip_benchmarks)
    return report.text()
