"""How long a study will take, told before it starts: its agent-steps over the kernel's measured speed.

A study's cost is its agent-steps (one action choice and its update, for one agent at one
decision): runs x rows per run (training and greedy episodes) x the steps of one episode, which
the model tells (:meth:`quicr_traffic.models.Model.episode_cost`). The abstract model and the grid world are timed on this machine with a short run
of each algorithm (a few hundred agents, a few hundred episodes, after a warm-up that
compiles the kernel); a SUMO study is costed in simulated vehicle-steps at the speed
``benchmarks/bench_ring_study.py`` measured, as libsumo is never loaded into the main
process. Only a study that might take longer than ``PROBE_SHARE`` of ``THRESHOLD`` at the
kernel's best speed is timed at all, so an ordinary study starts at once.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

from quicr_traffic import scenario as scenario_io

#: A study whose estimate exceeds this many seconds is announced, and needs a yes.
THRESHOLD = 3600.0
#: Agent-steps per second per worker no kernel exceeds (the fastest measured is 1.07e8):
#: below THRESHOLD at this speed, a study is not timed.
BEST_RATE = 2e8
#: A study is timed if it might take this share of THRESHOLD at BEST_RATE: measured kernels
#: run 2-10x slower than BEST_RATE, and timing costs a few seconds.
PROBE_SHARE = 0.05
#: The timed slice: agents, and episodes, of one short run per algorithm.
PROBE_AGENTS = 200
PROBE_EPISODES = 200


@dataclass(frozen=True)
class TimeEstimate:
    """A study's estimated run time.

    Attributes:
        steps: agent-steps of the whole study (SUMO: simulated vehicle-steps).
        rate: steps per second of one worker (measured, or SUMO's benchmark speed).
        workers: worker processes sharing the runs.
        unit: what a step is (``agent-steps`` or ``vehicle-steps``).
    """

    steps: float
    rate: float
    workers: int
    unit: str = "agent-steps"

    @property
    def seconds(self) -> float:
        """Wall time, if the workers share the runs evenly."""
        return self.steps / (self.rate * max(1, self.workers))

    def text(self) -> str:
        """One line: the time, and how it was reckoned."""
        return (f"about {duration(self.seconds)} ({self.steps:.3g} {self.unit} at a measured {self.rate:.3g} "
                f"{self.unit}/s per worker on {self.workers} worker{'s' if self.workers != 1 else ''})")


def duration(seconds: float) -> str:
    """A duration in the largest fitting unit: ``42 s``, ``13 min``, ``5.2 h``, ``41 days``."""
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 2 * 3600:
        return f"{seconds / 60:.0f} min"
    if seconds < 3 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.0f} days"


def study_steps(s: scenario_io.Scenario, algorithms: tuple[str, ...] | None = None) -> float:
    """Agent-steps of a study (of ``algorithms`` only, if given): SUMO counts simulated vehicle-steps."""
    from quicr_traffic.experiment import rows_per_run

    total = 0.0
    for point in s.points():
        p = s.at(point)
        rows = rows_per_run(p)
        for n in p.drivers.count:
            total += len(algorithms or p.learning.algorithms) * p.learning.seeds * rows * _episode_steps(p, n)
    return total


def _episode_steps(s: scenario_io.Scenario, n: int) -> float:
    return s.plugin.episode_cost(s, n)[0]


def estimate_time(s: scenario_io.Scenario, *, workers: int, measure=None) -> TimeEstimate | None:
    """The study's estimated run time, or None if even the kernel's best speed finishes it within ``THRESHOLD``.

    Args:
        s: the resolved scenario.
        workers: worker processes.
        measure: ``measure(s, algorithm) -> agent-steps/s`` (tests inject one; default: :func:`measure_rate`).
    """
    known = s.plugin.episode_cost(s, s.drivers.count[0])[1]
    if known is not None:  # a simulator's measured speed: nothing to time here
        estimate = TimeEstimate(study_steps(s), known, workers, "vehicle-steps")
        return estimate if estimate.seconds > THRESHOLD else None
    steps = study_steps(s)
    if steps / (BEST_RATE * max(1, workers)) <= THRESHOLD * PROBE_SHARE:
        return None
    measure = measure or measure_rate
    seconds = sum(study_steps(s, (a,)) / measure(s, a) for a in s.learning.algorithms)
    return TimeEstimate(steps, steps / seconds, workers)


def measure_rate(s: scenario_io.Scenario, algorithm: str) -> float:
    """Agent-steps per second of ``algorithm`` on this machine, from a short run of the study's first point.

    The run has ``PROBE_AGENTS`` agents (fewer if the study has fewer), one seed and
    ``PROBE_EPISODES`` episodes, timed after a two-episode warm-up that compiles the kernel.
    """
    from quicr_traffic.experiment import execute_task
    from quicr_traffic.tasks import Task

    p = s.at(s.points()[0])
    # A calibrated utility holds speeds for its driver counts only.
    n = min(p.drivers.count) if p.roads.utility == "calibrated" else min(max(p.drivers.count), PROBE_AGENTS)

    def timed(episodes: int) -> float:
        probe = replace(p, drivers=scenario_io.DriversSection((n,)),
                        learning=replace(p.learning, episodes=episodes, seeds=1, eval_every=0))
        task = Task(scenario_io.to_toml(probe), algorithm, n, (0,))
        started = time.perf_counter()
        execute_task(task)
        return time.perf_counter() - started

    timed(2)  # compiles the kernel (cached on disk after the first study)
    seconds = timed(PROBE_EPISODES)
    return PROBE_EPISODES * _episode_steps(p, n) / max(seconds, 1e-9)
