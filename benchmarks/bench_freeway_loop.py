"""The freeway's learning loop against raw libsumo making the same lane changes.

Issue 21's speed target: the learning loop stays within 15 % of raw libsumo stepping with the
same lane changes. Workload: the shipped ``sumo_freeway`` (50 drivers, 3 lanes, T = 8 decisions
of 10 s, step 1 s, the settled interval after them), QUICR taught by the neighbour model
(``rewards = "model"``), one process, one core:

* ``learning``: :func:`quicr_traffic.sumo.training.run_sumo`, the whole loop (reloads,
  insertions, lane-change requests, lane reads, the settled interval's speed samples, the
  neighbour model's rewards, the TD updates, the episode's traffic measures). Each episode's
  wall time is the time between two progress calls, so the run's start (the model optimum, its
  measured normaliser) is not in it.
* ``raw``: plain libsumo replaying that run's episodes: the same reload (the backend's own
  command line, SUMO seed and standing-start placements), the same ``changeLane`` requests
  (each decision's requested lanes, recorded from the learning run), the same number of
  simulation steps and nothing read back.

The two alternate, repetition by repetition, on fresh seeds; the overhead is the median over
repetitions of each repetition's ratio of median episode times (paired, so drift cancels).

    python benchmarks/bench_freeway_loop.py [--episodes 30] [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import replace

import numpy as np


def learning_run(s, episodes: int, trial: int):
    """Run QUICR on SUMO; return each episode's wall time (s, from the second episode on) and its
    recorded start lanes and requested lanes per decision."""
    from quicr_traffic.sumo.training import run_sumo

    problem = s.problem(s.drivers.count[0])
    stamps, recorded = [], []

    def on_episode(e, played) -> None:
        requested = [problem.next_road[played.roads[:, t], played.actions[:, t]] for t in range(problem.horizon)]
        recorded.append((played.roads[:, 0].copy(), requested))

    run_sumo(s, "quicr", s.drivers.count[0], trial, progress=lambda _: stamps.append(time.perf_counter()),
             on_episode=on_episode)
    return np.diff(stamps), recorded


def raw_run(s, trial: int, recorded) -> np.ndarray:
    """Plain libsumo replaying ``recorded``; each episode's wall time (s), from the second on."""
    import libsumo

    from quicr_traffic.sumo.ring import SumoRing, ring_departures, ring_positions
    from quicr_traffic.sumo.training import sumo_seeds

    drivers = s.drivers.count[0]
    config = s.sumo.config(drivers)
    # The backend's own command line and looping routes, so that both sides load the same simulation.
    with SumoRing(config, roads=len(s.roads.weight), drivers=drivers, seed=1) as ring:
        args, routes, info = list(ring._args), dict(ring._routes), ring.ring
    seeds = sumo_seeds(s.learning.seed, trial, len(recorded))
    steps = config.steps_per_decision
    ids = [f"agent{i}" for i in range(drivers)]
    times = []
    libsumo.start(["sumo", *args, "--seed", str(int(seeds[0]))])
    try:
        for e, (start, requested) in enumerate(recorded):
            seed = int(seeds[e + 1])
            t0 = time.perf_counter()
            pos = ring_positions(start, np.random.default_rng(seed), info.usable)
            departures = ring_departures(pos, info.edge_lengths)
            libsumo.load(args + ["--seed", str(seed)])
            for edge, route in routes.items():
                libsumo.route.add(f"quicr_loop_{edge}", route)
            for i in np.argsort(-pos, kind="stable").tolist():
                edge, front = departures[i]
                libsumo.vehicle.add(ids[i], f"quicr_loop_{edge}", departLane=str(int(start[i])),
                                    departPos=f"{front:.2f}", departSpeed="0")
                libsumo.vehicle.setLaneChangeMode(ids[i], 512)
                libsumo.vehicle.setImperfection(ids[i], float(s.sumo.imperfection))
            libsumo.simulationStep()
            lanes = start.copy()
            for target in requested:
                for i in np.flatnonzero(target != lanes).tolist():
                    libsumo.vehicle.changeLane(ids[i], int(target[i]), config.lane_change_duration)
                lanes = target
                for _ in range(steps):
                    libsumo.simulationStep()
            for _ in range(steps):  # the settled interval
                libsumo.simulationStep()
            times.append(time.perf_counter() - t0)
    finally:
        libsumo.close()
    return np.asarray(times[1:])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=30, help="episodes per learning run")
    parser.add_argument("--repeats", type=int, default=5, help="paired repetitions (fresh trials)")
    args = parser.parse_args(argv)

    from quicr_traffic import scenario as sio

    base = sio.with_overrides(sio.builtin("sumo_freeway"), episodes=args.episodes, seeds=1, rewards="model")
    # The model optimum's measured normaliser (4 seeds) instead of the 12-seed search: a run's
    # start, outside the per-episode times either way.
    s = replace(base, options=replace(base.sumo, normaliser="model-optimum"))
    rows = []
    for rep in range(args.repeats):
        learning, recorded = learning_run(s, args.episodes, rep)
        raw = raw_run(s, rep, recorded)
        changes = sum(int((r != (rec[0] if t == 0 else rec[1][t - 1])).sum())
                      for rec in recorded for t, r in enumerate(rec[1]))
        rows.append((float(np.median(learning)), float(np.median(raw)), changes / len(recorded)))
        print(f"repetition {rep}: learning {rows[-1][0] * 1e3:.1f} ms, raw {rows[-1][1] * 1e3:.1f} ms per episode, "
              f"ratio {rows[-1][0] / rows[-1][1]:.3f}, {rows[-1][2]:.0f} requested changes per episode",
              file=sys.stderr)
    ratio = statistics.median(a / b for a, b, _ in rows)
    print(f"sumo_freeway, 50 drivers, QUICR on the neighbour model, {args.episodes} episodes x {args.repeats} "
          f"paired repetitions; median episode time per repetition, then the median over repetitions")
    print(f"learning loop {statistics.median(a for a, _, _ in rows) * 1e3:.1f} ms, raw libsumo with the same "
          f"lane changes {statistics.median(b for _, b, _ in rows) * 1e3:.1f} ms per episode; "
          f"overhead {ratio - 1:+.1%} (per repetition: {', '.join(f'{a / b - 1:+.1%}' for a, b, _ in rows)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
