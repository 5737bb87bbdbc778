"""The freeway test bed's Tragedy as the package measures it: the settled interval, drivers without dawdling.

``benchmarks/freeway_design.py`` chose the design with SUMO's default car (imperfection 0.5);
measured rewards need imperfection 0 (``docs/sumo.md``). This re-finds, through the package's
own ``SumoRing`` and ``settle``, the selfish equilibrium (measured best-response dynamics from
three starts, seeds 1-4: a mover gets its new lane's mean speed) and the best allocation
(steepest ascent over single-driver moves from 22/14/14), then measures both on 12 fresh seeds.

    python benchmarks/freeway_settled.py [--imperfection 0]
"""

import argparse
import itertools
import time

import numpy as np

from quicr_traffic.paths import packaged_networks
from quicr_traffic.sumo import SumoConfig
from quicr_traffic.sumo.ring import SumoRing

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--imperfection", type=float, default=0.0, help="the drivers' Krauss sigma (0.5: SUMO's default)")
args = parser.parse_args()
net = packaged_networks() / "freeway3_n50.net.xml"
cfg = SumoConfig(network=net, route=("ab", "ba"), imperfection=None if args.imperfection == 0.5 else args.imperfection)
SEARCH_SEEDS = list(range(1, 5)); FINAL_SEEDS = list(range(100, 112))
cache: dict = {}
def measure(ring, alloc, seeds):
    key = (tuple(alloc), tuple(seeds))
    if key in cache: return cache[key]
    lanes = np.repeat(np.arange(3), alloc)
    tot, sp = [], []
    for s in seeds:
        ring.reset(lanes, episode_seed=s)
        for _ in range(8): ring.step(lanes)
        ring.settle()
        tot.append(ring.last_speeds.sum())
        sp.append([ring.last_speeds[lanes == j].mean() if (lanes == j).any() else 0.0 for j in range(3)])
    cache[key] = (np.array(tot), np.mean(sp, axis=0))
    return cache[key]
def moves(alloc):
    for a, b in itertools.permutations(range(3), 2):
        if alloc[a] > 0:
            new = list(alloc); new[a] -= 1; new[b] += 1
            yield a, b, tuple(new)
t0 = time.time()
with SumoRing(cfg, roads=3, drivers=50, seed=1) as ring:
    equilibria = set()
    for start in [(2, 24, 24), (17, 17, 16), (0, 25, 25)]:
        alloc = start
        for it in range(60):
            _, speed = measure(ring, alloc, SEARCH_SEEDS)
            gains = []
            for a, b, new in moves(alloc):
                _, new_speed = measure(ring, new, SEARCH_SEEDS)
                gains.append((new_speed[b] - speed[a], new))
            gain, best_move = max(gains)
            if gain <= 0:
                break
            alloc = best_move
        print("start", start, "-> equilibrium", alloc, "after", it, "moves; best deviation gain", round(gain, 3), flush=True)
        equilibria.add(alloc)
    best = (22, 14, 14)
    for it in range(60):
        g = measure(ring, best, SEARCH_SEEDS)[0].mean()
        cands = [(measure(ring, new, SEARCH_SEEDS)[0].mean(), new) for _, _, new in moves(best)]
        value, cand = max(cands)
        if value <= g: break
        best = cand
    print("best measured allocation", best, "after", it, "steps", flush=True)
    final_best = measure(ring, best, FINAL_SEEDS)[0]
    for eq in sorted(equilibria):
        tot = measure(ring, eq, FINAL_SEEDS)[0]
        r = tot / final_best
        print("equilibrium", eq, "G", tot.mean().round(1), "best", best, "G", final_best.mean().round(1),
              "ratio", r.mean().round(3), "+-", (r.std(ddof=1) / np.sqrt(len(r))).round(3), flush=True)
print("seconds", round(time.time() - t0))
