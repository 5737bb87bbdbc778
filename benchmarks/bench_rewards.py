"""What one step's rewards cost inside the kernel: this checkout's ``driver_rewards`` against another revision's.

Workload (issue 26): the reward layer's ``rewards.driver_rewards``, compiled by numba exactly as the
kernel compiles it (``register_jitable``, called from an njit loop), for every scheme, on random
roads and occupancies of the default nine roads at ``--drivers`` drivers. The old function is read
from ``git show REV:quicr_traffic/rewards.py`` and compiled in the same process, so both codes run
side by side on one core, interleaved over ``--repeats`` repetitions; figures are medians of the
nanoseconds per call (CPU time, ``time.process_time``). Before timing, every scheme's rewards of
both codes are compared bit for bit.

    python benchmarks/bench_rewards.py --old e9cb723                  # about 20 CPU-seconds
    python benchmarks/bench_rewards.py --old e9cb723 --drivers 40,500
"""

from __future__ import annotations

import argparse
import ast
import statistics
import subprocess
import time
from pathlib import Path

import numba
import numpy as np
from numba.extending import register_jitable

from quicr_traffic import rewards
from quicr_traffic.road import default_roads

ROOT = Path(__file__).resolve().parents[1]
SCHEMES = ("global", "local", "quicr", "dl", "per_driver")


def old_driver_rewards(revision: str):
    """``driver_rewards`` as it stood at ``revision``, compiled like the kernel's."""
    source = subprocess.run(["git", "show", f"{revision}:quicr_traffic/rewards.py"], cwd=ROOT, check=True,
                            capture_output=True, text=True).stdout
    node = next(n for n in ast.parse(source).body if isinstance(n, ast.FunctionDef) and n.name == "driver_rewards")
    namespace: dict = {"np": np}
    exec(compile(ast.Module(body=[node], type_ignores=[]), f"{revision}:rewards.py", "exec"), namespace)
    return namespace["driver_rewards"]


def caller(function):
    """An njit loop that calls ``function`` once per prepared step, as the kernel does once per step."""
    jitted = register_jitable(function)

    @numba.njit(nogil=True)
    def run(code, roads, prev_roads, counts, utility, share, out):
        for s in range(roads.shape[0]):
            out[s] = jitted(code, roads[s], prev_roads[s], counts[s], utility, share)

    return run


def workload(drivers: int, steps: int, seed: int):
    """``steps`` random steps of ``drivers`` drivers on the default roads: roads, previous roads, counts, tables."""
    capacity, weight = default_roads(drivers).arrays()
    m = capacity.shape[0]
    rng = np.random.default_rng(seed)
    roads = rng.integers(0, m, size=(steps, drivers))
    # A driver keeps its road with probability one half, as near-greedy learners mostly do.
    prev_roads = np.where(rng.random((steps, drivers)) < 0.5, roads, rng.integers(0, m, size=(steps, drivers)))
    counts = np.stack([np.bincount(r, minlength=m) for r in roads]).astype(np.int64)
    utility, share = rewards.reward_tables(drivers, capacity, weight)
    return roads, prev_roads, counts, utility, share


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--old", required=True, help="git revision of the code to compare against")
    parser.add_argument("--drivers", default="500", help="driver counts, comma-separated")
    parser.add_argument("--steps", type=int, default=2000, help="steps per timed call")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()

    codes = {"new": caller(rewards.driver_rewards), "old": caller(old_driver_rewards(args.old))}
    print(f"driver_rewards, this checkout against {args.old}: ns per call (one step's rewards), "
          f"medians of {args.repeats} interleaved repeats of {args.steps} steps")
    print(f"{'drivers':>7}  {'scheme':<10} {'new ns':>9} {'old ns':>9}  {'new/old':>7}  bit-identical")
    for drivers in (int(d) for d in args.drivers.split(",")):
        roads, prev_roads, counts, utility, share = workload(drivers, args.steps, seed=drivers)
        for scheme in SCHEMES:
            code = rewards.SCHEME_CODES[scheme]
            outs = {name: np.empty((args.steps, drivers)) for name in codes}
            for name, run in codes.items():
                run(code, roads, prev_roads, counts, utility, share, outs[name])  # compiles, and checks
            same = np.array_equal(outs["new"].view(np.int64), outs["old"].view(np.int64))
            times: dict[str, list[float]] = {name: [] for name in codes}
            for _ in range(args.repeats):
                for name, run in codes.items():
                    started = time.process_time()
                    run(code, roads, prev_roads, counts, utility, share, outs[name])
                    times[name].append((time.process_time() - started) / args.steps * 1e9)
            new, old = statistics.median(times["new"]), statistics.median(times["old"])
            print(f"{drivers:>7}  {scheme:<10} {new:>9.0f} {old:>9.0f}  {new / old:>7.2f}  {'yes' if same else 'NO'}")


if __name__ == "__main__":
    main()
