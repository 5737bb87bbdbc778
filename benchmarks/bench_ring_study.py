"""How long the shipped 50-driver ring study takes here, and how much of it is SUMO's own work.

The study is ``quicr-traffic run sumo_ring --workers 2``: 4 algorithms x 10 seeds
x 1,000 episodes of 8 decisions x 10 simulated seconds on ``networks/ring9_n50``,
40 runs on the machine's 2 cores. Issue 9 asks for it to finish in under 10
minutes. This script measures a slice of it, ``--seeds`` seeds (default 2, so 8
of the 40 runs, each of the full 1,000 episodes), twice:

* ``cli``: the real command with ``--seeds S --workers 2`` in a fresh output
  folder: start-up, the measured optimum, training, result files and figures;
* ``runs``: the same 8 runs, each ``quicr_traffic.sumo.training.run_sumo`` in a
  process pool of 2 spawned workers, with every libsumo call that costs time
  wrapped in a timer: ``load`` (each episode's reload with its own ``--seed``),
  ``simulationStep``, ``vehicle.add`` + ``setLaneChangeMode`` (the insertions)
  and ``changeLane``.

Each run is a full 1,000-episode run, so learning's effect on the lane changes
(and so on SUMO's cost) is in the figures. The full study is projected from the
slice: its runs cost ``10 / S`` times the slice's, on the same 2 workers, and its
fixed part (start-up, figures) is the slice's ``cli - runs``. The libsumo calls
alone, divided over 2 cores, bound the study from below whatever the package does.

    python benchmarks/bench_ring_study.py [--seeds 2] [--repeats 1]

About 5 minutes with the defaults (both cores).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = "sumo_ring"
WORKERS = 2
#: libsumo calls timed in each run, as (module path, function): the ones that cost time.
TIMED = [("", "load"), ("", "simulationStep"), ("vehicle", "add"), ("vehicle", "setLaneChangeMode"),
         ("vehicle", "changeLane")]


def _timed_run(algorithm: str, seed: int) -> dict[str, float]:
    """One run of the shipped scenario in this (worker) process; seconds: wall and per libsumo call."""
    import libsumo

    from quicr_traffic import scenario as scenario_io
    from quicr_traffic.sumo.training import run_sumo

    spent: Counter[str] = Counter()

    def timer(owner, name: str) -> None:
        real = getattr(owner, name)

        def timed(*args, **kwargs):
            started = time.perf_counter()
            try:
                return real(*args, **kwargs)
            finally:
                spent[name] += time.perf_counter() - started

        setattr(owner, name, timed)

    for module, name in TIMED:
        timer(getattr(libsumo, module) if module else libsumo, name)
    s = scenario_io.builtin(SCENARIO)
    started = time.perf_counter()
    table, _ = run_sumo(s, algorithm, s.drivers.count[0], seed)
    wall = time.perf_counter() - started
    return {"wall": wall, "episodes": float(len(table)), **spent}


def measure_runs(seeds: int) -> tuple[float, list[dict[str, float]]]:
    """The slice's runs in a 2-worker spawn pool; (wall seconds, per-run timings)."""
    from quicr_traffic import scenario as scenario_io

    algorithms = scenario_io.builtin(SCENARIO).learning.algorithms
    jobs = [(a, seed) for seed in range(seeds) for a in algorithms]
    started = time.perf_counter()
    with ProcessPoolExecutor(WORKERS, mp_context=get_context("spawn")) as pool:
        runs = list(pool.map(_timed_run, *zip(*jobs)))
    return time.perf_counter() - started, runs


def measure_cli(seeds: int) -> float:
    """Wall seconds of ``quicr-traffic run sumo_ring --seeds S --workers 2`` in a fresh folder."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "quicr_traffic.cli", "run", SCENARIO, "--seeds", str(seeds),
               "--workers", str(WORKERS), "--out", str(Path(tmp) / "out")]
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        started = time.perf_counter()
        done = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True, check=False)
        wall = time.perf_counter() - started
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr[-2000:]}")
    return wall


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=2, help="seeds of the slice (4 runs each; default 2)")
    p.add_argument("--repeats", type=int, default=1, help="repetitions of (cli, runs); figures are medians")
    a = p.parse_args(argv)
    from quicr_traffic import scenario as scenario_io

    study_seeds = scenario_io.builtin(SCENARIO).learning.seeds
    scale = study_seeds / a.seeds
    clis, walls, calls, episodes = [], [], Counter(), 0
    for rep in range(a.repeats):
        # Alternate the order, so a drift of the shared machine does not always favour one.
        if rep % 2:
            wall, runs = measure_runs(a.seeds)
            cli = measure_cli(a.seeds)
        else:
            cli = measure_cli(a.seeds)
            wall, runs = measure_runs(a.seeds)
        clis.append(cli)
        walls.append(wall)
        if rep == 0:
            for run in runs:
                episodes += int(run["episodes"])
                for key, value in run.items():
                    if key not in ("wall", "episodes"):
                        calls[key] += value
            run_cpu = sum(run["wall"] for run in runs)
    cli, wall = statistics.median(clis), statistics.median(walls)
    sumo = sum(calls.values())
    print(f"{SCENARIO}: a slice of {a.seeds} of its {study_seeds} seeds ({episodes:,} episodes in "
          f"{len(runs)} runs), {WORKERS} workers; median of {a.repeats}")
    print(f"  cli   (the command, with its files and figures):  {cli:7.1f} s")
    print(f"  runs  (the runs alone, in a {WORKERS}-worker pool):        {wall:7.1f} s")
    print(f"  per episode, one worker's view (first repetition): {1e3 * run_cpu / episodes:6.2f} ms, of which libsumo:")
    for key, value in calls.most_common():
        print(f"    {key:<18} {1e3 * value / episodes:6.2f} ms  ({value / run_cpu:5.1%})")
    print(f"    {'all timed calls':<18} {1e3 * sumo / episodes:6.2f} ms  ({sumo / run_cpu:5.1%})")
    fixed = max(cli - wall, 0.0)
    projected = fixed + scale * wall
    floor = scale * sumo / WORKERS
    print(f"full study ({study_seeds} seeds), projected: {projected / 60:5.1f} min "
          f"({fixed:.0f} s fixed + {scale:g} x {wall:.0f} s of runs); aim: under 10 min")
    print(f"  libsumo's calls alone over {WORKERS} cores:   {floor / 60:5.1f} min "
          f"(reload {scale * calls['load'] / WORKERS / 60:.1f}, steps {scale * calls['simulationStep'] / WORKERS / 60:.1f})")
    print(f"  package overhead on the runs: {run_cpu / sumo - 1:.1%} of libsumo's time")
    return 0


if __name__ == "__main__":
    sys.exit(main())
