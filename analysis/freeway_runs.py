"""The freeway study's runs and SUMO's own measurements, shared by its 50-driver and 500-driver parts.

:func:`run_learning` runs (or resumes) one scenario per reward source through
:func:`quicr_traffic.study.run_study`; :func:`final_allocations` reads each run's final
allocation; :func:`sumo_judgements` places allocations on the loop and measures them on common
SUMO seeds (the normaliser, the Tragedy and the placed-afresh score).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

ALGORITHMS = ("q", "local", "quicr", "dl", "per_driver")
REWARDS = ("model", "measured")
#: The seed's learners, whose claims get verdicts; per_driver is this project's extension.
JUDGED = ("q", "local", "quicr", "dl")
#: Who teaches the learners under each reward source, as the section says it.
TEACHER = {"model": "the model", "measured": "SUMO's measurements"}


@dataclass(frozen=True)
class Budget:
    """What the study runs."""

    seeds: int
    """Learning seeds per learner and reward source."""
    episodes: int
    """Episodes per run."""


def run_learning(budget: Budget, data: Path, workers: int | None, *, scenario: Callable[[str, Budget], object],
                 compute: bool = True, sources: tuple[str, ...] = REWARDS) -> dict:
    """Run (or resume) the learning runs; returns ``{rewards: (episodes, scenario, timing)}``.

    ``scenario(rewards, budget)`` gives each reward source's scenario, run into ``data/<rewards>``. With ``compute`` off, nothing runs: the finished runs in
    ``data`` are read as they are (a study stopped part-way is written up from what it finished,
    and rule 1 judges that).
    """
    from quicr_traffic.results import ResultStore
    from quicr_traffic.study import run_study

    out = {}
    for rewards in sources:
        s = scenario(rewards, budget)
        folder = data / rewards
        timing_file = folder / "timing.json"
        if not compute:
            with ResultStore(folder, s) as store:
                episodes, _ = store.assemble()
            if episodes.empty:
                continue
            timing = json.loads(timing_file.read_text()) if timing_file.exists() else {}
            out[rewards] = (episodes, s, timing)
            continue
        started = time.perf_counter()
        study = run_study(s, folder, workers=workers, plots=False, progress=True)
        if study.failed:
            raise SystemExit(f"freeway study: {study.failed} runs failed; see {folder / 'failures.csv'}")
        if study.computed or not timing_file.exists():
            # Only a pass that computed every run says how long the learning takes.
            timing_file.write_text(json.dumps({"learning_s": time.perf_counter() - started, "workers": workers,
                                               "computed": study.computed, "complete": study.skipped == 0}))
        out[rewards] = (study.episodes, s, json.loads(timing_file.read_text()))
    return out


def final_allocations(episodes: pd.DataFrame) -> pd.DataFrame:
    """Per (algorithm, seed), the mean allocation of the last 10 % of training episodes, rounded to
    whole drivers that still sum to the run's count (largest remainders), as ``k_0 ... k_{m-1}``."""
    from quicr_traffic.curves import FINAL_FRACTION
    from quicr_traffic.tables import training_rows

    rows = training_rows(episodes)
    n_episodes = int(rows["episode"].max()) + 1
    last = rows[rows["episode"] >= n_episodes - max(1, round(FINAL_FRACTION * n_episodes))]
    lanes = sorted((c for c in last.columns if c.startswith("k_")), key=lambda c: int(c[2:]))
    means = last.groupby(["algorithm", "seed"])[lanes].mean()
    drivers = int(last["drivers"].iloc[0])
    # Largest remainders; equal remainders go to the lower lane index (deterministic).
    out = []
    for key, mean in means.iterrows():
        whole = np.floor(mean.to_numpy()).astype(np.int64)
        short = drivers - int(whole.sum())
        whole[np.argsort(-(mean.to_numpy() - whole), kind="stable")[:short]] += 1
        out.append((*key, *whole))
    return pd.DataFrame(out, columns=["algorithm", "seed", *lanes]).set_index(["algorithm", "seed"])


