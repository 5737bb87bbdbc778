"""The studies behind the report, in full and in quick mode.

Each study is a :class:`quicr_traffic.scenario.Scenario` built from a shipped
scenario file with explicit overrides, so the report says exactly what ran.
Full mode is what ``analysis/REPORT.md`` is made from; quick mode shrinks seeds,
episodes and driver counts so the whole pipeline runs in minutes (CI runs it).
:func:`run_all` runs (or resumes) them and records their wall times; the sections'
own times are kept beside them (:func:`section_times`).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import replace
from datetime import datetime, timezone
from pathlib import Path

from quicr_traffic import scenario as scenario_io
from quicr_traffic.executors import default_workers
from quicr_traffic.scenario import DriversSection, EpisodeSection, Scenario
from quicr_traffic.study import run_study

#: The SUMO studies; each is paired with an abstract run of the same scenario.
SUMO = ("sumo_50", "sumo_scaling", "sumo_single")


def _learning(s: Scenario, *, seeds: int, episodes: int) -> Scenario:
    return replace(s, learning=replace(s.learning, seeds=seeds, episodes=episodes))


def _greedy(s: Scenario, every: int) -> Scenario:
    # Greedy (epsilon = 0) evaluation beside the epsilon-greedy curves; it does not change the training.
    return replace(s, learning=replace(s.learning, eval_every=every, eval_episodes=10))


def _sumo_single_step(s: Scenario) -> Scenario:
    # One decision per episode, to any lane: allow time for changes across several lanes.
    return replace(
        s,
        name="sumo-single-step",
        episode=EpisodeSection(kind="single-step", horizon=1),
        options=replace(s.sumo, decision_interval=30.0, lane_change_duration=30.0),
    )


def unweighted(s: Scenario) -> Scenario:
    """``s`` on its road set with every weight 1 and the same capacities: the seed's eq. 13 as printed,
    ``r = sum_j k_j exp(-k_j / c_j)``, which has no weights (the robustness grid's ``unweighted`` road set)."""
    return replace(s, name=s.name + "-unweighted", roads=replace(s.roads, weight=(1.0,) * len(s.roads.capacity)))


def studies(quick: bool) -> dict[str, Scenario]:
    """The report's studies by key."""
    t50 = scenario_io.builtin("traffic_50")
    scaling = scenario_io.builtin("traffic_scaling")
    single = scenario_io.builtin("single_step")
    sumo = scenario_io.builtin("sumo_highway")
    sumo_scaling = replace(sumo, name="sumo-scaling", drivers=DriversSection((40, 100, 200, 500)))
    if quick:
        quick_scaling = replace(_learning(scaling, seeds=3, episodes=400), drivers=DriversSection((40, 100, 200)))
        return {
            "abstract_50": _greedy(_learning(t50, seeds=4, episodes=400), 50),
            "abstract_scaling": quick_scaling,
            "abstract_scaling_unweighted": unweighted(quick_scaling),
            "abstract_single": _greedy(_learning(single, seeds=4, episodes=400), 50),
            # SUMO's simulation steps are most of the quick report's time: 20 episodes still draw the
            # curves and fill every table of the SUMO section (its verdicts are withheld by rule 1 anyway).
            "sumo_50": _learning(sumo, seeds=1, episodes=20),
            "sumo_scaling": replace(_learning(sumo_scaling, seeds=1, episodes=8),
                                    drivers=DriversSection((40, 100))),
            "sumo_single": _learning(_sumo_single_step(sumo), seeds=1, episodes=20),
        }
    return {
        "abstract_50": _greedy(t50, 50),
        "abstract_scaling": scaling,
        # Seed Fig. 9 again on eq. 13 as printed (no weights), at the weighted study's budget: a referee's question.
        "abstract_scaling_unweighted": unweighted(scaling),
        "abstract_single": _greedy(single, 50),
        # The 50-driver and single-step SUMO studies run the verdict rule's budget (analysis/curves.py:
        # >= 10 seeds and the scenario's full 1000 episodes). The scaling study runs far below its
        # 10 x 2000 (about 20 core-hours at 40-500 drivers here): the SUMO section says so and gives no verdicts.
        "sumo_50": _learning(sumo, seeds=10, episodes=1000),
        "sumo_scaling": _learning(sumo_scaling, seeds=1, episodes=50),
        "sumo_single": _learning(_sumo_single_step(sumo), seeds=10, episodes=1000),
    }


def abstract_counterpart(s: Scenario) -> Scenario:
    """The abstract-model scenario with the same roads, drivers, episodes and seeds as a SUMO one."""
    return replace(s, model="abstract", options=None, name=s.name + "-abstract")


def all_specs(quick: bool) -> dict[str, Scenario]:
    """Every study of the report by key: :func:`studies`, each SUMO study's abstract counterpart, the selfish learner."""
    specs = studies(quick)
    for key in SUMO:
        specs[key + "_abstract"] = abstract_counterpart(specs[key])
    single = specs["abstract_single"]
    specs["abstract_single_selfish"] = replace(single, name=single.name + "-selfish",
                                               learning=replace(single.learning, algorithms=("per_driver",),
                                                                eval_every=0))
    return specs


def run_all(specs: dict[str, Scenario], data_dir: Path, workers: int | None) -> tuple[dict, dict]:
    """Run (or resume) every study; returns tables and wall times per study."""
    data, timings = {}, {}
    for key, s in specs.items():
        started = time.perf_counter()
        result = run_study(s, data_dir / key, workers=workers, plots=False)
        if result.failed:
            raise SystemExit(f"analysis: {result.failed} runs of {key} failed; see {data_dir / key / 'failures.csv'}")
        timing_file = data_dir / key / "timing.json"
        if result.computed or not timing_file.exists():
            timing_file.write_text(json.dumps({"seconds": time.perf_counter() - started,
                                               "runs": result.computed + result.skipped,
                                               "workers": workers or default_workers(),
                                               "complete": result.skipped == 0}))
        timings[key] = json.loads(timing_file.read_text())
        data[key] = (result.episodes, result.summary)
        print(f"analysis: {key}: {result.computed} runs computed, {result.skipped} reused", file=sys.stderr)
    return data, timings


def section_times(out: Path) -> dict:
    path = out / "data" / "section_times.json"
    return json.loads(path.read_text()) if path.exists() else {}


def record_time(out: Path, key: str, seconds: float, data: tuple[Path, ...] = ()) -> None:
    """Keep a section's wall time, and the folders of its runs where they lie outside ``out/data`` (``data``),
    so that the study times (appendix A.3) find them."""
    times = section_times(out)
    times[key] = {"seconds": round(seconds, 1), "at": f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M}"}
    if data:
        times[key]["data"] = [str(p.resolve()) for p in data]
    path = out / "data" / "section_times.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(times, indent=1, sort_keys=True))

