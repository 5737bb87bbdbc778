"""Whole-process speed of ``quicr-traffic run`` against the numpy reference engine (issue 15).

Workload: the issue's sweep, 500 drivers x 2 algorithms (q, quicr) x 4 seeds x
4,000 episodes on the default nine roads, T = 8: 128 million agent-steps. Each
measurement is one whole ``quicr-traffic run`` process (startup, imports, kernel
cache loads, training, result files with their sha256 records, summary, figures)
on one worker, timed by its CPU time (user + system, from ``os.wait4``; on a shared
machine wall time would also count other jobs) and its peak resident memory.

* ``numba``: the default engine, with the default figures, and with ``--no-plots``;
* ``numpy``: the same CLI with ``[learning] engine = "numpy"``, the straightforward
  reference (vectorised over drivers, one step at a time), on the same whole workload by
  default (about a minute a run). ``--numpy-episodes N`` runs a proportional sub-sweep
  instead, whose agent-steps per second are compared; that is quicker, but it charges the
  reference's fixed costs (start-up, figures) to fewer steps, which lowers its rate and so
  *inflates* every ratio: on 2026-12-18 a 500-episode eighth took 9.93 s of wall time and
  the whole workload 58.47 s, not 8 x 9.93 = 79.4 s, so the eighth overstated the ratios
  by 1.36x. Ratios from a sub-sweep are upper bounds, and the output says so.

* ``numba, 1 episode`` (with and without figures): the same command on one episode, which is
  start-up and fixed work (imports, numba's cache loads, tables, result files, figures) with
  next to no training. The reference's time over it is the ratio no kernel could beat; with
  ``--limit RATE`` (the memory-and-RNG limit, agent-steps per second, from ``bench_core.py``)
  the output also gives the ratio at that limit.

The variants run interleaved, ``--repeats`` times; figures are medians. Wall time (start-up
included) is given beside CPU time, and the ratios to the reference are given for both.
``--old PATH`` adds the numba variants of another checkout (``git worktree add /tmp/old46
46da02d``), run through ``PYTHONPATH`` from a neutral folder (with pyarrow hidden from a checkout before the
Parquet files, as the issue measured it), interleaved with this one's.

    python benchmarks/bench_cli.py             # about 4 minutes: 3 reference runs of a minute each
    python benchmarks/bench_cli.py --quick
    python benchmarks/bench_cli.py --old /tmp/old46
    python benchmarks/bench_cli.py --old /tmp/old46 --old /tmp/previous   # two older codes, interleaved
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SCENARIO = """name = "bench-cli"
model = "abstract"

[roads]
capacity = [167, 83, 33, 17, 9, 17, 33, 83, 167]
weight   = [1, 5, 10, 1, 5, 10, 1, 5, 10]
scale_capacity = true

[drivers]
count = 500

[episode]
kind = "multi-step"
horizon = 8

