"""Robustness of the learners' ranking: a grid over alpha, epsilon, T and the road set, at 50 and 500 drivers.

    python -m analysis.robustness            # the full grid (resumable); inserts the section into analysis/REPORT.md
    python -m analysis.robustness --quick    # seconds; writes OUT/data/robustness-quick/robustness_section.md only

The four learners of the seed (Q on the global reward, Local Q, QUICR, DL) are trained on
the abstract multi-step model for every cell of

* ``alpha`` in {0.1, 0.25, 0.5, 0.75, 1}, ``epsilon`` in {0.01, 0.05, 0.15}, ``T`` in {4, 8, 12};
* two road sets: the project's default (:data:`quicr_traffic.road.DEFAULT_WEIGHT`,
  ``DEFAULT_CAPACITY``) and ``unweighted``, the same capacities with every weight 1 --
  eq. 13 of the seed as printed, ``r = sum_j k_j exp(-k_j / c_j)``, which has no weights;
* 50 and 500 drivers (capacities scaled by ``n / 500``, the seed's scaling).

A seed's final performance is its mean ``G / G*`` over the last 10 % of episodes. Trial ``i``
of every learner and every (alpha, epsilon) of one (drivers, road set, T) sees the same
start roads and draws (common random numbers), so comparisons are paired by seed
(:func:`quicr_traffic.stats.paired_comparison`).

Each cell's four runs are one file ``DATA/n{drivers}/{roads}_T{T}_a{alpha}_e{epsilon}.npz``,
written atomically and skipped when present with the same budget, so an interrupted grid
resumes. When ``T < m - 1`` the optimum ``G*`` depends on each episode's start roads and
costs a DP of ``O(m n^2)``; it is computed once per start-road histogram for all runs that
share it (``train(episode_optimum=...)``), kept in ``DATA/n{drivers}/optimum_{roads}_T{T}.npz``,
and at 500 drivers only for the episodes the section reads (see :class:`Budget`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.markers import insert_between
from analysis.outline import number, title
from quicr_traffic.curves import window_size

ROOT = Path(__file__).resolve().parents[1]
START, END = "<!-- robustness:start -->", "<!-- robustness:end -->"
ALGORITHMS = ("q", "local", "quicr", "dl")
RIVALS = ("q", "local", "dl")
#: The cell of the project's defaults (seed Sec. 4.1: alpha 0.5, epsilon 0.05; T = 8; default roads).
DEFAULT_CELL = {"alpha": 0.5, "epsilon": 0.05, "horizon": 8, "roads": "default"}
RUN_SEED = 0
FINAL_FRACTION = 0.1
#: A seed-mean curve "falls" when its final value is this far below its peak (printed in the section).
FALL = 0.02
#: A learner "has converged" when its mean over the last 10 % moved less than this from the 10 % before.
DRIFT = 0.01


def road_sets() -> dict[str, tuple[tuple[float, ...], tuple[float, ...]]]:
    """Name -> (capacity at 500 drivers, weight) of the two road sets of the grid."""
    from quicr_traffic.road import DEFAULT_CAPACITY, DEFAULT_WEIGHT

    return {"default": (DEFAULT_CAPACITY, DEFAULT_WEIGHT), "unweighted": (DEFAULT_CAPACITY, (1.0,) * len(DEFAULT_CAPACITY))}


@dataclass(frozen=True)
class Budget:
    """What the grid runs."""

    runs: dict[int, tuple[int, int]]
    """drivers -> (seeds, episodes) of every cell."""
    alphas: tuple[float, ...] = (0.1, 0.25, 0.5, 0.75, 1.0)
    epsilons: tuple[float, ...] = (0.01, 0.05, 0.15)
    horizons: tuple[int, ...] = (4, 8, 12)
    roads: tuple[str, ...] = ("default", "unweighted")
    optimum_every: dict[int, int] = field(default_factory=dict)
    """drivers -> when not every road is reachable, G* of every k-th episode only (plus all of
    the last 10 %, where the final value is read); 1 (all) when absent."""

    def cells(self) -> list[tuple[int, str, int, float, float]]:
        """``(drivers, roads, T, alpha, epsilon)`` of every cell, grouped so cells sharing G* are adjacent."""
        return [(n, r, t, a, e) for n in self.runs for r in self.roads for t in self.horizons
                for a in self.alphas for e in self.epsilons]


FULL = Budget(runs={50: (16, 2000), 500: (6, 1000)}, optimum_every={500: 20})
QUICK = Budget(runs={50: (3, 100), 500: (2, 20)}, alphas=(0.5, 1.0), epsilons=(0.05,), horizons=(4, 8),
               optimum_every={500: 10})


# --------------------------------------------------------------------------- running the grid


def problem_for(drivers: int, roads: str, horizon: int):
    """The abstract multi-step problem of one grid cell."""
    from quicr_traffic.road import RoadProblem, RoadSet

    capacity, weight = road_sets()[roads]
    return RoadProblem(RoadSet(capacity, weight).scaled(drivers), drivers=drivers, kind="multi-step", horizon=horizon)


def needed_episodes(episodes: int, every: int) -> np.ndarray:
    """Mask of the episodes whose ``G*`` the section reads: every ``every``-th, episode 0 and the last 10 %."""
    mask = np.zeros(episodes, dtype=bool)
    mask[::every] = True
    mask[episodes - final_count(episodes):] = True
    return mask


def final_count(episodes: int) -> int:
    """Episodes the final value averages: the last 10 %, at least 1."""
    return max(1, round(FINAL_FRACTION * episodes))


class SharedOptimum:
    """``G*`` of episodes by start-road histogram, shared by every run on one problem.

    The reach-limited optimum depends on the multiset of start roads only. ``for_run`` gives
    the per-episode callable of one ``train`` call: it counts episodes (``train`` calls it
    in episode order, trial by trial) and answers NaN for the episodes outside ``needed``.
    """

    def __init__(self, problem, needed: np.ndarray, path: Path | None = None):
        from quicr_traffic.optimum import EpisodeOptimum

        self.inner, self.needed, self.path, self.m = EpisodeOptimum(problem), needed, path, problem.m
        self.cache: dict[bytes, float] = {}
        if path is not None and path.exists():
            saved = np.load(path)
            self.cache = {row.tobytes(): float(v) for row, v in zip(saved["keys"], saved["values"])}
        self.computed = 0

    def for_run(self):
        calls = iter(range(sys.maxsize))

        def optimum(starts: np.ndarray) -> float:
            if not self.needed[next(calls) % self.needed.size]:
                return math.nan
            key = np.bincount(starts, minlength=self.m).astype(np.int64).tobytes()
            if key not in self.cache:
                self.cache[key] = self.inner(starts)
                self.computed += 1
            return self.cache[key]

        return optimum

    def save(self) -> None:
        if self.path is None or not self.computed:
            return
        keys = np.array([np.frombuffer(k, dtype=np.int64) for k in self.cache], dtype=np.int64)
        _atomic_savez(self.path, keys=keys, values=np.array(list(self.cache.values())))
        self.computed = 0


def _atomic_savez(path: Path, **arrays) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp.npz")
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, path)


def cell_path(data: Path, drivers: int, roads: str, horizon: int, alpha: float, epsilon: float) -> Path:
    return data / f"n{drivers}" / f"{roads}_T{horizon}_a{alpha:g}_e{epsilon:g}.npz"


def run_cell(problem, seeds: int, episodes: int, alpha: float, epsilon: float, optimum) -> dict[str, np.ndarray]:
    """The four learners on one cell: per-episode ``G/G*`` (NaN where G* was not computed) and final occupancy."""
    from quicr_traffic.learners import LearningConfig, train

    config = LearningConfig(epsilon=epsilon, alpha=alpha)
    out: dict[str, np.ndarray] = {}
    for algorithm in ALGORITHMS:
        result = train(problem, algorithm, episodes, seed=RUN_SEED, trials=seeds, config=config,
                       episode_optimum=optimum.for_run() if optimum is not None else None)
        out[f"perf_{algorithm}"] = (result.global_reward / result.optimum).astype(np.float32)
        out[f"occ_{algorithm}"] = result.occupancy[:, -final_count(episodes):].mean(axis=1).astype(np.float32)
    return out


def run_grid(budget: Budget, data: Path, workers: int | None = None, progress: bool = True) -> pd.DataFrame:
    """Run (or resume) every cell; returns one row per (cell, algorithm, seed) with its final value."""
    groups: dict[tuple[int, str, int], list[tuple[float, float]]] = {}
    for n, r, t, a, e in budget.cells():
        groups.setdefault((n, r, t), []).append((a, e))
    jobs = [(budget, data, key, cells) for key, cells in groups.items()]
    total = sum(len(c) for c in groups.values())
    bar = _bar(total, progress)
    started, computed = time.perf_counter(), 0
    if workers and workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers) as pool:
            for done, fresh in pool.map(_run_group, jobs):
                bar.update(done)
                computed += fresh
    else:
        for job in jobs:
            done, fresh = _run_group(job)
            bar.update(done)
            computed += fresh
    bar.close()
    if computed:
        # Wall time of the invocations that computed cells, summed over resumptions, per driver count.
        timing_file = data / "timing.json"
        timing = json.loads(timing_file.read_text()) if timing_file.exists() else {}
        key = ",".join(map(str, budget.runs))
        timing[key] = timing.get(key, 0.0) + time.perf_counter() - started
        timing_file.write_text(json.dumps(timing, indent=1))
    return load_grid(budget, data)


def wall_times(data: Path) -> dict[str, float]:
    """Seconds of wall time spent computing cells, keyed by the driver counts of the invocation."""
    path = data / "timing.json"
    return json.loads(path.read_text()) if path.exists() else {}


def _bar(total: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc="robustness grid", unit="cell", disable=not (enabled and sys.stderr.isatty()),
                file=sys.stderr)


def _run_group(job) -> int:
    budget, data, (n, roads, horizon), cells = job
    seeds, episodes = budget.runs[n]
    problem = problem_for(n, roads, horizon)
    shared = None
    if not problem.all_reachable:
        needed = needed_episodes(episodes, budget.optimum_every.get(n, 1))
        shared = SharedOptimum(problem, needed, data / f"n{n}" / f"optimum_{roads}_T{horizon}.npz")
    fresh = 0
    for alpha, epsilon in cells:
        path = cell_path(data, n, roads, horizon, alpha, epsilon)
        if path.exists():
            with np.load(path) as old:
                if int(old["seeds"]) == seeds and int(old["episodes"]) == episodes:
                    continue
        started = time.process_time()
        arrays = run_cell(problem, seeds, episodes, alpha, epsilon, shared)
        if shared is not None:
            shared.save()
        _atomic_savez(path, seeds=seeds, episodes=episodes, cpu_s=time.process_time() - started, **arrays)
        fresh += 1
    return len(cells), fresh


def load_grid(budget: Budget, data: Path) -> pd.DataFrame:
    """One row per (drivers, roads, T, alpha, epsilon, algorithm, seed): final, start, drift and the curve."""
    rows = []
    for n, roads, horizon, alpha, epsilon in budget.cells():
        with np.load(cell_path(data, n, roads, horizon, alpha, epsilon)) as z:
            episodes, cpu = int(z["episodes"]), float(z["cpu_s"])
            for algorithm in ALGORITHMS:
                perf = z[f"perf_{algorithm}"].astype(np.float64)
                occ = z[f"occ_{algorithm}"]
                k = final_count(episodes)
                half = episodes // 2
                # The scaling claims compare driver counts at one budget, the smallest of the grid: each run's final
                # over the last 10 % of its first `equal` episodes (α and ε are constant, so a run's first `equal`
                # episodes are the run that budget would give).
                equal = min(e for _, e in budget.runs.values())
                for seed in range(perf.shape[0]):
                    rows.append({
                        "drivers": n, "roads": roads, "horizon": horizon, "alpha": alpha, "epsilon": epsilon,
                        "algorithm": algorithm, "seed": seed,
                        "final": float(_nanmean(perf[seed, -k:])),
                        "before": float(_nanmean(perf[seed, -2 * k:-k])),
                        # Rule 1's final at half the budget, and the learner's own start (its first W episodes).
                        "half": float(_nanmean(perf[seed, max(0, half - k):half])),
                        "equal": float(_nanmean(perf[seed, equal - final_count(equal): equal])),
                        "start": float(perf[seed, 0]),
                        "top_road": int(np.argmax(occ[seed])), "top_share": float(occ[seed].max() / n),
                        "curve": perf[seed], "cpu_s": cpu / (len(ALGORITHMS) * perf.shape[0]),
                    })
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- statistics of the grid


CELL = ["drivers", "roads", "horizon", "alpha", "epsilon"]


def _better(finals: dict[str, np.ndarray]) -> bool:
    """QUICR's margin over the best rival (by mean) counts as better (:func:`evidence`): rule 1's re-read judge."""
    from quicr_traffic.stats import paired_comparison

    rival = max(RIVALS, key=lambda a: finals[a].mean())
    return evidence(finals["quicr"] - finals[rival], paired_comparison(finals["quicr"], finals[rival]).ci)["better"]


def _rule4(cell: pd.DataFrame, algorithm: str) -> float:
    """Rule 4 (rises, then falls; :func:`analysis.curves.rule4_word`) on one learner of a cell: 1 consistent, 0.5
    partly consistent, 0 not consistent, NaN no verdict or not testable (fewer than 12 seeds, too few for its
    held-out test; a sampled curve with gaps; a change straddling rule 4's line; no room to rise)."""
    from analysis import curves

    matrices = {a: np.stack(cell[cell["algorithm"] == a].sort_values("seed")["curve"].to_list()) for a in ALGORITHMS}
    if matrices[algorithm].shape[0] < 2 * curves.MIN_TEST_SEEDS or any(np.isnan(m).any() for m in matrices.values()):
        return math.nan
    said = curves.rule4_word({a: curves.matrix_stats(m, a) for a, m in matrices.items()}, algorithm, curves.word)
    return {"**consistent**": 1.0, "**partly consistent**": 0.5, "**not consistent**": 0.0}.get(said, math.nan)


def random_level(drivers: int, roads: str, horizon: int) -> float | None:
    """The exact random level of a cell (:func:`analysis.curves.random_level`), or None where G* varies with each
    episode's start roads (T < m − 1, not every road reachable), which has no one level."""
    from analysis import curves
    from quicr_traffic.optimum import optimal_allocation

    problem = problem_for(drivers, roads, horizon)
    if not problem.all_reachable:
        return None
    cap, wts = problem.roads.arrays()
    utility, _ = problem.roads.tables(drivers)
    return curves.random_level(drivers, utility, optimal_allocation(drivers, cap, wts).value)


def cell_summary(grid: pd.DataFrame) -> pd.DataFrame:
    """Per cell: each learner's mean final, QUICR's margin over the best rival with its paired 95 % CI, whether
    QUICR has learned (:func:`analysis.curves.learned`, against the exact random level; at T = 4, each seed's
    episode 0), each learner's mean final at the grid's smallest budget (the scaling claims'), and whether the
    margin is settled (rule 1, :func:`analysis.curves.settle`), each learner's second-half gain (rule 1's budget
    test), rule 4 on Local Q and DL, and Local Q's fall from its peak by the looser test of :data:`FALL`."""
    from analysis import curves
    from quicr_traffic.stats import paired_comparison

    rows = []
    for key, cell in grid.groupby(CELL, sort=True):
        by = {a: cell[cell["algorithm"] == a].sort_values("seed") for a in ALGORITHMS}
        finals = {a: v["final"].to_numpy() for a, v in by.items()}
        halves = {a: v["half"].to_numpy() for a, v in by.items()}
        row = dict(zip(CELL, key))
        row |= {a: float(v.mean()) for a, v in finals.items()}
        row |= {f"{a}_equal": float(v["equal"].mean()) for a, v in by.items()}
        # The exact random level where G* is one number; at T = 4 (G* per episode) the seeds' episode 0 stands for it.
        level = random_level(*key[:3])
        row["random"] = float(cell["start"].mean()) if level is None else level
        row["random_exact"] = level is not None
        rival = max(RIVALS, key=lambda a: finals[a].mean())
        pc = paired_comparison(finals["quicr"], finals[rival])
        row |= {"rival": rival, "margin": pc.difference, "lo": pc.ci[0], "hi": pc.ci[1], "p": pc.p_value, "n": pc.n}
        row |= evidence(finals["quicr"] - finals[rival], pc.ci)
        row["winner"] = max(ALGORITHMS, key=lambda a: finals[a].mean())
        # A sampled curve (G* of every k-th episode) may have no episode at half the budget: no budget test there.
        halves = {a: v for a, v in halves.items() if np.isfinite(v).all()}
        for a in ALGORITHMS:
            mine = by[a]
            row[f"drift_{a}"] = float((mine["final"] - mine["before"]).mean())
            gain = curves.compare(finals[a], halves[a]) if a in halves else None
            row[f"gain_{a}"] = gain.difference if gain is not None else math.nan
            row[f"rising_{a}"] = a in halves and curves.rising(finals[a], halves[a])
            row[f"falling_{a}"] = gain is not None and bool(gain.ci[1] < -curves.MARGIN)
        row["quicr_learned"] = curves.learned("QUICR", finals["quicr"],
                                              by["quicr"]["start"].to_numpy() if level is None else level).ok
        settled, _ = curves.settle(_better, finals, halves)
        row["unsettled"] = settled is None
        # The seed's "QUICR ends highest": its margin counts, QUICR has learned, and rule 1 leaves it standing.
        row["highest"] = bool(settled) and row["quicr_learned"]
        row["local_rule4"], row["dl_rule4"] = _rule4(cell, "local"), _rule4(cell, "dl")
        local = np.stack(by["local"]["curve"].to_list())
        curve = _blocks(_nanmean(local, axis=0))
        row["local_peak"] = float(np.nanmax(curve))
        # The looser "rises, then falls": the seed-mean peak clears the random level and the end is below the peak.
        row["local_falls"] = bool(row["local_peak"] > row["random"] + FALL and row["local"] < row["local_peak"] - FALL)
        q = cell[cell["algorithm"] == "q"].sort_values("seed")
        row["q_gain_lo"] = paired_comparison(q["final"].to_numpy(), q["start"].to_numpy()).ci[0]
        rows.append(row)
    return pd.DataFrame(rows)


#: Below this many seeds a bootstrap CI is too rough to call a cell (6 seeds at 500 drivers): there, a margin
#: counts when every seed's difference has its sign (the sign-flip test's own floor, 2/2^n, is then 0.031).
SIGN_AGREEMENT_BELOW = 10


def evidence(differences: np.ndarray, ci: tuple[float, float]) -> dict:
    """Whether a cell's margin counts as QUICR better or worse, and by which evidence.

    With at least :data:`SIGN_AGREEMENT_BELOW` seeds: the paired 95 % CI excludes 0. With fewer:
    every seed's paired difference has the same sign (sign agreement, ``k/n`` seeds positive).
    """
    n = differences.size
    positive = int((differences > 0).sum())
    if n >= SIGN_AGREEMENT_BELOW:
        return {"better": bool(ci[0] > 0), "worse": bool(ci[1] < 0), "evidence": "CI"}
    return {"better": positive == n, "worse": int((differences < 0).sum()) == n, "evidence": f"{positive}/{n} seeds > 0"}


def _blocks(curve: np.ndarray, count: int = 100) -> np.ndarray:
    """Means over ``count`` consecutive blocks of episodes (NaN-aware: sparse G* at 500 drivers, T = 4)."""
    size = max(1, curve.size // count)
    return _nanmean(curve[: curve.size // size * size].reshape(-1, size), axis=1)


def _nanmean(values: np.ndarray, axis=None):
    """``np.nanmean`` without the warning on all-NaN slices (sparse G*), which give NaN."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(values, axis=axis)


#: The claims' tests on a cell summary: (holds, undecided) per cell, undecided being rule 1's or rule 4's no verdict;
#: rule 4's rows add a third, the cells where it is partly consistent (only the test seeds' mean falls).
def _claim_tests() -> dict:
    learned = "QUICR has learned"
    return {
        f"QUICR ends highest (its margin counts: CI > 0, or every seed > 0 below 10 seeds; {learned}; rule 1 leaves it "
        "standing)": lambda s: (s["highest"], s["unsettled"]),
        f"QUICR ends highest or tied (its margin does not count as worse; {learned})":
            lambda s: (~s["worse"] & s["quicr_learned"], None),
        # The seed's sentence is Q "learns slowly", which rule 5 reads on episodes to 90 %; this row compares mean
        # finals, so its label says that it reads the sentence on final performance instead.
        "Q ends below QUICR (mean final: the seed's \"learns slowly\" read on final performance here, not on rule "
        f"5's episodes to 90 %; {learned})": lambda s: ((s["q"] < s["quicr"]) & s["quicr_learned"], None),
        "Q improves on its start (paired 95 % CI of final − episode 0 > 0)": lambda s: (s["q_gain_lo"] > 0, None),
        "Local Q rises, then falls (rule 4: a held-out early peak, its rise and fall each with a CI above 0.05 and "
        "p < 0.05; 12 seeds or more)": lambda s: (s["local_rule4"] == 1, s["local_rule4"].isna(),
                                                 s["local_rule4"] == 0.5),
        f"Local Q rises, then falls (a looser test: seed-mean peak > random + {FALL}, final < peak − {FALL}; no "
        "held-out seeds, no CI)": lambda s: (s["local_falls"], None),
        "Local Q ends above random (the exact random level; at T = 4, where G* varies with each episode's start "
        "roads, the seeds' mean episode 0)": lambda s: (s["local"] > s["random"], None),
        f"Local Q ends below QUICR ({learned})": lambda s: ((s["local"] < s["quicr"]) & s["quicr_learned"], None),
        f"DL ends below QUICR (\"similar problems\" to Local Q, read as ending below; {learned})":
            lambda s: ((s["dl"] < s["quicr"]) & s["quicr_learned"], None),
        "DL rises, then falls (\"similar problems\" to Local Q, read by rule 4; 12 seeds or more)":
            lambda s: (s["dl_rule4"] == 1, s["dl_rule4"].isna(), s["dl_rule4"] == 0.5),
    }


def rule4_cells(summary_csv: Path, algorithm: str = "local", drivers: int = 50, roads: str = "default") -> str:
    """Rule 4 on ``algorithm`` over the grid's cells at ``drivers`` on ``roads`` (from the section's cell table), in
    one phrase for a row that reads rule 4 at the default cell alone; "" when the table is absent."""
    if not summary_csv.exists():
        return ""
    cells = pd.read_csv(summary_csv)
    column = f"{algorithm}_rule4"
    if column not in cells:
        return ""
    sel = cells[(cells["drivers"] == drivers) & (cells["roads"] == roads)][column]
    if sel.empty:
        return ""
    return (f"across the robustness grid's {len(sel)} cells at {drivers} drivers on the {roads} roads (α, ε and T "
            f"varied, section {number('robustness')}), rule 4 gives consistent in {int((sel == 1).sum())}, partly "
            f"consistent in {int((sel == 0.5).sum())}, no verdict in {int(sel.isna().sum())} and not consistent in "
            f"{int((sel == 0).sum())}")


def claims(summary: pd.DataFrame) -> pd.DataFrame:
    """The seed's Sec. 5.2 claims, tested in every cell; one row per (claim, drivers): cells where it holds, where
    rule 1 or rule 4 leaves it undecided, and where the failing cells lie."""
    rows = []
    for name, test in _claim_tests().items():
        for (n, roads), sel in summary.groupby(["drivers", "roads"]):
            held, open_, *part = test(sel)
            held = held.astype(bool)
            open_ = pd.Series(False, index=sel.index) if open_ is None else open_.astype(bool)
            partly = part[0].astype(bool) if part else pd.Series(False, index=sel.index)
            rows.append({"claim": name, "drivers": n, "roads": roads, "holds in": f"{int(held.sum())} / {len(sel)}",
                         "in part (rule 4: only the mean falls)": str(int(partly.sum())) if part else "—",
                         "undecided (rule 1 or rule 4: no verdict)": int(open_.sum()),
                         "fails at": _where_fails(sel[~held & ~open_ & ~partly])})
    return pd.DataFrame(rows)


def _where_fails(sel: pd.DataFrame, limit: int = 4) -> str:
    if sel.empty:
        return "—"
    parts = []
    for name, values in (("T", sel["horizon"]), ("α", sel["alpha"]), ("ε", sel["epsilon"])):
        counts = values.value_counts()
        parts.append(f"{name} " + "/".join(f"{v:g}×{c}" for v, c in sorted(counts.items())))
    return "; ".join(parts)


def scaling_claims(summary: pd.DataFrame) -> pd.DataFrame:
    """The seed's scaling claims (Sec. 5.2), cell by cell from 50 to 500 drivers, on the learners' finals at the
    grid's smallest budget (``{learner}_equal``: both sizes at one episode count)."""
    if set(summary["drivers"]) != {50, 500}:
        return pd.DataFrame()
    key = ["roads", "horizon", "alpha", "epsilon"]
    small = summary[summary["drivers"] == 50].set_index(key)
    large = summary[summary["drivers"] == 500].set_index(key)
    rows = []
    for roads in sorted(set(summary["roads"])):
        s, big = small.xs(roads, level="roads"), large.xs(roads, level="roads")
        rows += [
            {"claim": "QUICR improves from 50 to 500 drivers", "roads": roads,
             "holds in": f"{int((big['quicr_equal'] > s['quicr_equal']).sum())} / {len(s)}"},
            {"claim": "Q falls from 50 to 500 drivers", "roads": roads,
             "holds in": f"{int((big['q_equal'] < s['q_equal']).sum())} / {len(s)}"},
            {"claim": "Local Q stays within ±0.05 from 50 to 500 drivers", "roads": roads,
             "holds in": f"{int(((big['local_equal'] - s['local_equal']).abs() <= 0.05).sum())} / {len(s)}"},
        ]
    return pd.DataFrame(rows)


FACTORS = (("roads", "road set"), ("horizon", "T"), ("alpha", "α"), ("epsilon", "ε"))


def factor_table(summary: pd.DataFrame) -> pd.DataFrame:
    """Per driver count and level of one factor, averaged over the other factors' cells: each learner's
    mean final, QUICR's mean margin and how many of those cells have its CI above or below 0."""
    rows = []
    for n, sel in summary.groupby("drivers"):
        for factor, label in FACTORS:
            for level, g in sel.groupby(factor):
                rows.append({
                    "drivers": n, "factor": label, "level": level if isinstance(level, str) else f"{level:g}",
                    **{a: float(g[a].mean()) for a in ALGORITHMS},
                    "mean margin": float(g["margin"].mean()),
                    "CI > 0": f"{int((g['lo'] > 0).sum())} / {len(g)}", "CI < 0": f"{int((g['hi'] < 0).sum())} / {len(g)}",
                })
    return pd.DataFrame(rows)


def strongest_factor(table: pd.DataFrame, drivers: int) -> tuple[str, float]:
    """The factor whose levels' mean margins spread most at ``drivers``, and that spread."""
    sel = table[table["drivers"] == drivers]
    spread = sel.groupby("factor")["mean margin"].agg(lambda m: m.max() - m.min())
    return str(spread.idxmax()), float(spread.max())


# --------------------------------------------------------------------------- figures


def _heat(ax, values: np.ndarray, alphas, epsilons, cmap, vmin, vmax, fmt="{:.2f}", marks=None, size=6.5):
    image = ax.imshow(values, cmap=cmap, vmin=vmin, vmax=vmax, aspect="auto", origin="lower")
    ax.set_xticks(range(len(alphas)), [f"{a:g}" for a in alphas], fontsize=7)
    ax.set_yticks(range(len(epsilons)), [f"{e:g}" for e in epsilons], fontsize=7)
    for i in range(values.shape[0]):
        for j in range(values.shape[1]):
            v = values[i, j]
            if not np.isfinite(v):
                continue
            shade = (v - vmin) / (vmax - vmin) if vmax > vmin else 0.5
            dark = shade < 0.55 if cmap == "viridis" else abs(shade - 0.5) > 0.32  # diverging: both ends are dark
            colour = "white" if dark else "black"
            text = fmt.format(v) + (marks[i][j] if marks is not None else "")
            ax.text(j, i, text, ha="center", va="center", fontsize=size, color=colour)
    return image


def fig_performance(summary: pd.DataFrame, budget: Budget, drivers: int):
    """Final G/G* of each learner: rows learners, columns (road set, T), cells (epsilon, alpha)."""
    from quicr_traffic.plots import COLORS, LABELS
    from analysis.canvas import pyplot as _pyplot

    plt = _pyplot()
    sel = summary[summary["drivers"] == drivers]
    cols = [(r, t) for r in budget.roads for t in budget.horizons]
    vmin = float(np.floor(sel[list(ALGORITHMS)].min().min() * 20) / 20)
    fig, axes = plt.subplots(len(ALGORITHMS), len(cols), figsize=(2.9 * len(cols) + 1.2, 2.0 * len(ALGORITHMS) + 0.8),
                             squeeze=False, constrained_layout=True)
    image = None
    for i, algorithm in enumerate(ALGORITHMS):
        for j, (roads, horizon) in enumerate(cols):
            ax = axes[i, j]
            part = sel[(sel["roads"] == roads) & (sel["horizon"] == horizon)]
            grid = part.pivot(index="epsilon", columns="alpha", values=algorithm).reindex(
                index=list(budget.epsilons), columns=list(budget.alphas)).to_numpy()
            image = _heat(ax, grid, budget.alphas, budget.epsilons, "viridis", vmin, 1.0)
            if i == 0:
                ax.set_title(f"{roads} roads, T = {horizon}", fontsize=9)
            if j == 0:
                ax.set_ylabel(f"{LABELS[algorithm]}\nε", fontsize=9, color=COLORS[algorithm], fontweight="bold")
            if i == len(ALGORITHMS) - 1:
                ax.set_xlabel("α", fontsize=8)
    fig.colorbar(image, ax=axes, shrink=0.6, label="final G / G* (mean over seeds)")
    seeds, episodes = budget.runs[drivers]
    fig.suptitle(f"Final performance, {drivers} drivers ({seeds} seeds × {episodes} episodes)", fontsize=11)
    return fig


def fig_margin(summary: pd.DataFrame, budget: Budget):
    """QUICR minus the best rival: rows (drivers, road set), columns T; '+'/'−' where the 95 % CI excludes 0."""
    from analysis.canvas import pyplot as _pyplot

    plt = _pyplot()
    rows = [(n, r) for n in budget.runs for r in budget.roads]
    bound = float(max(0.05, np.ceil(summary["margin"].abs().max() * 20) / 20))
    fig, axes = plt.subplots(len(rows), len(budget.horizons), figsize=(3.6 * len(budget.horizons) + 1.2, 2.3 * len(rows) + 0.8),
                             squeeze=False, constrained_layout=True)
    letter = {"q": "Q", "local": "L", "dl": "D"}
    image = None
    for i, (n, roads) in enumerate(rows):
        for j, horizon in enumerate(budget.horizons):
            ax = axes[i, j]
            part = summary[(summary["drivers"] == n) & (summary["roads"] == roads) & (summary["horizon"] == horizon)]
            part = part.set_index(["epsilon", "alpha"])
            values = np.full((len(budget.epsilons), len(budget.alphas)), np.nan)
            marks = [["" for _ in budget.alphas] for _ in budget.epsilons]
            for y, e in enumerate(budget.epsilons):
                for x, a in enumerate(budget.alphas):
                    if (e, a) not in part.index:
                        continue
                    r = part.loc[(e, a)]
                    values[y, x] = r["margin"]
                    sign = "+" if r["better"] else ("−" if r["worse"] else "")
                    marks[y][x] = f"{sign}\n{letter[r['rival']]}"
            image = _heat(ax, values, budget.alphas, budget.epsilons, "PuOr", -bound, bound, fmt="{:+.2f}",
                          marks=marks, size=9)
            for y in range(values.shape[0]):
                for x in range(values.shape[1]):
                    if marks[y][x].startswith(("+", "−")):
                        # A thick frame inset in the cell, so that it is not read as the grid between cells.
                        ax.add_patch(plt.Rectangle((x - 0.44, y - 0.44), 0.88, 0.88, fill=False, lw=3.0,
                                                   color="black", zorder=5))
            ax.set_title(f"{n} drivers, {roads} roads, T = {horizon}", fontsize=11)
            ax.set_xlabel("α", fontsize=10)
            ax.set_ylabel("ε", fontsize=10)
            ax.tick_params(labelsize=9)
    fig.colorbar(image, ax=axes, shrink=0.6, label="QUICR − best rival, final G / G*")
    fig.suptitle(f"QUICR's margin over the best rival; letter: the rival, Q / L(ocal) / D(L)\nboxed, +/−: the margin "
                 f"counts (a paired 95 % CI that excludes 0; below {SIGN_AGREEMENT_BELOW} seeds, every seed's difference "
                 "of that sign)", fontsize=11)
    return fig


def fig_curves(grid: pd.DataFrame, budget: Budget, window: int = 20):
    """Learning curves at the default alpha/epsilon/T on both road sets and both sizes (convergence check)."""
    from quicr_traffic.plots import COLORS, LABELS
    from analysis.canvas import pyplot as _pyplot

    plt = _pyplot()
    panels = [(n, r) for n in budget.runs for r in budget.roads]
    fig, axes = plt.subplots(len(budget.runs), len(budget.roads), figsize=(4.6 * len(budget.roads) + 1.8, 3.4 * len(budget.runs)),
                             squeeze=False, constrained_layout=True)
    cell = grid[(grid["alpha"] == DEFAULT_CELL["alpha"]) & (grid["epsilon"] == DEFAULT_CELL["epsilon"])
                & (grid["horizon"] == DEFAULT_CELL["horizon"])]
    for ax, (n, roads) in zip(axes.flat, panels):
        sel = cell[(cell["drivers"] == n) & (cell["roads"] == roads)]
        start = float(sel["start"].mean()) if len(sel) else math.nan
        for algorithm in ALGORITHMS:
            curves = np.stack(sel[sel["algorithm"] == algorithm]["curve"].to_list())
            smooth = pd.DataFrame(curves.T).rolling(window, min_periods=1).mean().to_numpy().T  # trailing
            mean, sd = smooth.mean(axis=0), smooth.std(axis=0)
            x = np.arange(mean.size)
            ax.plot(x, mean, color=COLORS[algorithm], lw=1.3, label=LABELS[algorithm])
            ax.fill_between(x, mean - sd, mean + sd, color=COLORS[algorithm], alpha=0.2, lw=0)
        ax.axhline(start, color="black", ls="--", lw=0.9, label="random (episode 0)")
        ax.set_title(f"{n} drivers, {roads} roads", fontsize=9)
        ax.set_xlabel("episode")
        ax.set_ylabel("G / G*")
        ax.grid(alpha=0.3)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside right center", fontsize=8)
    fig.suptitle(f"Learning at α = {DEFAULT_CELL['alpha']}, ε = {DEFAULT_CELL['epsilon']}, T = {DEFAULT_CELL['horizon']}",
                 fontsize=10)
    return fig


# --------------------------------------------------------------------------- the section


#: Resolution of the section's figures (``plots.save`` writes 120 dpi; the report asks for >= 200).
DPI = 200


def save_figure(fig, path: Path) -> Path:
    """Write ``fig`` as a PNG at :data:`DPI`, then close it."""
    from analysis.canvas import pyplot as _pyplot

    fig.savefig(path, dpi=DPI)
    _pyplot().close(fig)
    return path


def _table(frame: pd.DataFrame) -> str:
    """A DataFrame as Markdown: floats to 3 decimals, grid coordinates (α, ε) as written."""
    def cell(v, column) -> str:
        if isinstance(v, (float, np.floating)):
            if not np.isfinite(v):
                return "—"
            return f"{v:g}" if column in ("alpha", "epsilon", "α", "ε") else f"{v:.3f}"
        return str(v)

    head = "| " + " | ".join(map(str, frame.columns)) + " |"
    rule = "|" + "|".join("---" for _ in frame.columns) + "|"
    body = ["| " + " | ".join(cell(v, c) for v, c in zip(row, frame.columns)) + " |" for row in frame.itertuples(index=False)]
    return "\n".join([head, rule, *body])


def _cell(summary: pd.DataFrame, **where) -> pd.Series | None:
    sel = summary
    for k, v in where.items():
        sel = sel[sel[k] == v]
    return None if sel.empty else sel.iloc[0]


def _pair(grid: pd.DataFrame, a: str, b: str, **where) -> str:
    from quicr_traffic.stats import paired_comparison

    sel = grid
    for k, v in where.items():
        sel = sel[sel[k] == v]
    if sel.empty:
        return "not run"
    x = sel[sel["algorithm"] == a].sort_values("seed")["final"].to_numpy()
    y = sel[sel["algorithm"] == b].sort_values("seed")["final"].to_numpy()
    return f"{a} {x.mean():.3f} vs {b} {y.mean():.3f}: {paired_comparison(x, y).text()}"


def write_section(grid: pd.DataFrame, budget: Budget, figures: Path, quick: bool, wall: dict[str, float]) -> str:
    """The section's Markdown; figures go to ``figures``."""
    figures.mkdir(parents=True, exist_ok=True)
    prefix = "robustness_quick" if quick else "robustness"
    summary = cell_summary(grid)
    cmd = "python -m analysis.robustness" + (" --quick" if quick else "")
    cpu = grid["cpu_s"].sum()
    budget_text = "; ".join(f"{n} drivers: {s} seeds × {e} episodes" for n, (s, e) in budget.runs.items())
    cells = len(summary)
    lines = [START, title("robustness", "Robustness of the ranking: α, ε, T and the road set"), ""]
    lines += [
        f"**What was run** (`{cmd}`, {cells} cells × 4 learners): α ∈ {{{', '.join(f'{a:g}' for a in budget.alphas)}}}, "
        f"ε ∈ {{{', '.join(f'{e:g}' for e in budget.epsilons)}}}, T ∈ {{{', '.join(map(str, budget.horizons))}}}, "
        f"road sets {', '.join(budget.roads)}, on the abstract multi-step model; {budget_text}; run seed {RUN_SEED}, "
        "trial i of every learner and cell seeing the same start roads and draws (common random numbers). "
        f"Learning CPU time {cpu / 60:.1f} core-minutes, measured per cell (process time, one worker); wall time "
        + ("; ".join(f"{k} drivers {v / 60:.1f} min" for k, v in wall.items()) or "not recorded")
        + " on this shared 2-core machine (cells on disk are not re-run). "
        "**Final** = each seed's mean G/G* over the last 10 % of episodes; a cell's value is the mean over seeds. "
        "**Margin** = QUICR − the rival (Q, Local Q or DL) with the highest mean in that cell, paired by seed: "
        "`quicr_traffic.stats.paired_comparison`, a percentile bootstrap 95 % CI of the mean paired difference "
        "(10,000 resamples) and a two-sided sign-flip test (exact for n ≤ 16). "
        f"With {cells} cells, about 5 % of cells would show a CI excluding 0 by chance if nothing differed; "
        "no multiplicity correction is applied, and the rival is chosen after seeing the means, which favours it slightly.",
        "",
    ]
    if 500 in budget.runs:
        from analysis.curves import MIN_SEEDS

        every = budget.optimum_every.get(500, 1)
        lines += [
            f"At 500 drivers the budget is {budget.runs[500][0]} seeds × {budget.runs[500][1]} episodes, "
            "cut to fit the CPU budget (one 500-driver run costs ten times a 50-driver one per episode); at T = 4, "
            f"where G* depends on each episode's start roads (a DP of 58 ms at 500 drivers), G* was computed for every "
            f"{every}th episode and every episode of the last 10 %, so the final values are exact and the curves sampled."
            + (f" With {budget.runs[500][0]} seeds (below rule 1's {MIN_SEEDS}) the 500-driver cells and the scaling "
               "claims that read them are **descriptions, not verdicts**: a cell's margin is counted by sign "
               "agreement of every seed, and no claim of this section enters the verdict table."
               if budget.runs[500][0] < MIN_SEEDS else ""),
            "",
        ]
    lines += [
        "**Where the defaults come from.** α = 0.5 and ε = 0.05 are the seed's (Sec. 4.1: \"in the traffic congestion "
        "experiment ε was set to 0.05 … The learning rate was set to 0.5\"); the seed's update equations are written "
        "for α = 1 (its footnote 2), which is why α = 1 is in the grid. The seed gives **no** horizon and **no** road "
        "numbers for traffic. T = 8 is the project's choice (`scenarios/traffic_50.toml`, README \"Default road set\"): "
        "with 9 roads on a line, T = m − 1 = 8 is the shortest horizon at which every road is reachable from every "
        "start, so G* is one number (`quicr_traffic/optimum.py`); T = 4 leaves most roads out of reach and T = 12 "
        "gives slack. The default road set (weights 1, 5, 10 repeated; capacities 167, 83, 33, 17, 9, 17, 33, 83, 167 "
        "× n/500) is attributed in the README and `quicr_traffic/road.py` to \"the lane domain of the "
        "difference-rewards literature\", with no citation in the repository; the seed's Sec. 5 describes capacities "
        "c_j and weights w_j but its eq. 13, `r = Σ_j k_j exp(−k_j/c_j)`, has no weight. "
        "**The second road set, `unweighted`,** is that equation as printed: the same capacities, every w_j = 1. "
        "It removes the weight structure the seed blames for Local Q's Tragedy of the Commons (\"the drivers start "
        "overusing the roads with high weighting\"), so it tests whether the claims need it; in the default set the "
        "widest road (8) is also a weight-10 road, at the end of the line.",
        "",
    ]

    # convergence
    save_figure(fig_curves(grid, budget), figures / f"{prefix}_curves.png")
    lines += [f"![learning curves at the default cell](figures/{prefix}_curves.png)", "",
              "*G/G* per episode at α = 0.5, ε = 0.05, T = 8 on both road sets and sizes: a trailing 20-episode mean "
              "of each seed's curve, then the mean (line) and ± σ over seeds (band); dashed: the random level "
              "(episode 0, where every learner's Q-table is zero).*", ""]
    from analysis.curves import MARGIN

    drift_rows = []
    for n in budget.runs:
        sel = summary[summary["drivers"] == n]
        drift_rows.append({"drivers": n, "cells": len(sel), **{
            f"{a}: still rising / falling": f"{int(sel[f'rising_{a}'].sum())} / {int(sel[f'falling_{a}'].sum())} "
                                            f"(largest |gain| {sel[f'gain_{a}'].abs().max():.3f})" for a in ALGORITHMS}})
    moving = int((summary["rising_quicr"] | summary["falling_quicr"]).sum())
    lines += [f"**Convergence: rule 1's budget test in every cell.** A learner's gain is each seed's final minus its "
              "final at half the budget (the 10 % of episodes that ends there), paired over seeds; it is still rising "
              f"(falling) where the gain's 95 % CI lies above +{MARGIN} (below −{MARGIN}). QUICR is still moving in "
              f"{moving} of {cells} cells. The claim \"QUICR ends highest\" below is read again in every cell with "
              "each still-rising learner's finals raised by its gain once more, and a cell where that changes it is "
              f"counted as undecided ({int(summary['unsettled'].sum())} of {cells} cells).", "",
              _table(pd.DataFrame(drift_rows)), ""]

    # heatmaps
    for n in budget.runs:
        name = f"{prefix}_performance_n{n}.png"
        save_figure(fig_performance(summary, budget, n), figures / name)
        lines += [f"![final performance, {n} drivers](figures/{name})", "",
                  f"*{n} drivers: each learner's final G/G* (mean over {budget.runs[n][0]} seeds of each seed's mean "
                  "over the last 10 % of episodes), per road set and T (columns) and learner (rows); within a panel "
                  "ε rises upward and α rightward.*", ""]
    save_figure(fig_margin(summary, budget), figures / f"{prefix}_margin.png")
    lines += [f"![QUICR's margin](figures/{prefix}_margin.png)", "",
              "*QUICR's final G/G* minus the best rival's (the rival with the highest mean in the cell, letter "
              "Q / L / D); boxed cells (a thick black frame inside the cell) and +/− mark a margin that counts: at 16 seeds a paired 95 % bootstrap CI that "
              f"excludes 0, below {SIGN_AGREEMENT_BELOW} seeds (500 drivers) every seed's difference of that sign.*", ""]

    # counts
    rows = []
    for (n, roads), sel in summary.groupby(["drivers", "roads"]):
        rows.append({
            "drivers": n, "roads": roads, "cells": len(sel),
            "QUICR best (mean)": int((sel["winner"] == "quicr").sum()),
            "evidence": "paired 95 % CI" if (sel["evidence"] == "CI").all() else "sign agreement of every seed",
            "QUICR better": int(sel["better"].sum()),
            "of them, QUICR learned and settled": int(sel["highest"].sum()),
            "no difference": int((~sel["better"] & ~sel["worse"]).sum()),
            "QUICR worse": int(sel["worse"].sum()),
            "better but by < 0.01": int((sel["better"] & (sel["margin"] < 0.01)).sum()),
            "margin range": f"{sel['margin'].min():+.3f} … {sel['margin'].max():+.3f}",
            "best rival (cells)": ", ".join(f"{a} {c}" for a, c in sel["rival"].value_counts().items()),
        })
    excludes = (summary["lo"] > 0) | (summary["hi"] < 0)
    agree = int((excludes == (summary["p"] < 0.05)).sum())
    floors = "; ".join(f"{n} drivers (n = {budget.runs[n][0]}): {2 / 2 ** budget.runs[n][0]:.2g}" for n in budget.runs
                       if budget.runs[n][0] <= 16)
    lines += ["**QUICR against the best rival, cell counts.**", "", _table(pd.DataFrame(rows)), "",
              f"The bootstrap CI and the sign-flip test (p < 0.05) agree on significance in {agree} of {len(summary)} "
              f"cells. The smallest p the exact sign-flip test can give is 2/2^n ({floors}): at "
              f"{min(s for s, _ in budget.runs.values())} seeds a cell is significant only when every seed's "
              "difference has the same sign.", ""]

    lines += ["**The seed's claims, cell by cell** (Sec. 5.2; \"fails at\" counts the failing cells by T, α and ε). A "
              "claim that QUICR ends above a rival holds in a cell only where QUICR has also learned there (rule 2's "
              "learned test of the Scope: its final above the exact random level; at T = 4, where G* varies with each "
              "episode's start roads, above each seed's episode 0); rule 4 needs 12 seeds for its held-out tests, so "
              "at 500 drivers (6 seeds) it decides no cell, and it leaves undecided a cell where its rise or its drop "
              "straddles its line.", "",
              _table(claims(summary)), ""]
    sc = scaling_claims(summary)
    if not sc.empty:
        equal = min(e for _, e in budget.runs.values())
        lines += [f"**Scaling claims, cell by cell (50 → 500 drivers, same road set, T, α, ε), at equal budgets:** "
                  f"every run's final read at episode {equal:,}, the smallest budget of the grid (the mean G/G* over "
                  f"the last 10 % of its first {equal:,} episodes; α and ε are constant, so those episodes are the run "
                  "that budget would give).", "", _table(sc), ""]

    # the three fragility points, re-measured
    base = dict(roads="default", horizon=8, epsilon=0.05, drivers=50)
    lines += ["**Three fragile points, re-measured** (50 drivers, default roads, T = 8; paired by seed):", ""]
    lines.append(f"- α = 1, ε = 0.05: {_pair(grid, 'quicr', 'q', alpha=1.0, **base)}.")
    lines.append(f"- α = 0.5, ε = 0.01: {_pair(grid, 'local', 'q', alpha=0.5, **(base | {'epsilon': 0.01}))}; "
                 f"{_pair(grid, 'q', 'dl', alpha=0.5, **(base | {'epsilon': 0.01}))}.")
    lines.append(f"- α = 0.1, ε = 0.05: {_pair(grid, 'dl', 'q', alpha=0.1, **base)}.")
    lines.append("")

    # sensitivity of the project's defaults
    rows = []
    for n in budget.runs:
        for roads in budget.roads:
            for horizon in budget.horizons:
                r = _cell(summary, drivers=n, roads=roads, horizon=horizon, alpha=0.5, epsilon=0.05)
                if r is None:
                    continue
                rows.append({"drivers": n, "roads": roads, "T": horizon, "random": r["random"],
                             **{a: r[a] for a in ALGORITHMS}, "order": order(r),
                             "QUICR − best rival [95 % CI]": f"{r['margin']:+.3f} [{r['lo']:+.3f}, {r['hi']:+.3f}] vs {r['rival']}"})
    lines += ["**Sensitivity of the project's choices** (α = 0.5, ε = 0.05; T and road set varied; final G/G*, "
              "mean over seeds):", "", _table(pd.DataFrame(rows)), ""]

    factors = factor_table(summary)
    lines += ["**By factor** (each row averages the cells at one level of one factor over every level of the others; "
              "final G/G* and QUICR's margin over the best rival):", "", _table(factors), ""]

    lines += _verdict_paragraph(summary, factors)

    # the full table
    full = summary[CELL + ["random", *ALGORITHMS, "rival"]].copy()
    full["margin [95 % CI]"] = [f"{m:+.3f} [{lo:+.3f}, {hi:+.3f}]" for m, lo, hi in zip(summary["margin"], summary["lo"], summary["hi"])]
    full["p"] = [f"{p:.2g}" for p in summary["p"]]
    full["QUICR learned"] = ["yes" if x else "no" for x in summary["quicr_learned"]]
    # Rule 1's budget test per cell: the still-rising learners with their gains, and whether the margin stands.
    full["rule 1: still rising (gain)"] = [
        ", ".join(f"{a} {r[f'gain_{a}']:+.3f}" for a in ALGORITHMS if r[f"rising_{a}"]) or "—"
        for _, r in summary.iterrows()]
    full["rule 1: margin settled"] = ["no" if x else "yes" for x in summary["unsettled"]]
    lines += ["<details><summary>Every cell (final G/G*, mean over seeds; QUICR's margin over the best rival; QUICR's "
              "learned test; rule 1's budget test)</summary>",
              "", _table(full), "", "</details>", "", END]
    return "\n".join(lines) + "\n"


def order(row: pd.Series) -> str:
    """The learners of one cell from best to worst mean final, e.g. ``quicr > q > dl > local``."""
    return " > ".join(sorted(ALGORITHMS, key=lambda a: -row[a]))


def _verdict_paragraph(summary: pd.DataFrame, factors: pd.DataFrame) -> list[str]:
    """The short paragraph on where the seed's claims hold, written from the counts."""
    out = ["**Where the seed's claims hold and where they do not.**", ""]
    for (n, roads), sel in summary.groupby(["drivers", "roads"]):
        better, worse = int(sel["highest"].sum()), int(sel["worse"].sum())
        tied = len(sel) - int(sel["better"].sum()) - worse
        by_t = ", ".join(f"T = {t}: {int(g['highest'].sum())}/{len(g)}" for t, g in sel.groupby("horizon"))
        by_a = ", ".join(f"α = {a:g}: {int(g['highest'].sum())}/{len(g)}" for a, g in sel.groupby("alpha"))
        lost = int((sel["better"] & ~sel["highest"]).sum())
        how = "by the paired CI" if (sel["evidence"] == "CI").all() else "by every seed's sign"
        falls = int(sel["local_falls"].sum())
        rule4 = (f"by rule 4 in {int((sel['local_rule4'] == 1).sum())} of {len(sel)} cells, by the looser test in {falls}"
                 if sel["local_rule4"].notna().any() else
                 f"by the looser test in {falls} of {len(sel)} cells (rule 4 decides none at these seeds)")
        out.append(
            f"- **{n} drivers, {roads} roads:** QUICR is best ({how}, having learned, rule 1 settled) in {better} of "
            f"{len(sel)} cells" + (f" ({lost} more where its margin counts but it has not learned or rule 1 leaves it "
                                   "open)" if lost else "")
            + f", tied with the best rival in {tied} and worse in {worse} (by T: {by_t}; by α: {by_a}). "
            f"Local Q rises and falls {rule4}; DL's mean final below QUICR's in "
            f"{int((sel['dl'] < sel['quicr']).sum())} and Q's in {int((sel['q'] < sel['quicr']).sum())} (means alone; "
            "the claims table's rows also need QUICR to have learned: "
            f"{int(((sel['dl'] < sel['quicr']) & sel['quicr_learned']).sum())} and "
            f"{int(((sel['q'] < sel['quicr']) & sel['quicr_learned']).sum())})."
        )
    weak = summary[~summary["highest"]]
    if not weak.empty:
        out.append("- **Cells where QUICR does not end highest** (margin over the best rival, 95 % CI; and why, where "
                   "its margin counts): "
                   + "; ".join(f"{r.drivers} drivers, {r.roads}, T = {r.horizon}, α = {r.alpha:g}, ε = {r.epsilon:g}: "
                               f"{r.margin:+.3f} [{r.lo:+.3f}, {r.hi:+.3f}] vs {r.rival}"
                               + ("" if not r.better else " (QUICR has not learned)" if not r.quicr_learned
                                  else " (rule 1: not settled)") for r in weak.itertuples()) + ".")
    for n, sel in summary.groupby("drivers"):
        by_alpha = factors[(factors["drivers"] == n) & (factors["factor"] == "α")].set_index("level")
        closest = {a: sel.loc[(sel["quicr"] - sel[a]).idxmin()] for a in RIVALS}
        falls = sel.groupby("alpha")["local_falls"].agg(["sum", "size"])
        held4 = sel.assign(held=sel["local_rule4"] == 1).groupby("alpha")["held"].agg(["sum", "size"])
        name, spread = strongest_factor(factors, n)
        out.append(
            f"- **{n} drivers, what moves the ranking:** QUICR's mean margin varies most with {name} (spread "
            f"{spread:.3f} between its levels' means, table above). QUICR's mean final is "
            + ", ".join(f"{by_alpha.loc[f'{a:g}', 'quicr']:.3f} at α = {a:g}" for a in sorted(sel["alpha"].unique()))
            + "; Q's is " + ", ".join(f"{by_alpha.loc[f'{a:g}', 'q']:.3f}" for a in sorted(sel["alpha"].unique()))
            + ". Each rival's best cell against QUICR (smallest QUICR − rival): "
            + "; ".join(f"{a} {r[a]:.3f} vs QUICR {r['quicr']:.3f} ({r['roads']}, T = {r['horizon']}, α = {r['alpha']:g}, "
                        f"ε = {r['epsilon']:g})" for a, r in closest.items())
            + ". Local Q's rise-and-fall by the looser test shows in "
            + ", ".join(f"{int(f['sum'])}/{int(f['size'])} cells at α = {a:g}" for a, f in falls.iterrows())
            + ("; by rule 4 in " + ", ".join(f"{int(f['sum'])}/{int(f['size'])} at α = {a:g}"
                                              for a, f in held4.iterrows()) if sel["local_rule4"].notna().any() else "")
            + "."
        )
    out.append("")
    return out


def report_section(out: Path, quick: bool, workers: int | None) -> str:
    """The section as ``python -m analysis`` includes it: data in ``out/data/robustness[-quick]``, figures in ``out/figures``."""
    budget = QUICK if quick else FULL
    data = out / "data" / ("robustness-quick" if quick else "robustness")
    grid = run_grid(budget, data, workers)
    cell_summary(grid).to_csv(data / "summary.csv", index=False)  # the Tragedy section reads its unweighted cells
    return write_section(grid, budget, out / "figures", quick, wall_times(data))


def insert(report: Path, section: str) -> None:
    """Put ``section`` into ``report`` between the markers, or before the learning rules' section if they are absent."""
    insert_between(report, section, START, END, before=title("rules", "").rstrip())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m analysis.robustness", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny grid; writes the section to DATA/robustness_section.md only")
    parser.add_argument("--out", type=Path, default=ROOT / "analysis", help="folder of REPORT.md and figures/")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default 1)")
    parser.add_argument("--drivers", type=int, nargs="+", default=None, help="only these driver counts (50 and/or 500)")
    args = parser.parse_args(argv)
    budget = QUICK if args.quick else FULL
    if args.drivers:
        unknown = sorted(set(args.drivers) - set(budget.runs))
        if unknown:
            parser.error(f"--drivers must be among {sorted(budget.runs)}, got {unknown}")
        budget = Budget(runs={n: budget.runs[n] for n in args.drivers}, alphas=budget.alphas, epsilons=budget.epsilons,
                        horizons=budget.horizons, roads=budget.roads, optimum_every=budget.optimum_every)
    data = args.out / "data" / ("robustness-quick" if args.quick else "robustness")
    grid = run_grid(budget, data, args.workers)
    section = write_section(grid, budget, args.out / "figures", args.quick, wall_times(data))
    (data / "robustness_section.md").write_text(section, encoding="utf-8")
    cell_summary(grid).to_csv(data / "summary.csv", index=False)
    if not args.quick and not args.drivers:
        insert(args.out / "REPORT.md", section)
        print(f"robustness: inserted into {args.out / 'REPORT.md'}", file=sys.stderr)
    print(section)
    return 0


if __name__ == "__main__":
    sys.exit(main())
