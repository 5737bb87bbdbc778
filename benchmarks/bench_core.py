"""Speed of the learners on the abstract model: compiled kernel vs the plain numpy baseline.

Workload (issue 2): 500 drivers, 9 roads, T = 8, all four schemes, several seeds.
One agent-step = one action choice plus its TD update. The baseline is the
package's own numpy reference engine: vectorised over drivers, one trial and one
step at a time, the way most researchers write it. Both run side by side in this
process, interleaved, on one core; the figures are medians over repetitions.

    python benchmarks/bench_core.py            # about a minute
    python benchmarks/bench_core.py --quick
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from quicr_traffic.learners import train
from quicr_traffic.road import RoadProblem, default_roads

ALGORITHMS = ("q", "local", "quicr", "dl")


def agent_steps_per_second(problem: RoadProblem, algorithm: str, episodes: int, trials: int, engine: str) -> float:
    started = time.perf_counter()
    train(problem, algorithm, episodes, seed=1, trials=trials, engine=engine)
    elapsed = time.perf_counter() - started
    return problem.drivers * problem.horizon * episodes * trials / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--drivers", type=int, default=500)
    parser.add_argument("--trials", type=int, default=8, help="seeds per measurement")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="fewer repeats and episodes")
    args = parser.parse_args()
    repeats = 2 if args.quick else args.repeats
    problem = RoadProblem(default_roads(args.drivers), args.drivers, "multi-step", 8)
    fast_episodes = 64 if args.quick else 256
    slow_episodes = 4 if args.quick else 16
    for algorithm in ALGORITHMS:  # compile (or load the cached kernel) outside the timing
        train(problem, algorithm, 2, trials=1)
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]}) if hasattr(os, "sched_setaffinity") else None

    print(f"workload: {args.drivers} drivers, 9 roads, T = 8, {args.trials} seeds; medians of {repeats} repeats")
    print(f"{'scheme':<8} {'numba (steps/s)':>16} {'numpy baseline':>16} {'ratio':>8}")
    ratios, fast_all, slow_all = [], [], []
    for algorithm in ALGORITHMS:
        fast, slow = [], []
        for _ in range(repeats):  # interleaved, so drifting machine load hits both alike
            fast.append(agent_steps_per_second(problem, algorithm, fast_episodes, args.trials, "numba"))
            slow.append(agent_steps_per_second(problem, algorithm, slow_episodes, args.trials, "numpy"))
        f, s = statistics.median(fast), statistics.median(slow)
        ratios.append(f / s)
        fast_all.append(f)
        slow_all.append(s)
        print(f"{algorithm:<8} {f:>16.3e} {s:>16.3e} {f / s:>7.1f}x")
    print(f"{'median':<8} {statistics.median(fast_all):>16.3e} {statistics.median(slow_all):>16.3e} "
          f"{statistics.median(ratios):>7.1f}x")


if __name__ == "__main__":
    main()
