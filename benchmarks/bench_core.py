"""Speed of the TD(0) learner on the abstract model: compiled kernel, its memory/RNG limit, numpy baseline.

Workload (issue 2, issue 15): 500 drivers, the default nine roads, T = 8, several
seeds. One agent-step = one action choice plus its TD update. Three engines run
side by side in this process, interleaved, on one core; figures are medians over
repetitions:

* ``numba``: ``learners.train(engine="numba")``, the whole call (stream, kernel,
  rewards, bookkeeping);
* ``limit``: a kernel that only draws the trial's uniforms (the same
  counter-based stream) and touches the Q rows the rule touches (reads the
  chosen state's row, writes one entry), with the rollout's data-dependent walk
  over the roads; no action rule, no rewards, no bookkeeping. It is what memory
  and the RNG allow; ``numba / limit`` says how close the learner gets;
* ``numpy``: the package's own numpy reference engine, vectorised over drivers,
  one trial and one step at a time, the way most researchers write it.

Rates are agent-steps per second of CPU time of this process (``time.process_time``):
on a machine shared with other jobs, wall time would also count their time slices.

    python benchmarks/bench_core.py            # about 30 CPU-seconds
    python benchmarks/bench_core.py --quick
    python benchmarks/bench_core.py --sizes 40,100,200,300,400,500   # the kernel at each Fig. 9 size

With ``--sizes`` it measures the kernel alone (``numba``) at each driver count, the sizes
interleaved within each repetition, and the limit at the largest; each rate is then also given
as a fraction of the largest size's rate (issue 26: at least 0.8) and of the limit.

``numba / limit, paired`` is the median over repetitions of each repetition's learner rate over
the limit measured beside it (issue 26: at least 0.5), which a shared machine's load disturbs
less than the ratio of the two medians.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numba
import numpy as np

from quicr_traffic import _kernels
from quicr_traffic.learners import train, trial_keys
from quicr_traffic.road import RoadProblem, default_roads

ALGORITHMS = ("q", "local", "quicr", "dl")


@numba.njit(nogil=True)
def limit_kernel(q, key, first, count):
    """Draw every uniform of ``count`` episodes and read-modify-write one Q entry per agent-step."""
    n, horizon, states, actions = q.shape
    width = horizon + 1
    flat = q.reshape(-1)
    road = np.empty(_kernels.GROUP, dtype=np.int64)
    for e in range(count):
        episode_base = (first + e) * n
        for g0 in range(0, n, _kernels.GROUP):
            g1 = min(g0 + _kernels.GROUP, n)
            for i in range(g0, g1):
                road[i - g0] = min(int(_kernels._uniform(key, np.uint64((episode_base + i) * width)) * states),
                                   states - 1)
            for t in range(horizon):
                for i in range(g0, g1):
                    u = _kernels._uniform(key, np.uint64((episode_base + i) * width + t + 1))
                    s = road[i - g0]
                    base = ((i * horizon + t) * states + s) * actions
                    a = min(int(u * actions), actions - 1)
                    flat[base + a] += u - flat[base]  # read the row, write one entry
                    road[i - g0] = min(max(s + a - 1, 0), states - 1)  # a walk like the rollout's
    return flat[0]


def limit_run(problem: RoadProblem, episodes: int, trials: int) -> None:
    for key in trial_keys(1, range(trials)):
        q = np.zeros((problem.drivers, problem.horizon, problem.states, problem.actions))
        for first in range(0, episodes, 32):
            limit_kernel(q, key, first, min(32, episodes - first))


def rate(run, steps: int) -> float:
    started = time.process_time()
    run()
    return steps / (time.process_time() - started)


def sizes_table(sizes: list[int], trials: int, repeats: int, episodes: int) -> None:
    """The kernel's rate at each driver count, and the memory-and-RNG limit at the largest."""
    problems = {n: RoadProblem(default_roads(n), n, "multi-step", 8) for n in sizes}
    for n, problem in problems.items():
        for algorithm in ALGORITHMS:
            train(problem, algorithm, 2, trials=1)
    top = max(sizes)
    limit_run(problems[top], 2, 1)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    rates: dict[tuple[str, int], list[float]] = {(a, n): [] for a in ALGORITHMS for n in sizes}
    limits = []
    for _ in range(repeats):
        for algorithm in ALGORITHMS:
            for n in sizes:
                steps = n * 8 * trials * episodes
                rates[algorithm, n].append(rate(lambda: train(problems[n], algorithm, episodes, seed=1, trials=trials),
                                                steps))
        limits.append(rate(lambda: limit_run(problems[top], episodes, trials), top * 8 * trials * episodes))
    limit = statistics.median(limits)
    print(f"workload: 9 roads, T = 8, {trials} seeds x {episodes} episodes; medians of {repeats} repeats, "
          f"agent-steps per CPU-second; limit at {top} drivers {limit:.3e}")
    print(f"{'scheme':<8} " + " ".join(f"{n:>10}" for n in sizes) + f"  {'min / ' + str(top):>10} {top:>4}/limit"
          f" {'paired':>7}")
    for algorithm in ALGORITHMS:
        medians = [statistics.median(rates[algorithm, n]) for n in sizes]
        at_top = medians[sizes.index(top)]
        # Each repetition's rate at the largest size over the limit measured in that repetition.
        paired = statistics.median(a / b for a, b in zip(rates[algorithm, top], limits))
        print(f"{algorithm:<8} " + " ".join(f"{r:>10.3e}" for r in medians)
              + f"  {min(medians) / at_top:>10.2f} {at_top / limit:>9.2f} {paired:>7.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--drivers", type=int, default=500)
    parser.add_argument("--trials", type=int, default=2, help="seeds per measurement")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="fewer repeats and episodes")
    parser.add_argument("--sizes", help="driver counts, e.g. 40,100,200,300,400,500: the kernel at each size")
    parser.add_argument("--episodes", type=int, default=2000, help="episodes per measurement of the kernel")
    args = parser.parse_args()
    repeats = 2 if args.quick else args.repeats
    if args.sizes:
        sizes_table([int(n) for n in args.sizes.split(",")], args.trials, repeats, 64 if args.quick else args.episodes)
        return
    n = args.drivers
    problem = RoadProblem(default_roads(n), n, "multi-step", 8)
    fast_episodes = 64 if args.quick else args.episodes
    slow_episodes = 4 if args.quick else 16
    for algorithm in ALGORITHMS:  # compile (or load the cached kernel) outside the timing
        train(problem, algorithm, 2, trials=1)
    limit_run(problem, 2, 1)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

    steps = n * problem.horizon * args.trials
    print(f"workload: {n} drivers, 9 roads, T = 8, {args.trials} seeds; medians of {repeats} repeats, "
          f"agent-steps per CPU-second")
    print(f"{'scheme':<8} {'numba':>10} {'limit':>10} {'numpy':>10} {'numba/numpy':>12} {'limit/numba':>12} "
          f"{'numba/limit, paired':>20}")
    fast_all, limit_all, slow_all = [], [], []
    for algorithm in ALGORITHMS:
        fast, limit, slow = [], [], []
        for _ in range(repeats):  # interleaved, so drifting machine load hits all alike
            fast.append(rate(lambda: train(problem, algorithm, fast_episodes, seed=1, trials=args.trials),
                             steps * fast_episodes))
            limit.append(rate(lambda: limit_run(problem, fast_episodes, args.trials), steps * fast_episodes))
            slow.append(rate(lambda: train(problem, algorithm, slow_episodes, seed=1, trials=args.trials,
                                           engine="numpy"), steps * slow_episodes))
        f, lim, s = statistics.median(fast), statistics.median(limit), statistics.median(slow)
        # Each repetition's learner over the limit measured right after it: a burst of load
        # that slows one measurement slows its pair's too, so this ratio varies less.
        paired = statistics.median(a / b for a, b in zip(fast, limit))
        fast_all.append(f)
        limit_all.append(lim)
        slow_all.append(s)
        print(f"{algorithm:<8} {f:>10.3e} {lim:>10.3e} {s:>10.3e} {f / s:>11.1f}x {lim / f:>11.2f}x {paired:>20.2f}")
    f, lim, s = (statistics.median(x) for x in (fast_all, limit_all, slow_all))
    print(f"{'median':<8} {f:>10.3e} {lim:>10.3e} {s:>10.3e} {f / s:>11.1f}x {lim / f:>11.2f}x")


if __name__ == "__main__":
    main()
