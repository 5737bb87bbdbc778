"""Speed of each learning rule in the compiled kernel, relative to TD(0) (issue 15).

Workload: 500 drivers, the default nine roads, T = 8, QUICR rewards, lambda = 0.9.
The rules run interleaved in one process on one core; the figures are medians
over repetitions, and the ratio is each rule's time per agent-step over TD(0)'s.
Times are CPU time of this process (``time.process_time``): on a machine shared
with other jobs, wall time would also count their time slices.

    python benchmarks/bench_rules.py            # about half a minute
    python benchmarks/bench_rules.py --quick
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from quicr_traffic.learners import RULES, LearningConfig, train
from quicr_traffic.road import RoadProblem, default_roads


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--drivers", type=int, default=500)
    parser.add_argument("--episodes", type=int, default=2000)
    parser.add_argument("--trials", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="fewer repeats and episodes")
    args = parser.parse_args()
    episodes, repeats = (200, 2) if args.quick else (args.episodes, args.repeats)
    problem = RoadProblem(default_roads(args.drivers), args.drivers, "multi-step", 8)
    configs = {rule: LearningConfig(rule=rule, lam=0.9) for rule in RULES}
    for config in configs.values():
        train(problem, "quicr", 2, config=config)  # compile (or load from numba's cache) outside the timing
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    rates: dict[str, list[float]] = {rule: [] for rule in configs}
    for _ in range(repeats):
        for rule, config in configs.items():
            started = time.process_time()
            train(problem, "quicr", episodes, seed=1, trials=args.trials, config=config)
            steps = problem.drivers * problem.horizon * episodes * args.trials
            rates[rule].append(steps / (time.process_time() - started))
    base = statistics.median(rates["q"])
    print(f"{args.drivers} drivers, {episodes} episodes x {args.trials} trials, median of {repeats}, per CPU-second")
    for rule, values in rates.items():
        rate = statistics.median(values)
        print(f"{rule:12s} {rate / 1e6:6.1f} M agent-steps/s   time per agent-step vs q: {base / rate:.2f}x")


if __name__ == "__main__":
    main()
