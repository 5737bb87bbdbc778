"""What SUMO-measured rewards cost: a QUICR (and DL) episode with re-simulated counterfactuals
against the same episode with model rewards, on the 50-driver ring.

Both variants run the same settled episodes (``settle = true``, ``imperfection = 0``); the
measured one adds one saved state and one replay per occupied lane (QUICR) or lane pair in
use (DL). The variants alternate run by run, so machine load falls on both alike; the
per-episode times are medians over repetitions.

    python benchmarks/bench_measured.py [--episodes 40] [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import replace

from quicr_traffic import scenario as sio

SCENARIO = """
name = "bench-measured"
model = "sumo"
[roads]
weight = [1, 5, 10, 1, 5, 10, 1, 5, 10]
[drivers]
count = 50
[learning]
episodes = {episodes}
seeds = 1
[sumo]
network = "package:ring9_n{{drivers}}.net.xml"
route = ["ab", "ba"]
settle = true
imperfection = 0.0
rewards = "measured"
"""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=40, help="episodes per timed run")
    parser.add_argument("--repeats", type=int, default=5, help="interleaved repetitions of each variant")
    args = parser.parse_args(argv)
    from quicr_traffic.sumo.training import run_sumo

    measured = sio.loads(SCENARIO.format(episodes=args.episodes))
    model = replace(measured, options=replace(measured.sumo, rewards="model"))
    times: dict[tuple[str, str], list[float]] = {}
    for repeat in range(args.repeats):
        for algorithm in ("quicr", "dl"):
            for name, s in (("model", model), ("measured", measured)):
                started = time.perf_counter()
                run_sumo(s, algorithm, 50, repeat)
                times.setdefault((algorithm, name), []).append((time.perf_counter() - started) / args.episodes)
    print(f"per-episode wall time, median of {args.repeats} interleaved runs of {args.episodes} episodes "
          "(each run includes its start and the measured optimum)")
    for algorithm in ("quicr", "dl"):
        base = statistics.median(times[algorithm, "model"])
        cost = statistics.median(times[algorithm, "measured"])
        ratios = [m / b for m, b in zip(times[algorithm, "measured"], times[algorithm, "model"])]
        print(f"  {algorithm:<6} model {1e3 * base:7.1f} ms   measured {1e3 * cost:7.1f} ms   "
              f"ratio {cost / base:5.2f} (median of paired ratios {statistics.median(ratios):.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
