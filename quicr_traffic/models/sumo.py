"""SUMO lanes as the road model: road ``j`` is lane ``j`` of a real SUMO simulation.

The same learners, the same reward layer and the same problem as the abstract model
(:class:`~quicr_traffic.models.abstract.RoadModel`); only the step differs: the
requested lanes go to SUMO through libsumo, which may refuse or delay a change
(:mod:`quicr_traffic.sumo.training`). A task holds exactly one run, because libsumo
holds one simulation per process. The ``[sumo]`` table is
:class:`quicr_traffic.sumo.config.SumoSection`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, Final

from quicr_traffic.errors import ConfigError, ScenarioError
from quicr_traffic.models import Trained
from quicr_traffic.models.abstract import RoadModel, check_calibration
from quicr_traffic.sumo.config import SumoSection
from quicr_traffic.tables import RING_COLUMNS, SUMO_COLUMNS

#: What one SUMO simulation adds to a worker (libsumo and a small network), bytes.
SUMO_BYTES: Final = 300 * 2**20
#: What one simulated vehicle adds, bytes.
VEHICLE_BYTES: Final = 20_000
#: Simulated vehicle-steps per second per worker (the 500-driver ring: 8 decisions of 10
#: one-second steps in about 0.5 s, benchmarks/bench_ring_study.py).
SUMO_VEHICLE_STEPS_PER_SECOND: Final = 8e4
#: Seconds to save or load one SUMO state, as measured rewards do per replay (14–17 ms,
#: ``../shared/notes/sumo-facts.md``).
STATE_FILE_SECONDS: Final = 0.015


class SumoModel(RoadModel):
    """Lanes of a SUMO road (a straight highway, a route of edges, or a ring)."""

    name = "sumo"
    section = "sumo"
    options = SumoSection
    exclusive = True

    def check(self, s: Any) -> None:
        """Each driver count's network exists and its episodes fit on it (sumolib, no simulation);
        a calibration table matches the networks and the episodes' timing."""
        from quicr_traffic.calibration import network_digest
        from quicr_traffic.sumo.checks import check_setup
        from quicr_traffic.sumo.network import is_ring

        from quicr_traffic.sumo.config import network_file_problem

        for n in s.drivers.count:
            network = s.options.network_path(n)
            problem = network_file_problem(network)  # a folder or /dev/zero is named for what it is
            if problem is not None:
                raise ScenarioError(f"[sumo].network: SUMO network file {str(network)!r} {problem}"
                                    + _other_counts(s.options, problem))
            horizons = s.episode.horizon if isinstance(s.episode.horizon, tuple) else (s.episode.horizon,)
            try:
                for horizon in horizons:
                    check_setup(s.options.config(n), roads=len(s.roads.capacity), drivers=n, horizon=horizon)
            except ConfigError as exc:
                message = str(exc)
                key = "[drivers].count" if message.startswith("drivers:") else "[sumo]." + message.split(":")[0]
                raise ScenarioError(f"{key}:{message.partition(':')[2]}") from None
        ring = all(is_ring(s.options.network_path(n)) for n in s.drivers.count)
        if ring and s.options.background_vehicles:
            raise ScenarioError(f"[sumo].background_vehicles: a ring has no background traffic (every vehicle is an "
                                f"agent); expected 0, got {s.options.background_vehicles!r}")
        _check_measurement(s.options, ring=ring)
        if s.roads.utility == "calibrated":
            digests = {n: network_digest(s.options.network_path(n)) for n in s.drivers.count}
            timing = (s.episode.horizon, s.options.decision_interval, s.options.step_length)
            check_calibration(s, digests, timing, (s.options.imperfection, s.options.overtake_right))
        if s.roads.utility == "neighbours":
            check_neighbours(s)

    def input_paths(self, s: Any) -> tuple[Path, ...]:
        """The network of each driver count (a ``{drivers}`` network names one per count), then
        the calibration table."""
        networks = sorted({s.options.network_path(n).resolve() for n in s.drivers.count})
        return (*networks, *super().input_paths(s))

    def extra_columns(self, s: Any, agents: int) -> tuple[str, ...]:
        """The per-lane counts, SUMO's per-episode measures and, on a ring, its measured utilities."""
        from quicr_traffic.sumo.network import is_ring

        ring = RING_COLUMNS if is_ring(s.options.network_path(agents)) else ()
        return (*super().extra_columns(s, agents), *SUMO_COLUMNS, *ring)

    def task_bytes(self, s: Any, agents: int, seeds: int) -> int:
        return super().task_bytes(s, agents, seeds) + SUMO_BYTES + agents * VEHICLE_BYTES

    def train(self, s: Any, task: Any, progress: Callable[[int], None] | None) -> Trained:
        import numpy as np

        from quicr_traffic.sumo.snapshots import SnapshotRecorder
        from quicr_traffic.sumo.training import run_sumo

        (seed,) = task.seeds
        (run,) = task.runs
        recorder = SnapshotRecorder(task.snapshots) if task.snapshots else None
        learned = None
        if task.save_q:  # run_sumo learns into the table it is given
            problem = self.problem(s, task.drivers)
            learned = np.zeros((task.drivers, problem.horizon, problem.states, problem.actions))
        table, version = run_sumo(s, task.algorithm, task.drivers, seed, progress=progress, snapshots=recorder,
                                  q=learned)
        return Trained(
            tables={run: table}, simulator=version,
            q={run: learned} if learned is not None else {},
            snapshots={run: recorder.frame()} if recorder is not None else {},
        )

    def simulator_version(self) -> str:
        # From the installed distribution's metadata: importing libsumo just for its version
        # would load SUMO into the main process.
        from importlib import metadata

        try:
            return f"libsumo {metadata.version('libsumo')}"
        except metadata.PackageNotFoundError:
            return "libsumo not installed"

    def episode_cost(self, s: Any, agents: int) -> tuple[float, float | None]:
        """Simulated vehicle-steps: every vehicle, every simulation step of the episode's decision
        intervals (and of the settled one), at the speed the ring study measured. Measured rewards add
        one replayed interval per lane (QUICR's counterfactuals; DL's lane pairs are about as many)
        and a state save and load each, counted as the vehicle-steps they take as long as."""
        o = s.options
        intervals = s.episode.horizon + (1 if o.settle else 0)
        per_interval = (agents + o.background_vehicles) * o.config(agents).steps_per_decision
        steps = per_interval * intervals
        if o.rewards == "measured":
            replays = len(s.roads.weight)
            steps += replays * per_interval + (replays + 1) * STATE_FILE_SECONDS * SUMO_VEHICLE_STEPS_PER_SECOND
        return steps, SUMO_VEHICLE_STEPS_PER_SECOND

    def notices(self, s: Any) -> tuple[str, ...]:
        """A ring judged on the exponential formula: its capacities mean nothing in SUMO, so the
        model's "optimum" can measure worse than random play (scores above 1)."""
        from quicr_traffic.sumo.network import is_ring

        notes = super().notices(s)
        if s.roads.utility != "exponential" or not any(is_ring(s.options.network_path(n)) for n in s.drivers.count):
            return notes
        return notes + (f"{s.name}: a SUMO ring on the exponential road utility; its capacities are not SUMO's, so the "
                "model optimum the learners are divided by may measure worse than random play (measured scores "
                f"above 1). Calibrate the lanes first: quicr-traffic calibrate {s.source or 'SCENARIO'}, then "
                'utility = "calibrated" with the table it writes.',)

    def dynamics(self, s: Any, agents: int, *, backend: str = "auto") -> Any:
        from quicr_traffic.dynamics import SumoDynamics

        return SumoDynamics(s, agents, len(s.roads.capacity), backend=backend)


