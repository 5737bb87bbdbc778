"""Speed of the grid-world learners: compiled kernel vs the straightforward vectorised numpy version.

Workloads (issue 14): the seed's 40 agents on 20 x 20 for 20 steps, and 400
agents on 63 x 63 for 63 steps, Edge tokens, all four rewards. One agent-step
= one action choice, its reward and its TD update. The baseline is the
package's numpy reference engine (``play_grid_episode``): vectorised over
agents, one step at a time. Both run side by side in this process,
interleaved, pinned to one core; the figures are medians over repetitions.
The 400-agent Q-table, indexed by (step, square), is 3.2 GB, so that workload
is bound by memory (each run also first-touches a fresh table); the last rows
rerun it with the square-alone state (a 51 MB table) to show how much.

    python benchmarks/bench_grid.py            # about four minutes
    python benchmarks/bench_grid.py --quick    # seconds; without the 3.2 GB workload
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from quicr_traffic.gridworld import GridProblem
from quicr_traffic.learners import GRID_ALGORITHMS, train_grid


def agent_steps_per_second(problem: GridProblem, algorithm: str, episodes: int, engine: str, timed: bool) -> float:
    started = time.perf_counter()
    train_grid(problem, algorithm, episodes, seed=1, trials=1, engine=engine, observe_time=timed)
    return problem.agents * problem.horizon * episodes / (time.perf_counter() - started)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="fewer repeats and episodes")
    args = parser.parse_args()
    repeats = 2 if args.quick else args.repeats
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    small = GridProblem.build("edge", 20, 40, 20)
    train_grid(small, "q", 2)  # compile (or load the cached kernel) outside the timing
    large = GridProblem.build("edge", 63, 400, 63)
    workloads = [  # (problem, state includes the step, numba episodes, numpy episodes)
        (small, True, 200 if args.quick else 1000, 10 if args.quick else 40),
        (large, False, 8 if args.quick else 30, 2 if args.quick else 4),
    ]
    if not args.quick:  # 20 first touches of a 3.2 GB table: most of a quick run's time, and none of its purpose
        workloads.insert(1, (large, True, 100, 4))
    print(f"medians of {repeats} repeats, one core; agent-steps per second"
          + ("; --quick leaves out 400 agents with the (step, square) state" if args.quick else ""))
    width = max(len(a) for a in GRID_ALGORITHMS)  # quicr_episode's, so the columns line up
    print(f"{'agents':>6} {'grid':>7} {'T':>3} {'state':<13} {'reward':<{width}} {'numba':>10} {'numpy':>10} {'ratio':>7}")
    for problem, timed, fast_episodes, slow_episodes in workloads:
        for algorithm in GRID_ALGORITHMS:
            fast, slow = [], []
            for _ in range(repeats):  # interleaved, so drifting machine load hits both alike
                fast.append(agent_steps_per_second(problem, algorithm, fast_episodes, "numba", timed))
                slow.append(agent_steps_per_second(problem, algorithm, slow_episodes, "numpy", timed))
            f, s = statistics.median(fast), statistics.median(slow)
            grid = f"{problem.side}x{problem.side}"
            state = "(step,square)" if timed else "square"
            print(f"{problem.agents:>6} {grid:>7} {problem.horizon:>3} {state:<13} {algorithm:<{width}} {f:>10.3e} {s:>10.3e} "
                  f"{f / s:>6.0f}x",
                  flush=True)


if __name__ == "__main__":
    main()
