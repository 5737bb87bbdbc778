"""The freeway test bed at 500 drivers, described only: the last part of the report's freeway section.

    python -m analysis.freeway_study            # runs (or resumes) this part too
    python -m analysis.freeway_larger --data DIR [--workers 2]   # this part alone, printed

At 500 drivers (``networks/freeway3_n500``: 5,000 m per lane, the same 10 m of lane per driver)
one run of the verdict budget costs hours (docs/sweeps-and-dask.md projects the whole study), so
this part runs the budget below, which fits a session on 2 cores, and rule 1 withholds every
verdict: the numbers describe what ran. The learners are taught by the neighbour model calibrated
at 500 drivers (``networks/freeway3_n500_neighbours.csv``), and QUICR and Q by SUMO's
measurements too. The reference is the model optimum placed without lane changes and measured on
the 50-driver study's 12 seeds: the best measured allocation is not searched here (a steepest
ascent over one-driver moves among 500 drivers, at the measured cost per allocation the section
states).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import pandas as pd

from analysis.freeway_runs import (
    ALGORITHMS,
    TEACHER,
    Budget,
    final_allocations,
    model_agreement,
    per_seed_scores,
    run_learning,
    sumo_judgements,
)

LARGER = 500
#: The neighbour calibration at 500 drivers (``quicr-traffic calibrate sumo_freeway --neighbours
#: --drivers 500 --uniform 60 --near 40 --seeds 2``), shipped with the networks.
CALIBRATION = "package:freeway3_n500_neighbours.csv"
#: What fits a session on 2 cores (the section states the time it took).
BUDGET = Budget(seeds=2, episodes=150)
#: The learners each teacher trains: measured rewards cost most, so SUMO teaches QUICR and Q only.
LEARNERS = {"model": ALGORITHMS, "measured": ("quicr", "q")}


def scenario_for(rewards: str, budget: Budget):
    """``sumo_freeway`` at 500 drivers, on its own calibration, judged against the model optimum measured."""
    from quicr_traffic import scenario as scenario_io

    s = scenario_io.builtin("sumo_freeway")
    learning = replace(s.learning, seeds=budget.seeds, episodes=budget.episodes, algorithms=LEARNERS[rewards])
    return replace(s, name=f"freeway-{LARGER}-{rewards}", learning=learning,
                   drivers=replace(s.drivers, count=(LARGER,)),
                   roads=replace(s.roads, calibration=CALIBRATION),
                   options=replace(s.options, rewards=rewards, normaliser="model-optimum"))


def calibration_summary() -> dict:
    """What the shipped 500-driver calibration measured and chose."""
    from quicr_traffic.paths import resolve

    table = pd.read_csv(resolve(CALIBRATION))
    fit = pd.read_csv(resolve(CALIBRATION).with_name(resolve(CALIBRATION).stem + "-fit.csv"))
    by_reach = fit.loc[fit.groupby("reach")["cv_rmse"].idxmin()]
    return {"intervals": len(table), "reach": int(table["reach"].iloc[0]),
            "bandwidth": float(table["bandwidth"].iloc[0]), "seeds": str(table["seeds"].iloc[0]),
            "errors": {int(r["reach"]): (float(r["bandwidth"]), float(r["cv_rmse"])) for _, r in by_reach.iterrows()}}


def final_rows(learning: dict, judged: dict) -> pd.DataFrame:
    """Per (teacher, learner, seed): :func:`~analysis.freeway_runs.per_seed_scores` with the
    in-episode and the placed score both over the model optimum measured here."""
    reference = judged["optimum_measured"]
    return pd.concat([per_seed_scores(episodes, judged["placed"], reference, reference=reference)
                      .reset_index().assign(rewards=rewards) for rewards, (episodes, _, _) in learning.items()],
                     ignore_index=True)


def section_lines(learning: dict, judged: dict, budget: Budget, calibration: dict, timing: dict) -> list[str]:
    """The 500-driver part of the freeway section as Markdown lines."""
    from analysis.text import markdown_table

    optimum, selfish = judged["model_optimum"], judged["selfish"]
    reference = judged["optimum_measured"]
    agreement = model_agreement(judged)
    errors = "; ".join(f"reach {r}: {rmse:.2f} m/s (bandwidth {h:g})" for r, (h, rmse) in sorted(calibration["errors"].items()))
    runs = "; ".join(f"taught by {TEACHER[r]}: " + ", ".join(LEARNERS[r]) for r in learning)
    lines = [
        "#### 500 drivers, described only",
        "",
        f"`sumo_freeway` at {LARGER} drivers (`networks/freeway3_n500`: a 5,000 m loop, the same 10 m of lane per "
        f"driver), {budget.seeds} seeds × {budget.episodes} episodes ({runs}). Rule 1 needs "
        "10 seeds × 2,000 episodes, so **nothing here is a verdict**: the numbers describe what ran, at a "
        "budget that fit this session "
        + "(" + "; ".join(f"taught by {TEACHER[r]}: {_minutes(t)}" for r, t in timing.items()) + ").",
        "",
        f"**Its model**: the neighbour calibration at {LARGER} drivers (`{CALIBRATION}`), {calibration['intervals']} "
        f"settled intervals ({calibration['seeds']}); cross-validated RMSE of a lane's speed: {errors}; chosen "
        f"reach {calibration['reach']}. On the learners' {agreement['n']} distinct final allocations, placed afresh "
        f"(below), its `G` against SUMO's gives r = {agreement['r']:.3f} and a relative mean absolute error of "
        f"{agreement['mae']:.1%}; it was not validated on near-optimal allocations as the 50-driver model was.",
        "",
        f"**Reference**: the model optimum {'/'.join(map(str, optimum.occupancy))} placed without lane changes and "
        f"measured on {judged['seeds']} SUMO seeds ({reference:.1f} veh·m/s); every score below is divided by it. "
        "The best measured allocation was not searched: one allocation on those seeds took "
        f"{judged['seconds_per_allocation']:.0f} s here, and each step of the steepest ascent measures 6 one-driver "
        "moves. A score above 1 would mean that the model optimum is not SUMO's.",
        "",
        f"**The Tragedy at {LARGER} drivers**: the model's selfish equilibrium {'/'.join(map(str, selfish))} measures "
        f"**{judged['selfish_measured'] / reference:.3f}** of the measured model optimum (the model says "
        f"{judged['selfish_model'] / optimum.value:.3f}).",
        "",
    ]
    finals = final_rows(learning, judged)

    def spread(values: pd.Series) -> str:
        return f"{values.mean():.3f} ± {values.std(ddof=1):.3f}" if len(values) > 1 else f"{values.mean():.3f} ± n/a"

    table = []
    for rewards in learning:
        for algorithm in (a for a in ALGORITHMS if a in set(finals.loc[finals["rewards"] == rewards, "algorithm"])):
            rows = finals[(finals["rewards"] == rewards) & (finals["algorithm"] == algorithm)]
            table.append({"taught by": TEACHER[rewards], "learner": algorithm, "n": len(rows),
                          "in the episodes": spread(rows["sumo"]), "placed afresh": spread(rows["placed"]),
                          "model G/G*": f"{rows['model'].mean():.3f}",
                          "throughput, veh·km/h": f"{rows['throughput'].mean():.0f}",
                          "final allocations": ", ".join(rows["allocation"])})
    lines += ["**Final scores** (mean ± σ over seeds, measured / measured model optimum; last 10 % of "
              f"{budget.episodes} episodes):", "", markdown_table(pd.DataFrame(table)), ""]
    return lines


def _minutes(timing: dict) -> str:
    if "learning_s" not in timing:
        return "resumed, not timed"
    workers = f" on {timing['workers']} workers" if timing.get("workers") else ""
    return f"{timing['learning_s'] / 60:.0f} min of wall time{workers}"


def part(data: Path, workers: int | None, *, compute: bool = True, budget: Budget = BUDGET) -> list[str]:
    """Run (or resume) the 500-driver runs in ``data`` and return their Markdown lines."""
    learning = run_learning(budget, data, workers, compute=compute, scenario=scenario_for, sources=tuple(LEARNERS))
    if not learning:
        return [f"**{LARGER} drivers**: no finished run in `{data.name}`; `python -m analysis.freeway_study` runs them.",
                ""]
    allocations = [tuple(int(x) for x in row) for _, (e, _, _) in learning.items()
                   for row in final_allocations(e).to_numpy()]
    judged = sumo_judgements(next(iter(learning.values()))[1], allocations, search=False)
    timing = {r: t for r, (_, _, t) in learning.items()}
    return section_lines(learning, judged, budget, calibration_summary(), timing)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m analysis.freeway_larger", description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="results folder of the 500-driver runs")
    parser.add_argument("--workers", type=int, default=None, help="worker processes for the learning runs")
    parser.add_argument("--finished-only", action="store_true", help="run nothing more: describe the finished runs")
    args = parser.parse_args(argv)
    print("\n".join(part(args.data, args.workers, compute=not args.finished_only)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