def per_seed_scores(episodes: pd.DataFrame, placed: dict, best: float, *,
                    reference: float | None = None) -> pd.DataFrame:
    """Per (algorithm, seed), over the last 10 % of episodes: SUMO's score in the episodes
    (``sumo``), the final allocation placed afresh over ``best`` (``placed``), model ``G/G*``
    (``model``), the throughput in veh·km/h (``throughput``) and the allocation.

    ``sumo`` is the measured utility over each run's recorded normaliser, or over ``reference``
    when given (one reference measured for every run, as the 500-driver part does).
    """
    from analysis.ring_study import per_seed_final
    from quicr_traffic.curves import FINAL_FRACTION
    from quicr_traffic.tables import training_rows

    finals = per_seed_final(episodes).rename(columns={"measured": "sumo", "performance": "model"})
    rows = training_rows(episodes)
    n_episodes = int(rows["episode"].max()) + 1
    last = rows[rows["episode"] >= n_episodes - max(1, round(FINAL_FRACTION * n_episodes))]
    by_run = last.groupby(["algorithm", "seed"])
    finals["throughput"] = by_run["throughput"].mean()
    if reference is not None:
        finals["sumo"] = by_run["measured_utility"].mean() / reference
    allocations = final_allocations(episodes)
    finals["placed"] = [placed[tuple(int(x) for x in allocations.loc[key])] / best for key in finals.index]
    finals["allocation"] = ["/".join(map(str, allocations.loc[key])) for key in finals.index]
    return finals


def sumo_judgements(s, allocations: list[tuple[int, ...]], *, search: bool = True) -> dict:
    """The normaliser and the Tragedy, measured as the learners are judged, and ``allocations`` placed afresh.

    Every allocation is placed without lane changes and measured on the normaliser's own SUMO seeds
    (:data:`quicr_traffic.sumo.measure.SEARCH_SEEDS` of them, common to every allocation compared).
    With ``search`` off there is no best measured allocation (``best`` is None): the model optimum,
    measured on the same seeds (``optimum_measured``), is the one reference.
    """
    from quicr_traffic.neighbours import neighbour_optimum, selfish_equilibrium
    from quicr_traffic.rewards import objective_weights
    from quicr_traffic.sumo.measure import SEARCH_SEEDS, best_measured_allocation, measure_allocation, measure_seeds
    from quicr_traffic.sumo.training import open_backend

    (drivers,) = s.drivers.count
    roads = s.problem(drivers).roads
    weight = np.asarray(roads.weight, dtype=np.float64)
    judged = objective_weights(weight, s.sumo.objective)
    optimum = neighbour_optimum(roads.neighbours, drivers, weight)
    uniform = np.full(len(weight), drivers // len(weight))
    uniform[: drivers - int(uniform.sum())] += 1
    selfish = selfish_equilibrium(roads.neighbours, uniform)
    seeds = measure_seeds(s.learning.seed, SEARCH_SEEDS)
    with open_backend(s, roads=len(weight), drivers=drivers, seed=1) as backend:
        def measure(occupancy) -> float:
            return measure_allocation(backend, occupancy, horizon=s.episode.horizon, weight=judged, seeds=seeds,
                                      settle=s.sumo.settle)[0]

        best = (best_measured_allocation(backend, optimum.occupancy, horizon=s.episode.horizon, weight=judged,
                                         seeds=seeds, settle=s.sumo.settle) if search else None)
        started = time.perf_counter()
        placed = {tuple(int(x) for x in a): measure(a) for a in dict.fromkeys(allocations)}
        modelled = {a: float(roads.neighbours.utility(np.asarray(a), judged)) for a in placed}
        selfish_measured = measure(selfish)
        optimum_measured = best.start_value if best is not None else measure(optimum.occupancy)
        # What one allocation on all the seeds costs (the search, cached per process, is not timed).
        measured = len(placed) + 1 + (best is None)
        seconds = (time.perf_counter() - started) / measured
    return {
        "seeds": len(seeds), "best": best, "model_optimum": optimum, "selfish": selfish,
        "selfish_model": float(roads.neighbours.utility(selfish, weight)), "selfish_measured": selfish_measured,
        "optimum_measured": optimum_measured, "placed": placed, "modelled": modelled,
        "seconds_per_allocation": seconds,
    }


def model_agreement(judged: dict) -> dict:
    """How well the neighbour model's ``G`` predicts SUMO's on the allocations placed afresh:
    their count ``n``, Pearson's ``r`` and the mean relative absolute error ``mae`` (a fraction)."""
    keys = list(judged["placed"])
    measured = np.array([judged["placed"][k] for k in keys])
    modelled = np.array([judged["modelled"][k] for k in keys])
    r = float(np.corrcoef(modelled, measured)[0, 1]) if len(keys) > 2 else float("nan")
    return {"n": len(keys), "r": r, "mae": float(np.mean(np.abs(modelled - measured) / measured))}
