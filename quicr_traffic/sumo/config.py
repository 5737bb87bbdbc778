"""Typed configuration of the SUMO highway backend."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from quicr_traffic.errors import ConfigError
from quicr_traffic.safe_io import kind

#: SUMO's smallest simulation step, seconds (``sumo --step-length`` refuses less).
MIN_STEP_LENGTH = 0.001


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
