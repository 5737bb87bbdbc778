"""Typed configuration of the SUMO backend: the scenario's ``[sumo]`` table and the backend's own config."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final

from quicr_traffic.errors import ConfigError, ScenarioError
from quicr_traffic.paths import resolve
from quicr_traffic.safe_io import kind

#: Placeholder in ``[sumo].network`` for the driver count.
DRIVERS_PLACEHOLDER: Final = "{drivers}"
#: ``[sumo].objective``: what SUMO's measured utility counts.
OBJECTIVES: Final = ("weighted", "throughput")
#: ``[sumo].rewards``: where the learners' rewards come from.
REWARD_SOURCES: Final = ("model", "measured")
#: ``[sumo].counterfactuals``: how measured QUICR counterfactuals are re-simulated.
COUNTERFACTUALS: Final = ("separate", "joint")
#: What a ring run's measured scores are divided by (``measured_optimum``).
NORMALISERS: Final = ("model-optimum", "best-measured")
#: SUMO's default car's driver imperfection (Krauss ``sigma``).
DEFAULT_IMPERFECTION: Final = 0.5
#: Optional keys written to a resolved scenario only when set, so that the digests of
#: scenarios without them stay as they were.
_SET_ONLY: Final = {"set_only": True}
#: SUMO's smallest simulation step, seconds (``sumo --step-length`` refuses less).
MIN_STEP_LENGTH: Final = 0.001


def _positive(name: str, value: float) -> float:
    """Return ``value`` as float if it is a finite number > 0, else raise ConfigError."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{name}: expected a number > 0, got {value!r}")
    if not math.isfinite(value) or value <= 0:
        raise ConfigError(f"{name}: expected a finite number > 0, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class SumoConfig:
    """How the SUMO highway is simulated.

    Road ``j`` of the abstract model is lane ``j`` of every edge of :attr:`route`
    (lane 0 is the rightmost lane). Values are checked when the object is built; a bad value
    raises :class:`~quicr_traffic.errors.ConfigError` naming the key and value.
    """

    network: Path
    """Path of the SUMO ``.net.xml`` file; must exist."""

    route: tuple[str, ...] = ("highway",)
    """Ids of the edges the vehicles drive along, in order, each once. They need the
    same lane count, at least ``roads``, and junctions that keep lane indices; a
    route whose last edge leads back into the first is a ring, driven in a loop
    (checked by :func:`~quicr_traffic.sumo.network.read_route`, which knows ``roads``)."""

    decision_interval: float = 10.0
    """Simulated seconds between two decisions, > 0; a whole multiple of
    :attr:`step_length`."""

    lane_change_duration: float = 5.0
    """Seconds a lane-change request stays active (``vehicle.changeLane``), > 0. It may
    exceed :attr:`decision_interval`: a request still active at the next decision is
    cancelled there unless the driver asks for the same lane again."""

    step_length: float = 1.0
    """SUMO ``--step-length``, simulated seconds per simulation step, > 0."""

    background_vehicles: int = 0
    """Non-learning vehicles with SUMO's own lane changing, >= 0. They are spread
    over every lane of the route that allows passenger cars and never counted in occupancy."""

    gui: bool = False
    """Run ``sumo-gui`` over TraCI instead of libsumo (for watching, not speed)."""

    start_region: float = 1000.0
    """Metres from the start of the route over which vehicles are placed at reset, > 0.
    It grows automatically (10 m per vehicle on the fullest lane) when a lane
    would otherwise be too crowded, and is capped at the length of a closed route
    (on a ring the vehicles spread all the way round)."""

    overtake_right: bool = False
    """Let agents pass a slower leader on their left lane (LC2013's ``lcOvertakeRight = 1``,
    as on US freeways); by default SUMO's European rule holds them behind it above 60 km/h."""

    imperfection: float | None = None
    """The agents' Krauss driver imperfection ``sigma`` in ``[0, 1]`` (random dawdling);
    None keeps SUMO's default car (0.5). 0 makes a replay from a saved state exact."""

    def __post_init__(self) -> None:
        network = self.network
        if isinstance(network, str):
            network = Path(network)
            object.__setattr__(self, "network", network)
        if not isinstance(network, Path):
            raise ConfigError(f"network: expected a path to a .net.xml file, got {network!r}")
        problem = network_file_problem(network)
        if problem is not None:
            raise ConfigError(f"network: SUMO network file {str(network)!r} {problem}")
        route = self.route
        if isinstance(route, list):
            route = tuple(route)
            object.__setattr__(self, "route", route)
        if not isinstance(route, tuple) or not route or not all(isinstance(e, str) and e for e in route):
            raise ConfigError(f"route: expected a non-empty list of edge ids, got {self.route!r}")
        for name in ("decision_interval", "lane_change_duration", "step_length", "start_region"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        check_step_length(self.step_length)
        ratio = self.decision_interval / self.step_length
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * ratio:
            raise ConfigError(
                f"decision_interval: {self.decision_interval!r} s is not a whole multiple of "
                f"step_length {self.step_length!r} s"
            )
        bg = self.background_vehicles
        if isinstance(bg, bool) or not isinstance(bg, int) or bg < 0:
            raise ConfigError(f"background_vehicles: expected an integer >= 0, got {bg!r}")
        if not isinstance(self.gui, bool):
            raise ConfigError(f"gui: expected true or false, got {self.gui!r}")
        if not isinstance(self.overtake_right, bool):
            raise ConfigError(f"overtake_right: expected true or false, got {self.overtake_right!r}")
        sigma = self.imperfection
        if sigma is not None and (isinstance(sigma, bool) or not isinstance(sigma, (int, float))
                                  or not 0.0 <= sigma <= 1.0):
            raise ConfigError(f"imperfection: expected a number in [0, 1], got {sigma!r}")

    @property
    def steps_per_decision(self) -> int:
        """Simulation steps per decision, ``decision_interval / step_length``, >= 1."""
        return round(self.decision_interval / self.step_length)


def network_file_problem(network: Path) -> str | None:
    """Why ``network`` cannot be read as a SUMO network file ("does not exist", "is a folder, ...", ...), or None.

    Only a regular file (or a link to one) is read: a folder, a FIFO or a device is named as such.
    """
    what = kind(network)
    if what == "is a regular file":
        return None
    return what if what == "does not exist" or what.startswith("cannot") else f"{what}, not a .net.xml file"


def check_step_length(step_length: float) -> None:
    """Refuse a step SUMO would refuse at run time (it needs at least ``MIN_STEP_LENGTH`` seconds).

    Raises:
        ConfigError: ``step_length`` below the minimum.
    """
    if step_length < MIN_STEP_LENGTH:
        raise ConfigError(f"step_length: expected at least SUMO's minimum step of {MIN_STEP_LENGTH:g} s, "
                          f"got {step_length!r}")


@dataclass(frozen=True)
class SumoSection:
    """``[sumo]``: only for ``model = "sumo"``; see :class:`quicr_traffic.sumo.SumoConfig`."""

    network: str = field(default="package:highway9.net.xml", metadata={"path": True})
    """SUMO ``.net.xml``: ``package:NAME`` for a network shipped with quicr-traffic, else a
    path; a relative path is relative to the scenario file (made absolute on loading)."""
    route: tuple[str, ...] = ("highway",)
    """Edge ids the vehicles drive along, in order, each once: the same lane count, at
    least as many lanes as roads, lane indices kept across junctions; a route that
    leads back into its first edge is a ring. In the file, ``edge = "id"`` is short
    for ``route = ["id"]``."""
    decision_interval: float = 10.0
    """Simulated seconds between decisions, > 0; a whole multiple of ``step_length``."""
    lane_change_duration: float = 5.0
    """Seconds a lane-change request stays active, > 0 (a request still active at the next
    decision is cancelled there if the driver stays)."""
    step_length: float = 1.0
    """SUMO simulation step, seconds, > 0."""
    background_vehicles: int = 0
    """Non-learning vehicles with SUMO's own lane changing, >= 0."""
    start_region: float = 1000.0
    """Metres from the route start over which vehicles are placed, > 0 (at most a ring's length)."""
    gui: bool = field(default=False, metadata={"display_only": True})
    """Watch in sumo-gui (TraCI) instead of running headless libsumo (not part of the digest: the
    runs are the same bits either way)."""
    overtake_right: bool = field(default=False, metadata=_SET_ONLY)
    """Agents may pass a slower leader on their left (LC2013's ``lcOvertakeRight``; US rules);
    false keeps SUMO's European rule, which couples a lane to a slower lane on its left."""
    imperfection: float = field(default=DEFAULT_IMPERFECTION, metadata=_SET_ONLY)
    """The agents' Krauss driver imperfection ``sigma``, in [0, 1]; 0.5 is SUMO's default car.
    ``rewards = "measured"`` needs 0: SUMO 1.28 does not restore the dawdling's random numbers
    from a saved state, so only drivers without dawdling replay an interval exactly."""
    objective: str = field(default="weighted", metadata=_SET_ONLY)
    """What SUMO's measured utility counts (``measured_utility``): ``weighted``, the seed-style
    ``sum_j w_j sum_i v_i`` (veh·m/s, weighted by lane, so a fast lane's speed counts in its
    flow and again in its weight), or ``throughput``, ``sum_i v_i`` alone (veh·m/s of
    travel; the ``throughput`` column gives it in veh·km/h)."""
    settle: bool = field(default=False, metadata=_SET_ONLY)
    """After the last decision, cancel every pending lane-change request and run one more
    decision interval without changes; SUMO's measures (and measured rewards) are of that
    interval, so no allocation is judged while its drivers are still changing lanes."""
    rewards: str = field(default="model", metadata=_SET_ONLY)
    """Where the learners' rewards come from: ``model``, the road utility of the final lane
    counts (the reward layer's tables), or ``measured``: SUMO's measured objective, with
    QUICR's and DL's counterfactuals re-simulated from the saved state of the measured interval
    (needs a ring, ``settle = true`` and ``imperfection = 0``)."""

    counterfactuals: str = field(default="separate", metadata=_SET_ONLY)
    """How measured QUICR rewards re-simulate ``G(k - e_j)``: ``separate``, one replay per
    occupied lane (exact), or ``joint``, one replay with one vehicle removed from every occupied
    lane at once, each lane's own flow change taken as its counterfactual (one replay instead of
    up to ``m``; right where lanes do not couple, see docs/sumo.md for the measured error)."""

    normaliser: str = field(default="model-optimum", metadata=_SET_ONLY)
    """A ring run's ``measured_optimum``: ``model-optimum``, the model's optimal allocation placed
    on the ring and measured on 4 SUMO seeds, or ``best-measured``: a steepest ascent on SUMO's
    measured objective over one-driver moves, started at the model optimum, each allocation
    measured on 12 seeds (``quicr_traffic.sumo.measure.best_measured_allocation``), so that a
    score is at most 1 within noise even where the model's optimum is not SUMO's."""

    def __post_init__(self) -> None:
        for key in ("decision_interval", "lane_change_duration", "step_length", "start_region"):
            value = getattr(self, key)
            if not math.isfinite(value) or value <= 0:
                raise ScenarioError(f"[sumo].{key}: expected a number > 0, got {value!r}")
        if self.background_vehicles < 0:
            raise ScenarioError(f"[sumo].background_vehicles: expected an integer >= 0, got {self.background_vehicles!r}")
        # SUMO refuses a step under its minimum at run time: refuse it (and an interval under it) here.
        try:
            check_step_length(self.step_length)
        except ConfigError as exc:
            raise ScenarioError(f"[sumo].{exc}") from None
        if self.decision_interval < MIN_STEP_LENGTH:
            raise ScenarioError(f"[sumo].decision_interval: expected at least SUMO's minimum step of "
                                f"{MIN_STEP_LENGTH:g} s, got {self.decision_interval!r}")
        if not 0.0 <= self.imperfection <= 1.0:
            raise ScenarioError(f"[sumo].imperfection: expected a number in [0, 1], got {self.imperfection!r}")
        if self.objective not in OBJECTIVES:
            raise ScenarioError(f"[sumo].objective: expected one of {', '.join(OBJECTIVES)}, got {self.objective!r}")
        if self.counterfactuals not in COUNTERFACTUALS:
            raise ScenarioError(f"[sumo].counterfactuals: expected one of {', '.join(COUNTERFACTUALS)}, "
                                f"got {self.counterfactuals!r}")
        if self.normaliser not in NORMALISERS:
            raise ScenarioError(f"[sumo].normaliser: expected one of {', '.join(NORMALISERS)}, got {self.normaliser!r}")
        if self.rewards not in REWARD_SOURCES:
            raise ScenarioError(f"[sumo].rewards: expected one of {', '.join(REWARD_SOURCES)}, got {self.rewards!r}")

    @staticmethod
    def normalized_table(table: dict) -> dict:
        """``edge = "id"`` is the one-edge route, as scenarios wrote it before routes existed."""
        if "edge" not in table:
            return table
        if "route" in table:
            raise ScenarioError("[sumo].edge: give either edge or route, not both")
        edge = table["edge"]
        if not isinstance(edge, str):
            raise ScenarioError(f"[sumo].edge: expected a string, got {edge!r}")
        return {**{k: v for k, v in table.items() if k != "edge"}, "route": [edge]}

    def network_path(self, drivers: int | None = None) -> Path:
        """The network file: a packaged one, or the (resolved) path.

        A ``{drivers}`` in :attr:`network` (the ring networks, whose length scales with
        the driver count) is replaced by ``drivers``; without ``drivers`` the path keeps
        the placeholder.
        """
        network = self.network
        if drivers is not None and DRIVERS_PLACEHOLDER in network:
            network = network.replace(DRIVERS_PLACEHOLDER, str(int(drivers)))
        return resolve(network)

    def network_counts(self) -> tuple[int, ...]:
        """The driver counts a ``{drivers}`` network has a file for, sorted (its folder globbed).

        Empty when :attr:`network` has no placeholder in its file name, or the folder cannot be read.
        """
        template = self.network_path()
        if DRIVERS_PLACEHOLDER not in template.name or DRIVERS_PLACEHOLDER in str(template.parent):
            return ()
        before, _, after = template.name.partition(DRIVERS_PLACEHOLDER)
        pattern = re.compile(re.escape(before) + "([0-9]+)" + re.escape(after))
        try:
            names = [entry.name for entry in template.parent.iterdir()]
        except OSError:
            return ()
        # str(n) is the file network_path(n) reads, so "ring9_n050" names no count.
        counts = {int(match.group(1)) for name in names if (match := pattern.fullmatch(name))}
        return tuple(sorted(n for n in counts if network_file_problem(self.network_path(n)) is None))

    def config(self, drivers: int | None = None) -> SumoConfig:
        """The backend's :class:`SumoConfig` of this table (its network for ``drivers``)."""
        return SumoConfig(
            network=self.network_path(drivers),
            route=self.route,
            decision_interval=self.decision_interval,
            lane_change_duration=self.lane_change_duration,
            step_length=self.step_length,
            background_vehicles=self.background_vehicles,
            start_region=self.start_region,
            gui=self.gui,
            overtake_right=self.overtake_right,
            imperfection=None if self.imperfection == DEFAULT_IMPERFECTION else self.imperfection,
        )