MODEL = SumoModel()


def _other_counts(options: SumoSection, problem: str) -> str:
    """``; the shipped networks ring9_n{drivers}.net.xml are for 40, 50 drivers`` after a missing
    network of a ``{drivers}`` template that has files for other counts; else nothing."""
    from quicr_traffic.paths import PACKAGED

    counts = options.network_counts() if problem == "does not exist" else ()
    if not counts:
        return ""
    template = options.network_path()
    where = (f"the shipped networks {template.name}" if options.network.startswith(PACKAGED)
             else f"the networks {template.name} in {str(template.parent)!r}")
    return f"; {where} are for {', '.join(map(str, counts))} drivers"


def _check_measurement(options: SumoSection, *, ring: bool) -> None:
    """The keys of SUMO's measurements fit together: measured rewards need all of their
    conditions (named at once), and a key that would change nothing is refused."""
    if options.rewards == "measured":
        missing = [what for what, met in (
            ("a ring network, whose lane flows SUMO measures (networks/make_rings.py)", ring),
            ("settle = true, the interval they are measured on", options.settle),
            ("imperfection = 0: a saved state replays exactly only for drivers without dawdling "
             f"(got {options.imperfection!r})", options.imperfection == 0.0),
        ) if not met]
        if missing:
            raise ScenarioError('[sumo].rewards: "measured" rewards need ' + "; ".join(missing))
    elif options.counterfactuals != "separate":
        raise ScenarioError('[sumo].counterfactuals: only used with rewards = "measured"')
    if not ring and options.normaliser != "model-optimum":
        raise ScenarioError("[sumo].normaliser: the best measured allocation is searched on a ring; this network "
                            "is not one")
    if not ring and options.objective != "weighted":
        raise ScenarioError("[sumo].objective: SUMO's measured utility is measured on a ring; this network is not "
                            "one (every SUMO run records the throughput column all the same)")


def check_neighbours(s: Any) -> None:
    """The neighbour calibration must exist and match the lanes, driver count, network, timing,
    ``imperfection`` and ``overtake_right``, and the episodes must be measured settled."""
    from quicr_traffic.calibration import network_digest
    from quicr_traffic.neighbours import load_neighbours

    sm = s.options
    if not sm.settle:
        raise ScenarioError('[sumo].settle: utility = "neighbours" is measured on the settled interval; '
                            "set settle = true")
    try:
        table = load_neighbours(s.roads.calibration_path())
        n = s.drivers.count[0]
        table.check(len(s.roads.weight), s.drivers.count, network_digest(sm.network_path(n)),
                    (s.episode.horizon, sm.decision_interval, sm.step_length), sm.imperfection, sm.overtake_right)
    except ConfigError as exc:
        raise ScenarioError(f"[roads].calibration: {exc}") from None

