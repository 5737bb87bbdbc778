"""Design search for the periodic test bed ``sumo_freeway``: where do selfish drivers lose?

For each candidate design (lane speed limits, non-decreasing from the rightmost
lane 0 leftwards; metres of lane per driver; 50 homogeneous SUMO default cars)
the script

1. builds the loop with ``networks/make_freeway.py`` (netconvert);
2. **screens** it on a measured per-lane table ``v_j(k)``: one simulation per load
   ``k`` with ``k`` vehicles on *every* lane, the mean speed of lane ``j``'s drivers
   (linearly interpolated between the measured loads). On the table it finds the
   DP optimum of ``sum_j k_j v_j(k_j)`` and the selfish (Nash) allocations by best
   response dynamics from several starts: the *screen ratio*;
3. **verifies** the most promising designs (and controls) by direct simulation of
   whole allocations, on common seeds:
   - the *best measured allocation*: a local search on the measured total
     ``sum_i v_i`` (veh m/s), started at the table's DP optimum, moving one driver
     between any two lanes to the best improving neighbour until none improves;
   - the *selfish equilibria*: best-response dynamics on measured allocations,
     from the table's Nash and from other starts (all drivers spread evenly; all on
     the fastest lanes). At an allocation ``k`` a driver of lane ``j`` moving to
     lane ``l`` gets the mean speed of lane ``l``'s drivers in ``k - e_j + e_l``
     (drivers on a lane cannot overtake, so each one's mean speed is its lane's to
     within the change of its gap over the window); the largest strictly positive
     gain is taken, until no driver gains (a measured equilibrium) or a state
     repeats (reported as a cycle);
   - both end points are re-measured on fresh evaluation seeds, and the ratio
     ``total(equilibrium) / total(best)`` is reported with its standard error over
     the per-seed ratios.

Every simulation: SUMO default car (Krauss, 5 m, minGap 2.5 m, speed factor
normc(1, 0.1, 0.2, 2)), step 1 s, no teleports, lane-change mode 512, vehicles put
straight onto their lanes with ``vehicle.add(departLane, departPos, departSpeed=0)``
evenly spaced (lane ``j`` shifted by ``j/lanes`` of a spacing), warm-up then a
measurement window; a driver's speed is its distance travelled in the window
divided by the window.

Usage::

    python benchmarks/freeway_design.py            # the full search (~12 min on 2 free cores; 45 min at load 5-7)
    python benchmarks/freeway_design.py --quick    # a few designs, fewer seeds (~1.5 min on 2 free cores)
    python benchmarks/freeway_design.py --check    # the chosen design under overtake_right 0 / 1, and at 500
    python benchmarks/freeway_design.py --lane-changes  # lane-change completion on the chosen design
    python benchmarks/freeway_design.py --only 12/30/30@12  # screen and verify named designs
    python benchmarks/freeway_design.py --coupling # the lane-coupling table only

Plain libsumo + numpy. One libsumo simulation per process (``libsumo.load`` for
reruns); ``--workers`` processes (default 2, at most 2).
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import itertools
import math
import multiprocessing as mp
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "networks"))
import make_freeway  # noqa: E402

DRIVERS = 50

# --------------------------------------------------------------------------- #
# One simulation (runs inside a worker process)
# --------------------------------------------------------------------------- #
_STATE: dict = {"started": False}


def _sumo_args(net: str, seed: int, extra: tuple[str, ...] = ()) -> list[str]:
    return [
        "-n", net, "--step-length", "1", "--no-step-log", "true", "--seed", str(seed),
        "--time-to-teleport", "-1", "--no-warnings", "true", *extra,
    ]  # fmt: skip


def simulate(task: tuple) -> dict:
    """Run one allocation on one seed; returns per-lane mean driver speed and the total.

    ``task = (net, lap, alloc, seed, warm, meas, overtake_right, how)``, with
    ``overtake_right`` None (SUMO's default, 0) or 0/1 and ``how`` the way it is set:
    ``"param"`` (``vehicle.setParameter(v, "laneChangeModel.lcOvertakeRight", x)``)
    or ``"vtype"`` (a vType with the attribute ``lcOvertakeRight``).
    """
    import libsumo as ts

    net, lap, alloc, seed, warm, meas, overtake_right, how = task
    extra: tuple[str, ...] = ()
    vtype = "DEFAULT_VEHTYPE"
    if overtake_right is not None and how == "vtype":
        add = Path(tempfile.gettempdir()) / f"fw_vtype_{os.getpid()}_{int(overtake_right)}.add.xml"
        add.write_text(f'<additional><vType id="or" lcOvertakeRight="{int(overtake_right)}"/></additional>\n')
        extra = ("-a", str(add))
        vtype = "or"
    args = _sumo_args(net, seed, extra)
    if not _STATE["started"]:
        ts.start(["sumo", *args])
        _STATE["started"] = True
    else:
        ts.load(args)
    half = ts.lane.getLength("ab_0")
    junction = lap / 2 - half
    reps = int(40 * max(warm + meas, 1000) / lap) + 3  # no vehicle reaches the end of its route
    ts.route.add("r_ab", ["ab", "ba"] * reps)
    ts.route.add("r_ba", ["ba", "ab"] * reps)
    n = len(alloc)
    vehicles: list[tuple[str, int]] = []
    for j, k in enumerate(alloc):
        for i in range(k):
            p = (i + j / n) * lap / k
            if p < half - 0.5:
                route, pos = "r_ab", p
            else:
                route, pos = "r_ba", min(max(p - half - junction, 0.0), half - 0.5)
            v = f"v{j}_{i}"
            ts.vehicle.add(v, route, typeID=vtype, departLane=str(j), departPos=f"{pos:.2f}", departSpeed="0")
            ts.vehicle.setLaneChangeMode(v, 512)
            if overtake_right is not None and how == "param":
                ts.vehicle.setParameter(v, "laneChangeModel.lcOvertakeRight", str(int(overtake_right)))
            vehicles.append((v, j))
    ts.simulationStep(warm)
    present = set(ts.vehicle.getIDList())
    missing = sum(v not in present for v, _ in vehicles)
    d0 = {v: ts.vehicle.getDistance(v) for v, _ in vehicles if v in present}
    ts.simulationStep(warm + meas)
    sums = [0.0] * n
    counts = [0] * n
    moved = 0
    for v, j in vehicles:
        if v not in d0:
            continue
        moved += ts.vehicle.getLaneIndex(v) != j
        sums[j] += (ts.vehicle.getDistance(v) - d0[v]) / meas
        counts[j] += 1
    lane_mean = [s / c if c else float("nan") for s, c in zip(sums, counts)]
    return {"lane_mean": lane_mean, "total": sum(sums), "missing": missing, "moved": moved}


# --------------------------------------------------------------------------- #
# Measured allocations (pool + cache)
# --------------------------------------------------------------------------- #
class Evaluator:
    """Measures allocations of one design on given seeds, in parallel, with a cache."""

    def __init__(self, pool, net: str, lap: float, warm: int, meas: int, overtake_right=None, how="param"):
        self.pool, self.net, self.lap, self.warm, self.meas = pool, net, lap, warm, meas
        self.overtake_right, self.how = overtake_right, how
        self.cache: dict[tuple, dict] = {}
        self.sims = 0

    def measure(self, allocs: list[tuple[int, ...]], seeds: tuple[int, ...]) -> list[dict]:
        """For each allocation: ``{"lane": S x n lane mean speeds, "total": S totals}``."""
        todo = [(a, s) for a in allocs for s in seeds if (a, s) not in self.cache]
        todo = list(dict.fromkeys(todo))
        tasks = [(self.net, self.lap, a, s, self.warm, self.meas, self.overtake_right, self.how) for a, s in todo]
        for (a, s), out in zip(todo, self.pool.map(simulate, tasks, chunksize=1)):
            if out["missing"] or out["moved"]:
                print(f"  warning: {a} seed {s}: {out['missing']} not inserted, {out['moved']} changed lane")
            self.cache[(a, s)] = out
        self.sims += len(todo)
        res = []
        for a in allocs:
            outs = [self.cache[(a, s)] for s in seeds]
            res.append({
                "lane": np.array([o["lane_mean"] for o in outs], dtype=float),
                "total": np.array([o["total"] for o in outs], dtype=float),
            })
        return res


def moves(alloc: tuple[int, ...]):
    """All allocations reachable by moving one driver from lane j to lane l: (j, l, new)."""
    n = len(alloc)
    for j in range(n):
        if alloc[j] == 0:
            continue
        for l in range(n):
            if l != j:
                new = list(alloc)
                new[j] -= 1
                new[l] += 1
                yield j, l, tuple(new)


# --------------------------------------------------------------------------- #
# The table screen
# --------------------------------------------------------------------------- #
TABLE_LOADS = (1, 2, 3, 4, 6, 8, 10, 13, 16, 20, 24, 28, 33, 40, 50)


def table_from(ev: Evaluator, n: int, seeds: tuple[int, ...]) -> np.ndarray:
    """``v[j, k]`` for k = 0..DRIVERS: lane j's mean driver speed with k vehicles on every lane."""
    allocs = [tuple([k] * n) for k in TABLE_LOADS]
    res = ev.measure(allocs, seeds)
    loads = np.array(TABLE_LOADS, dtype=float)
    meas = np.array([r["lane"].mean(axis=0) for r in res])  # loads x n
    ks = np.arange(DRIVERS + 1, dtype=float)
    v = np.empty((n, DRIVERS + 1))
    for j in range(n):
        v[j] = np.interp(ks, loads, meas[:, j])
    v[:, 0] = v[:, 1]
    return v


def dp_optimum(v: np.ndarray, total: int = DRIVERS) -> tuple[float, tuple[int, ...]]:
    """Maximise sum_j k_j v_j(k_j) over allocations of ``total`` drivers (exact DP)."""
    n = v.shape[0]
    ks = np.arange(total + 1)
    flow = v[:, : total + 1] * ks
    best = np.full(total + 1, -np.inf)
    best[0] = 0.0
    choice = []
    for j in range(n):
        new = np.full(total + 1, -np.inf)
        arg = np.zeros(total + 1, dtype=int)
        for m in range(total + 1):
            cand = best[m - ks[: m + 1]] + flow[j, : m + 1]
            arg[m] = int(np.argmax(cand))
            new[m] = cand[arg[m]]
        best = new
        choice.append(arg)
    alloc = [0] * n
    m = total
    for j in reversed(range(n)):
        alloc[j] = int(choice[j][m])
        m -= alloc[j]
    return float(best[total]), tuple(alloc)


def table_nash(v: np.ndarray, start: tuple[int, ...]) -> tuple[int, ...]:
    """Best-response dynamics on the table (a congestion game: it converges)."""
    k = list(start)
    n = len(k)
    for _ in range(10_000):
        best_gain, best_move = 1e-9, None
        for j in range(n):
            if k[j] == 0:
                continue
            for l in range(n):
                if l != j:
                    gain = v[l, k[l] + 1] - v[j, k[j]]
                    if gain > best_gain:
                        best_gain, best_move = gain, (j, l)
        if best_move is None:
            return tuple(k)
        j, l = best_move
        k[j] -= 1
        k[l] += 1
    return tuple(k)


def starts(lane_speeds: tuple[float, ...], total: int = DRIVERS) -> dict[str, tuple[int, ...]]:
    """Named start allocations: spread evenly, all on the fastest lanes, all on lane 0."""
    n = len(lane_speeds)
    even = [total // n + (j < total % n) for j in range(n)]
    fast = [j for j in range(n) if lane_speeds[j] == max(lane_speeds)]
    on_fast = [0] * n
    for i in range(total):
        on_fast[fast[i % len(fast)]] += 1
    return {"even": tuple(even), "fastest": tuple(on_fast)}


def model_value(v: np.ndarray, alloc: tuple[int, ...]) -> float:
    return float(sum(k * v[j, k] for j, k in enumerate(alloc)))


# --------------------------------------------------------------------------- #
# Direct measurement: best allocation and selfish equilibria
# --------------------------------------------------------------------------- #
def local_search(ev: Evaluator, start: tuple[int, ...], seeds, max_iter: int) -> tuple[tuple[int, ...], float, int]:
    """Steepest ascent on the measured total over one-driver moves (common seeds)."""
    cur = start
    cur_val = ev.measure([cur], seeds)[0]["total"].mean()
    for it in range(max_iter):
        nbrs = [new for _, _, new in moves(cur)]
        vals = [r["total"].mean() for r in ev.measure(nbrs, seeds)]
        i = int(np.argmax(vals))
        if vals[i] <= cur_val:
            return cur, float(cur_val), it
        cur, cur_val = nbrs[i], vals[i]
    return cur, float(cur_val), max_iter


def br_dynamics(ev: Evaluator, start: tuple[int, ...], seeds, max_iter: int, step: int = 4) -> dict:
    """Best-response dynamics on measured allocations.

    At the current allocation every one-driver deviation j -> l is measured; its
    gain is lane l's mean driver speed in ``k - e_j + e_l`` minus lane j's in ``k``
    (common seeds). If no gain is positive, ``k`` is a measured equilibrium. Else
    the best deviation is applied, to ``min(step, k_j)`` drivers at once while the
    dynamics keep moving the same way (``step`` is halved, down to 1, whenever the
    next best deviation reverses the last one), so far starts converge in few
    steps. The test for an equilibrium is always the one-driver deviation.
    """
    cur = start
    seen = [cur]
    last = None
    max_gain = float("nan")
    for it in range(max_iter + 1):
        here = ev.measure([cur], seeds)[0]["lane"].mean(axis=0)
        devs = list(moves(cur))
        res = ev.measure([new for _, _, new in devs], seeds)
        gains = [r["lane"].mean(axis=0)[l] - here[j] for (j, l, _), r in zip(devs, res)]
        g = int(np.argmax(gains))
        max_gain = float(gains[g])
        if max_gain <= 0.0:
            return {"alloc": cur, "status": "equilibrium", "steps": it, "max_gain": max_gain}
        if it == max_iter:
            break
        j, l, _ = devs[g]
        if last == (l, j):
            step = max(1, step // 2)
        last = (j, l)
        new = list(cur)
        d = min(step, new[j])
        new[j] -= d
        new[l] += d
        cur = tuple(new)
        if cur in seen and step == 1:
            return {"alloc": cur, "status": f"cycle({len(seen) - seen.index(cur)})", "steps": it + 1,
                    "max_gain": max_gain}
        seen.append(cur)
    return {"alloc": cur, "status": "max_iter", "steps": max_iter, "max_gain": max_gain}


# --------------------------------------------------------------------------- #
# Designs
# --------------------------------------------------------------------------- #
LIMITS_FULL = (
    (30, 30, 30),  # control: identical lanes (congested branch only)
    (12, 20, 30),
    (20, 20, 30),
    (20, 30, 30),
    (12, 30, 30),
    (12, 12, 30),
    (12, 20, 30, 30),
    (12, 30, 30, 30),
    (12, 12, 30, 30),
    (12, 20, 20, 30, 30),
    (12, 12, 30, 30, 30),
    (12, 12, 12, 20, 20, 20, 30, 30, 30),
)
METRES_FULL = (8, 10, 12, 15, 20)
LIMITS_QUICK = ((30, 30, 30), (12, 20, 30), (12, 30, 30))
METRES_QUICK = (10, 20)


def fmt(a) -> str:
    return "/".join(str(int(x)) if float(x).is_integer() else f"{x:g}" for x in a)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="3 limit sets x 2 spacings, fewer seeds")
    p.add_argument("--coupling", action="store_true", help="only the lane-coupling table on the chosen design")
    p.add_argument("--lane-changes", action="store_true",
                   help="only the lane-change completion check on the chosen design")
    p.add_argument("--check", action="store_true",
                   help="only re-verify the chosen design under overtake_right 0 and 1, and its 500-driver scaling")
    p.add_argument("--workers", type=int, default=2, choices=(1, 2))
    p.add_argument("--warm", type=int, default=100, help="warm-up, s")
    p.add_argument("--meas", type=int, default=200, help="measurement window, s")
    p.add_argument("--table-seeds", type=int, default=None)
    p.add_argument("--search-seeds", type=int, default=None)
    p.add_argument("--eval-seeds", type=int, default=None)
    p.add_argument("--verify", type=int, default=None, help="how many designs to verify by direct simulation")
    p.add_argument("--csv", type=Path, default=None)
    p.add_argument("--only", nargs="+", default=None, metavar="LIMITS@M",
                   help="screen and verify only these designs, e.g. 12/30/30@12 (all of them are verified)")
    args = p.parse_args(argv)
    quick = args.quick
    t_seeds = args.table_seeds or 2
    s_seeds = args.search_seeds or (4 if quick else 6)
    e_seeds = args.eval_seeds or (6 if quick else 12)
    n_verify = args.verify if args.verify is not None else (2 if quick else 6)
    table_seeds = tuple(range(1000, 1000 + t_seeds))
    search_seeds = tuple(range(1, 1 + s_seeds))
    eval_seeds = tuple(range(100, 100 + e_seeds))
    out_csv = args.csv or (Path(tempfile.gettempdir()) / "freeway_design_quick.csv" if quick
                           else ROOT / "docs" / "sumo-freeway-design.csv")
    out_csv.parent.mkdir(parents=True, exist_ok=True)
    workdir = Path(tempfile.mkdtemp(prefix="freeway_design_"))
    t0 = time.time()
    print(f"# freeway design search, {_dt.datetime.now(_dt.timezone.utc):%Y-%m-%d %H:%M} UTC, "
          f"{DRIVERS} drivers, warm {args.warm} s, window {args.meas} s, seeds: table {table_seeds[0]}..+{t_seeds}, "
          f"search {search_seeds[0]}..+{s_seeds}, eval {eval_seeds[0]}..+{e_seeds}, workers {args.workers}")
    ctx = mp.get_context("fork")
    with ctx.Pool(args.workers, maxtasksperchild=None) as pool:
        if args.coupling:
            return coupling(pool, workdir, args)
        if args.lane_changes:
            return lane_changes(pool, workdir, args)
        if args.check:
            return check_design(pool, workdir, args, search_seeds, eval_seeds)
        limits = LIMITS_QUICK if quick else LIMITS_FULL
        metres = METRES_QUICK if quick else METRES_FULL
        designs = list(itertools.product(limits, metres))
        if args.only:
            designs = [(tuple(int(x) for x in d.split("@")[0].split("/")), int(d.split("@")[1])) for d in args.only]
            limits = (designs[0][0],)
            n_verify = len(designs)
        rows = []
        evs = {}
        # ---- screen
        print(f"{'design':<28} {'screen opt':>18} {'screen Nash':>18} {'ratio':>6} {'s':>5}")
        for lim, m in designs:
            t = time.time()
            lap = DRIVERS * m
            name = f"fw_{fmt(lim).replace('/', '-')}_m{m}"
            net = make_freeway.build_freeway(tuple(float(x) for x in lim), DRIVERS, float(m), workdir, name=name)
            ev = Evaluator(pool, str(net), lap, args.warm, args.meas)
            v = table_from(ev, len(lim), table_seeds)
            opt_val, opt = dp_optimum(v)
            nashes = {}
            for label, st in {**starts(lim), "opt": opt}.items():
                nashes[table_nash(v, st)] = label
            worst = min(nashes, key=lambda a: model_value(v, a))
            ratio = model_value(v, worst) / opt_val
            geo = make_freeway.check_geometry(net)
            row = {
                "lanes": len(lim), "limits": fmt(lim), "metres_per_driver": m, "lap_m": lap,
                "geometry_max_rel_diff": round(geo["max_rel_diff"], 4),
                "screen_opt_alloc": fmt(opt), "screen_opt_value": round(opt_val, 1),
                "screen_nash_allocs": " ".join(fmt(a) for a in nashes),
                "screen_nash_value": round(model_value(v, worst), 1), "screen_ratio": round(ratio, 4),
                "table_sims": ev.sims, "screen_s": round(time.time() - t, 1),
            }
            rows.append(row)
            evs[(lim, m)] = (ev, v, opt, nashes)
            print(f"{fmt(lim) + ' @' + str(m) + 'm':<28} {fmt(opt):>12} {opt_val:5.0f} {fmt(worst):>12} "
                  f"{model_value(v, worst):5.0f} {ratio:6.3f} {time.time() - t:5.1f}", flush=True)
        # ---- verify: the lowest screen ratios, plus the identical-lane control at its lowest ratio
        order = sorted(range(len(rows)), key=lambda i: rows[i]["screen_ratio"])
        chosen = order[:n_verify]
        ctrl = [i for i in order if rows[i]["limits"] == fmt(limits[0])]
        if ctrl and ctrl[0] not in chosen:
            chosen.append(ctrl[0])
        print("\n# direct verification (measured allocations, common seeds)")
        print(f"{'design':<28} {'best':>12} {'total':>7} {'equilibria (start: alloc status)':<60} "
              f"{'eq/best':>8} {'±se':>6} {'sims':>5} {'s':>5}")
        for i in chosen:
            row = rows[i]
            lim = tuple(int(x) for x in row["limits"].split("/"))
            ev, v, opt, nashes = evs[(lim, row["metres_per_driver"])]
            t = time.time()
            sims0 = ev.sims
            n = len(lim)
            big = n > 5
            best, _, ls_it = local_search(ev, opt, search_seeds, max_iter=4 if big else 10)
            eqs = {}
            st = {"table_nash": min(nashes, key=lambda a: model_value(v, a)), **starts(lim)}
            if big:
                st = {"table_nash": st["table_nash"]}
            for label, a in st.items():
                r = br_dynamics(ev, a, search_seeds, max_iter=6 if big else 16)
                eqs.setdefault(r["alloc"], []).append((label, r))
            # the best measured allocation also competes with every equilibrium end point
            cands = list(dict.fromkeys([best, *eqs]))
            ev_res = ev.measure(cands, eval_seeds)
            tot = {a: r["total"] for a, r in zip(cands, ev_res)}
            best_eval = max(cands, key=lambda a: tot[a].mean())
            parts, ratios, others = [], [], []
            for a, lst in eqs.items():
                per_seed = tot[a] / tot[best_eval]
                r = (per_seed.mean(), per_seed.std(ddof=1) / math.sqrt(len(per_seed)), a)
                # only converged end points are equilibria; cycles / unfinished runs are listed apart
                (ratios if lst[0][1]["status"] == "equilibrium" else others).append(r)
                parts.append(f"{'+'.join(lbl for lbl, _ in lst)}: {fmt(a)} {lst[0][1]['status']} "
                             f"({lst[0][1]['steps']} st, {per_seed.mean():.3f})")
            if not ratios:
                ratios = others  # no equilibrium reached: the ratio is flagged in the status text
            worst = min(ratios)
            bestr = max(ratios)
            row.update({
                "verified": True, "best_alloc": fmt(best_eval), "best_total_eval": round(tot[best_eval].mean(), 1),
                "best_total_sd_seed": round(tot[best_eval].std(ddof=1), 1), "local_search_steps": ls_it,
                "equilibria": "; ".join(parts),
                "eq_total_eval": round(float(tot[worst[2]].mean()), 1),
                "n_equilibria": sum(lst[0][1]["status"] == "equilibrium" for lst in eqs.values()),
            "ratio_eq_best": round(worst[0], 4), "ratio_se": round(worst[1], 4),
                "ratio_best_eq_best": round(bestr[0], 4),
                "verify_sims": ev.sims - sims0, "verify_s": round(time.time() - t, 1),
            })
            print(f"{row['limits'] + ' @' + str(row['metres_per_driver']) + 'm':<28} {fmt(best_eval):>12} "
                  f"{tot[best_eval].mean():7.1f} {'; '.join(parts):<60} {worst[0]:8.3f} {worst[1]:6.3f} "
                  f"{ev.sims - sims0:5d} {time.time() - t:5.1f}", flush=True)
        keys = list(dict.fromkeys(k for r in rows for k in r))
        with open(out_csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            w.writerows(rows)
        print(f"\nwrote {out_csv} ({len(rows)} designs); {sum(e[0].sims for e in evs.values())} simulations, "
              f"{time.time() - t0:.0f} s")
    return 0


# --------------------------------------------------------------------------- #
# Lane coupling under overtake_right 0 / 1
# --------------------------------------------------------------------------- #
def coupling(pool, workdir: Path, args) -> int:
    """Lane j's mean speed alone vs with its left / right neighbour loaded, lcOvertakeRight 0/1."""
    lim = tuple(make_freeway.DESIGN["lane_speeds"])
    m = make_freeway.DESIGN["metres_per_driver"]
    lap = DRIVERS * m
    net = make_freeway.build_freeway(lim, DRIVERS, m, workdir, name="fw_coupling")
    seeds = tuple(range(1, 1 + (args.search_seeds or 6)))
    n = len(lim)
    loads = (6, 16)  # the test lane's own load
    neighbour = (25, 35)  # the loaded neighbour's load
    print(f"# coupling on {fmt(lim)} @ {m} m/driver (lap {lap:.0f} m), seeds {seeds}, warm {args.warm} s, "
          f"window {args.meas} s; lane mean speed m/s, mean ± sd over seeds")
    print(f"{'lane (limit)':<13} {'k':>3} {'case':<26} {'OR=0 param':>14} {'OR=1 param':>14} {'OR=1 vType':>14}")
    rows = []
    for j in range(n):
        for k in loads:
            cases = [("alone", tuple(k if i == j else 0 for i in range(n)))]
            for side, nb in (("right", j - 1), ("left", j + 1)):
                if 0 <= nb < n:
                    for q in neighbour:
                        a = [0] * n
                        a[j], a[nb] = k, q
                        cases.append((f"+{q} on {side} (lane {nb}, {lim[nb]:g})", tuple(a)))
            for label, a in cases:
                cols = []
                for orr, how in ((0, "param"), (1, "param"), (1, "vtype")):
                    ev = Evaluator(pool, str(net), lap, args.warm, args.meas, overtake_right=orr, how=how)
                    x = ev.measure([a], seeds)[0]["lane"][:, j]
                    cols.append((x.mean(), x.std(ddof=1)))
                rows.append({"lane": j, "limit": lim[j], "k": k, "case": label, "alloc": fmt(a),
                             **{f"{c}_mean": round(x[0], 2) for c, x in zip(("or0", "or1", "or1_vtype"), cols)},
                             **{f"{c}_sd": round(x[1], 2) for c, x in zip(("or0", "or1", "or1_vtype"), cols)}})
                print(f"{j} ({lim[j]:g}){'':<7} {k:>3} {label:<26} "
                      + " ".join(f"{mu:7.2f} ± {sd:4.2f}" for mu, sd in cols), flush=True)
    out = args.csv or ROOT / "docs" / "sumo-freeway-coupling.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {out}")
    return 0


# --------------------------------------------------------------------------- #
# The chosen design under overtake_right 0 / 1, and at 500 drivers
# --------------------------------------------------------------------------- #
def check_design(pool, workdir: Path, args, search_seeds, eval_seeds) -> int:
    """Measured BR from the shipped equilibrium and local search from the shipped best, OR = 0 and 1."""
    lim = tuple(make_freeway.DESIGN["lane_speeds"])
    m = make_freeway.DESIGN["metres_per_driver"]
    eq0 = tuple(make_freeway.DESIGN["check_allocations"]["equilibrium"])
    best0 = tuple(make_freeway.DESIGN["check_allocations"]["best"])
    net = str(make_freeway.build_freeway(lim, DRIVERS, m, workdir, name="fw_check"))
    print(f"# check of {fmt(lim)} @ {m} m/driver: search seeds {search_seeds}, eval seeds {eval_seeds}")
    for orr in (0, 1):
        t = time.time()
        ev = Evaluator(pool, net, DRIVERS * m, args.warm, args.meas, overtake_right=orr, how="param")
        best, _, steps = local_search(ev, best0, search_seeds, max_iter=10)
        eq = br_dynamics(ev, eq0, search_seeds, max_iter=16)
        r = ev.measure([best, eq["alloc"]], eval_seeds)
        ratio = r[1]["total"] / r[0]["total"]
        print(f"overtake_right={orr}: best {fmt(best)} ({steps} steps) {r[0]['total'].mean():.1f}; "
              f"BR from {fmt(eq0)}: {fmt(eq['alloc'])} {eq['status']} (max gain {eq['max_gain']:.3f} m/s) "
              f"{r[1]['total'].mean():.1f}; ratio {ratio.mean():.3f} ± {ratio.std(ddof=1) / math.sqrt(len(ratio)):.3f}; "
              f"{ev.sims} sims, {time.time() - t:.0f} s", flush=True)
    # 500 drivers, same metres per driver: the two allocations scaled by 10 (no equilibrium test)
    t = time.time()
    big = 10 * DRIVERS
    net5 = str(make_freeway.build_freeway(lim, big, m, workdir, name="fw_check500"))
    ev = Evaluator(pool, net5, big * m, args.warm, args.meas)
    seeds = eval_seeds[:4]
    a_eq, a_best = tuple(10 * x for x in eq0), tuple(10 * x for x in best0)
    r = ev.measure([a_best, a_eq], seeds)
    ratio = r[1]["total"] / r[0]["total"]
    print(f"500 drivers (lap {big * m:.0f} m): {fmt(a_eq)} {r[1]['total'].mean():.0f} / {fmt(a_best)} "
          f"{r[0]['total'].mean():.0f} = {ratio.mean():.3f} ± {ratio.std(ddof=1) / math.sqrt(len(ratio)):.3f} "
          f"(seeds {seeds}); lane means eq {np.round(r[1]['lane'].mean(axis=0), 2)}, "
          f"best {np.round(r[0]['lane'].mean(axis=0), 2)}; {time.time() - t:.0f} s")
    return 0


# --------------------------------------------------------------------------- #
# Do requested lane changes complete within a decision interval?
# --------------------------------------------------------------------------- #
def _lc_run(task: tuple) -> dict:
    """From an allocation, every ``interval`` s ask ``movers`` random drivers for a +-1 change."""
    import libsumo as ts

    net, lap, alloc, seed, interval, duration, movers, decisions = task
    simulate((net, lap, alloc, seed, 100, 1, None, "param"))  # place and warm up (mode 512)
    rng = np.random.default_rng(seed)
    ids = sorted(ts.vehicle.getIDList())
    n = len(alloc)
    asked = done = 0
    for _ in range(decisions):
        want = {}
        for v in rng.choice(ids, size=movers, replace=False):
            lane = ts.vehicle.getLaneIndex(v)
            target = lane + int(rng.choice([-1, 1]))
            target = min(max(target, 0), n - 1) if target in (-1, n) else target
            if target == lane:
                target = lane + 1 if lane + 1 < n else lane - 1
            ts.vehicle.changeLane(v, target, float(duration))
            want[v] = target
        ts.simulationStep(ts.simulation.getTime() + interval)
        asked += len(want)
        done += sum(ts.vehicle.getLaneIndex(v) == t for v, t in want.items())
        for v in want:  # cancel what is left, so no request outlives its decision
            ts.vehicle.changeLane(v, ts.vehicle.getLaneIndex(v), 0.0)
    return {"asked": asked, "done": done, "present": len(ts.vehicle.getIDList()),
            "collisions": ts.simulation.getCollidingVehiclesNumber()}


def lane_changes(pool, workdir: Path, args) -> int:
    """Completion of requested +-1 changes on the chosen design, for a few interval / duration pairs."""
    lim = tuple(make_freeway.DESIGN["lane_speeds"])
    m = make_freeway.DESIGN["metres_per_driver"]
    lap = DRIVERS * m
    net = str(make_freeway.build_freeway(lim, DRIVERS, m, workdir, name="fw_lc"))
    seeds = tuple(range(1, 1 + (args.search_seeds or 6)))
    print(f"# lane-change completion on {fmt(lim)} @ {m} m/driver, 10 random +-1 requests per decision, "
          f"20 decisions, requests left over cancelled at the next decision, seeds {seeds}")
    print(f"{'start':<10} {'interval s':>10} {'duration s':>10} {'completed':>10} {'present':>8}")
    for label, alloc in make_freeway.DESIGN["check_allocations"].items():
        for interval, duration in ((5, 5), (10, 5), (10, 10), (20, 10)):
            tasks = [(net, lap, tuple(alloc), s, interval, duration, 10, 20) for s in seeds]
            out = pool.map(_lc_run, tasks, chunksize=1)
            frac = sum(o["done"] for o in out) / sum(o["asked"] for o in out)
            print(f"{label:<10} {interval:>10} {duration:>10} {100 * frac:9.1f}% {min(o['present'] for o in out):>8}",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
