"""What SUMO-measured rewards cost: a QUICR (and DL) episode with re-simulated counterfactuals
against the same episode with model rewards, on the 50-driver ring.

Both variants run the same settled episodes (``settle = true``, ``imperfection = 0``); the
measured one adds one saved state and one replay per occupied lane (QUICR) or lane pair in
use (DL). The variants alternate run by run, so machine load falls on both alike; the
per-episode times are medians over repetitions.

    python benchmarks/bench_measured.py [--episodes 40] [--repeats 5] [--scenario sumo_freeway]

It also measures what the joint counterfactual (``counterfactuals = "joint"``: one replay
with a vehicle off every occupied lane) gets wrong against separate replays, on random
allocations of the same ring: the lanes' coupling, which the joint estimate neglects.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import replace

from quicr_traffic import scenario as sio

def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=40, help="episodes per timed run")
    parser.add_argument("--repeats", type=int, default=5, help="interleaved repetitions of each variant")
    parser.add_argument("--scenario", default="sumo_freeway", help="a built-in 50-driver SUMO ring scenario")
    parser.add_argument("--allocations", type=int, default=20, help="random allocations for the joint error")
    args = parser.parse_args(argv)
    from quicr_traffic.sumo.training import run_sumo

    base = sio.builtin(args.scenario)
    measured = replace(base, learning=replace(base.learning, episodes=args.episodes, seeds=1),
                       options=replace(base.sumo, settle=True, imperfection=0.0, rewards="measured"))
    model = replace(measured, options=replace(measured.sumo, rewards="model"))
    joint = replace(measured, options=replace(measured.sumo, counterfactuals="joint"))
    variants = {"quicr": (("model", model), ("measured", measured), ("joint", joint)),
                "dl": (("model", model), ("measured", measured))}
    times: dict[tuple[str, str], list[float]] = {}
    for repeat in range(args.repeats):
        for algorithm, runs in variants.items():
            for name, s in runs:
                started = time.perf_counter()
                run_sumo(s, algorithm, 50, repeat)
                times.setdefault((algorithm, name), []).append((time.perf_counter() - started) / args.episodes)
    print(f"{args.scenario}: per-episode wall time, median of {args.repeats} interleaved runs of "
          f"{args.episodes} episodes (each run includes its start and the measured optimum)")
    for algorithm, runs in variants.items():
        base = statistics.median(times[algorithm, "model"])
        for name, _ in runs[1:]:
            cost = statistics.median(times[algorithm, name])
            ratios = [m / b for m, b in zip(times[algorithm, name], times[algorithm, "model"])]
            print(f"  {algorithm:<6} model {1e3 * base:7.1f} ms   {name:<8} {1e3 * cost:7.1f} ms   "
                  f"ratio {cost / base:5.2f} (median of paired ratios {statistics.median(ratios):.2f})")
    joint_error(measured, args.allocations)
    return 0


def joint_error(s, allocations: int) -> None:
    """Joint against separate QUICR counterfactuals on random allocations (every driver staying)."""
    import numpy as np

    from quicr_traffic.rewards import SCHEME_CODES
    from quicr_traffic.sumo.ring import SumoRing
    from quicr_traffic.sumo.training import MeasuredRewards

    rng = np.random.default_rng(7)
    weight = np.asarray(s.roads.weight)
    code = SCHEME_CODES["quicr"]
    separate, joint = [], []
    with SumoRing(s.sumo.config(50), roads=len(weight), drivers=50, seed=1) as ring:
        for case in range(allocations):
            lanes = rng.integers(0, len(weight), 50)
            ring.reset(lanes, episode_seed=500 + case)
            for _ in range(7):
                ring.step(lanes)
            ring.settle(save_state=True)
            k = np.bincount(lanes, minlength=len(weight))
            separate.append(MeasuredRewards(ring, code, weight, s.sumo.objective)(lanes, lanes, k, None, None))
            joint.append(MeasuredRewards(ring, code, weight, s.sumo.objective, joint=True)(lanes, lanes, k, None, None))
    separate, joint = np.concatenate(separate), np.concatenate(joint)
    error = np.abs(joint - separate)
    print(f"joint vs separate QUICR rewards on {allocations} random allocations ({s.sumo.objective}): median "
          f"|error| {np.median(error):.2f} against a median |reward| of {np.median(np.abs(separate)):.2f}, "
          f"correlation {np.corrcoef(joint, separate)[0, 1]:.3f}")


if __name__ == "__main__":
    sys.exit(main())
