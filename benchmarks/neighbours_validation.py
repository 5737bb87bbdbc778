"""The neighbour-aware model against SUMO on the allocations that matter, beside the per-lane table.

Validation allocations, each measured on fresh SUMO seeds (not the calibration's), placed with no
lane changes and measured over the settled interval, as the calibration and the episodes are:

* ``near``: the ``--near`` allocations of highest model ``G`` (the region the optimum and QUICR reach);
* ``learned``: the final allocations of learner runs, read from results folders' ``episodes.parquet``
  (``--results``; the last ``--last`` training episodes of each run, distinct allocations).

It prints, per set and per model (neighbour-aware and the per-lane table), the correlation of
predicted and measured ``G`` and the relative mean absolute error, and writes the rows to ``--out``.

    python benchmarks/neighbours_validation.py --neighbours calibration/neighbours.csv \
        [--results R1 R2 ...] [--near 120] [--seeds 12] [--workers 2] [--out validation.csv]
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import pandas as pd

from quicr_traffic.calibration import load_calibration
from quicr_traffic.neighbours import compositions, load_neighbours
from quicr_traffic.paths import packaged_networks
from quicr_traffic.rewards import reward_tables, table_utility
from quicr_traffic.scenario import load_scenario
from quicr_traffic.sumo.neighbours import measure_allocations

def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--neighbours", type=Path, required=True, help="a neighbours.csv of calibrate --neighbours")
    parser.add_argument("--results", type=Path, nargs="*", default=[], help="results folders of sumo_freeway runs")
    parser.add_argument("--last", type=int, default=20, help="final training episodes read per run")
    parser.add_argument("--near", type=int, default=120, help="allocations of highest model G (0: none)")
    parser.add_argument("--seeds", type=int, default=12, help="fresh SUMO seeds per allocation (the same for all)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("neighbours-validation.csv"))
    args = parser.parse_args()

    started = time.perf_counter()
    s = load_scenario("sumo_freeway", calibration=False)
    table = load_neighbours(args.neighbours)
    model, n = table.model, table.drivers
    m = model.lanes
    ones = np.ones(m)
    every = compositions(n, m)
    g_model = model.utility(every, ones)
    near = every[np.argsort(-g_model, kind="stable")[: args.near]]
    sets = {"near": near} if args.near > 0 else {}
    learned = []
    for folder in args.results:
        episodes = pd.read_parquet(folder / "episodes.parquet")
        train = episodes[episodes.get("phase", "train") == "train"] if "phase" in episodes else episodes
        cols = [f"k_{j}" for j in range(m)]
        for _, run in train.groupby(["algorithm", "seed"]):
            last = run[run["episode"] >= run["episode"].max() - args.last + 1]
            learned += [tuple(r) for r in last[cols].to_numpy().tolist()]
    if learned:
        sets["learned"] = np.array(sorted(set(learned)), dtype=np.int64)

    lane_table = load_calibration(packaged_networks() / "freeway3_n50_calibration.csv").speed_table(n)
    lane_utility = reward_tables(n, ones, ones, speed=lane_table)[0]
    config = replace(s.sumo.config(n), gui=False)
    fresh = list(range(9000, 9000 + args.seeds))
    rows = []
    for name, allocations in sets.items():
        # No replays: only the factual G is compared.
        parts = np.array_split(allocations, min(args.workers, len(allocations)))
        with ProcessPoolExecutor(len(parts), mp_context=get_context("spawn")) as pool:
            jobs = [pool.submit(measure_allocations, config, p, fresh, horizon=s.episode.horizon, replays=False)
                    for p in parts]
            samples = pd.DataFrame([r for j in jobs for r in j.result()])
        speeds = samples[[f"speed_{j}" for j in range(m)]].fillna(0.0).to_numpy()
        counts = samples[[f"count_{j}" for j in range(m)]].to_numpy()
        samples["measured_G"] = (counts * speeds).sum(axis=1)
        per_alloc = samples.groupby([f"count_{j}" for j in range(m)], sort=False)["measured_G"].agg(["mean", "std"])
        alloc = np.array(per_alloc.index.tolist(), dtype=np.int64)
        measured_g = per_alloc["mean"].to_numpy()
        predicted = {"neighbours": model.utility(alloc, ones), "per-lane table": table_utility(alloc, lane_utility)}
        noise = float(np.median(per_alloc["std"].to_numpy() / np.sqrt(args.seeds) / measured_g))
        for label, pred in predicted.items():
            r = float(np.corrcoef(pred, measured_g)[0, 1])
            mae = float(np.mean(np.abs(pred - measured_g) / measured_g))
            print(f"{name:8s} ({len(alloc):3d} allocations, {args.seeds} fresh seeds; median standard error of a "
                  f"measured mean {100 * noise:.1f} %)  {label:15s} r = {r:.3f}  relative MAE = {100 * mae:.2f} %")
        for a, g, pn, pl in zip(alloc, measured_g, predicted["neighbours"], predicted["per-lane table"]):
            rows.append({"set": name, **{f"k_{j}": int(a[j]) for j in range(m)}, "measured_G": g,
                         "neighbours_G": pn, "per_lane_G": pl})
    pd.DataFrame(rows).to_csv(args.out, index=False)
    print(f"{args.out}; {time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