[learning]
algorithms = ["q", "quicr"]
episodes = 4000
epsilon = 0.05
alpha = 0.5
seeds = 4
engine = "{engine}"
"""


def run_cli(scenario: Path, out: Path, episodes: int, *extra: str,
            code: str | None = None) -> tuple[float, float, float, float, float]:
    """One whole process: (CPU seconds, peak RSS in MiB, agent-steps per CPU-second, wall seconds,
    agent-steps per wall second); ``code``: a ``PYTHONPATH`` to run instead of this checkout."""
    shutil.rmtree(out, ignore_errors=True)
    cli = Path(sys.executable).with_name("quicr-traffic")
    command = [str(cli), "run", str(scenario), "--out", str(out), "--workers", "1", "--episodes", str(episodes), *extra]
    env = {**os.environ, "PYTHONPATH": code} if code else None
    started = time.perf_counter()
    child = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, cwd=out.parent)
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - started
    stderr = child.stderr.read().decode()
    child.stderr.close()
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{stderr}")
    cpu = usage.ru_utime + usage.ru_stime
    steps = 500 * 2 * 4 * 8 * episodes
    return cpu, usage.ru_maxrss / 1024, steps / cpu, wall, steps / wall


def label(code: Path) -> str:
    """A checkout's short commit (its folder's name if git cannot tell)."""
    done = subprocess.run(["git", "-C", str(code), "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                          check=False)
    return done.stdout.strip() or code.name


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--episodes", type=int, default=4000)
    parser.add_argument("--numpy-episodes", type=int,
                        help="episodes of the numpy reference (default: all of --episodes; fewer inflate the ratios)")
    parser.add_argument("--quick", action="store_true", help="one repeat, a tenth of the episodes")
    parser.add_argument("--limit", type=float,
                        help="the kernel's memory-and-RNG limit in agent-steps/s (bench_core.py), for the bound")
    parser.add_argument("--old", type=Path, action="append",
                        help="a checkout of previous code, run beside this one (repeat it for several)")
    args = parser.parse_args()
    repeats, episodes, numpy_episodes = (1, 400, 50) if args.quick else (args.repeats, args.episodes,
                                                                          args.numpy_episodes or args.episodes)
    if not 0 < numpy_episodes <= episodes:
        parser.error(f"--numpy-episodes must lie in 1..{episodes} (the numba runs' episodes), got {numpy_episodes}")
    with tempfile.TemporaryDirectory(prefix="bench-cli-") as tmp:
        root = Path(tmp)
        for engine in ("numba", "numpy"):
            (root / f"{engine}.toml").write_text(SCENARIO.format(engine=engine))
        run_cli(root / "numba.toml", root / "warm", 2)  # kernels into numba's disk cache, outside the timing
        variants = {
            "numba": (root / "numba.toml", episodes, (), None),
            "numba --no-plots": (root / "numba.toml", episodes, ("--no-plots",), None),
            "numpy": (root / "numpy.toml", numpy_episodes, (), None),
            "numba, 1 episode": (root / "numba.toml", 1, (), None),
            "numba --no-plots, 1 episode": (root / "numba.toml", 1, ("--no-plots",), None),
        }
        for code in args.old or ():
            # pyarrow hidden from a checkout before the Parquet files (46da02d): it wrote a Parquet copy
            # beside its CSV when pyarrow was installed, which the measurements (and its 294 MB)
            # did not include. A checkout with Parquet files (quicr_traffic/table_files.py) needs it.
            old = str(code.resolve())
            if not (code / "quicr_traffic" / "table_files.py").exists():
                hide = root / "no-pyarrow"
                hide.mkdir(exist_ok=True)
                (hide / "pyarrow.py").write_text("raise ImportError('hidden')\n")
                old = f"{old}{os.pathsep}{hide}"
            run_cli(root / "numba.toml", root / "warm", 2, code=old)
            name = f"old {label(code)}"
            variants[f"{name} numba"] = (root / "numba.toml", episodes, (), old)
            variants[f"{name} numba --no-plots"] = (root / "numba.toml", episodes, ("--no-plots",), old)
        measured: dict[str, list[tuple[float, ...]]] = {name: [] for name in variants}
        for _ in range(repeats):
            for name, (scenario, n_episodes, extra, code) in variants.items():
                measured[name].append(run_cli(scenario, root / "out", n_episodes, *extra, code=code))
    print(f"quicr-traffic run, 500 drivers x 2 algorithms x 4 seeds, one worker; medians of {repeats}")
    print(f"{'variant':<30} {'episodes':>8} {'CPU s':>7} {'wall s':>7} {'peak RSS MiB':>13} {'steps/CPU-s':>12} "
          f"{'steps/wall-s':>13}")
    rates, walls = {}, {}
    for name, rows in measured.items():
        cpu, rss, rate, wall, wall_rate = (statistics.median(x) for x in zip(*rows))
        rates[name], walls[name] = rate, wall_rate
        print(f"{name:<30} {variants[name][1]:>8} {cpu:>7.2f} {wall:>7.2f} {rss:>13.0f} {rate:>12.3e} {wall_rate:>13.3e}")
    bound = (f" (upper bounds: the reference ran {numpy_episodes} of the {episodes} episodes, so its fixed costs "
             f"weigh {episodes / numpy_episodes:.1f}x more)" if numpy_episodes < episodes else "")
    print(f"ratios to the numpy reference, in agent-steps per second{bound}:")
    for name in [n for n in variants if n.startswith(("numba", "old ")) and not n.endswith("1 episode")]:
        print(f"{name} / numpy reference: {rates[name] / rates['numpy']:.1f}x in CPU time, "
              f"{walls[name] / walls['numpy']:.1f}x in wall time")
    # The reference's whole-workload wall time, from its measured rate (a sub-sweep's rate scaled to the workload).
    steps = 500 * 2 * 4 * 8 * episodes
    reference = steps / walls["numpy"]
    for figures, name in (("with its figures", "numba, 1 episode"), ("with --no-plots", "numba --no-plots, 1 episode")):
        fixed = statistics.median(row[3] for row in measured[name])
        line = (f"fixed work {figures} (the 1-episode run): {fixed:.2f} s of wall time; no kernel could beat "
                f"{reference / fixed:.1f}x")
        if args.limit:
            line += (f"; a kernel at its limit ({args.limit:.3g} agent-steps/s, {steps / args.limit:.2f} s) would give "
                     f"{reference / (fixed + steps / args.limit):.1f}x")
        print(line)


if __name__ == "__main__":
    main()
