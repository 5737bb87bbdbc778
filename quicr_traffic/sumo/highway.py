"""The SUMO multi-lane highway: one SUMO vehicle per driver, road ``j`` = lane ``j``.

:class:`SumoHighway` owns one SUMO simulation (libsumo by default, ``sumo`` or
``sumo-gui`` over TraCI on request). The learner decides target lanes; the
backend asks SUMO for those lane changes and reports the lanes SUMO actually put
the vehicles on, which may differ because a change was unsafe or not finished.

The road is a route of one or more edges with the same lane count (checked by
:func:`~quicr_traffic.sumo.network.read_route`); lane ``j`` of every edge, and
of the junction lanes between them, is road ``j``. A closed route (a ring) is
driven in a loop.

Vehicles that leave the simulation (collision, teleport, end of the route) keep
their last known lane in :attr:`StepResult.lanes`, so the driver state stays
defined; they are counted in :attr:`StepResult.missing` and in the
collision/teleport/arrival counts of :meth:`SumoHighway.episode_measures`.
"""

from __future__ import annotations

import math
import os
import threading
from dataclasses import dataclass
from types import ModuleType, TracebackType
from typing import Any

import numpy as np

from quicr_traffic.errors import ConfigError, SimulatorError
from quicr_traffic.sumo import layout
from quicr_traffic.sumo._deps import import_libsumo, import_traci, sumo_binary
from quicr_traffic.sumo.config import SumoConfig
from quicr_traffic.sumo.network import RouteInfo, read_route
from quicr_traffic.sumo.process import SumoProcess, check_display

#: Lane change mode of agent vehicles: no lane change of their own, but SUMO's
#: safety checks stay on for the changes we request (bit 9, "respect others").
AGENT_LANE_CHANGE_MODE = 512

_ROUTE_ID = "quicr_route"

#: A closed route is repeated in each vehicle's SUMO route so that it covers this
#: many simulated seconds at twice the fastest speed limit (SUMO caps the speed
#: factor at 2); a vehicle that still gets to its end is counted as arrived.
_LOOP_SECONDS = 3600.0

# libsumo holds one simulation per process, and a second libsumo.start() does not
# fail: it silently discards the running simulation. This flag is the guard of that
# real process-level constraint, so it must live at module level; it is the only
# module state here, set and cleared under the lock by SumoHighway alone.
_LIBSUMO_LOCK = threading.Lock()
_libsumo_in_use = False


@dataclass(frozen=True)
class StepResult:
    """What one decision step did.

    Attributes:
        lanes: Actual lane of each agent after the step, shape ``(drivers,)``, int64.
            An agent no longer in the simulation keeps its last known lane.
        occupancy: Agents per road, ``np.bincount(lanes, minlength=roads)``,
            shape ``(roads,)``, int64; background vehicles are not counted.
        requested: Agents (present in the simulation) whose target lane differed
            from their lane before the step.
        completed: Of those, how many are on their target lane after the step.
        missing: Agents not found on the route after the step (collided, teleporting,
            or arrived at the route's end).
    """

    lanes: np.ndarray
    occupancy: np.ndarray
    requested: int
    completed: int
    missing: int = 0


def _as_lanes(name: str, value: Any, drivers: int, roads: int) -> np.ndarray:
    """Validate a per-agent lane array and return it as int64 of shape ``(drivers,)``."""
    arr = np.asarray(value)
    if arr.shape != (drivers,):
        raise ConfigError(f"{name}: expected shape ({drivers},), got shape {arr.shape}")
    if arr.dtype.kind not in "iu":
        if arr.dtype.kind != "f" or not np.all(np.isfinite(arr)) or not np.all(arr == np.round(arr)):
            raise ConfigError(f"{name}: expected integer lane indices, got dtype {arr.dtype}")
    out = arr.astype(np.int64, copy=True)
    if drivers and (out.min() < 0 or out.max() >= roads):
        bad = out[(out < 0) | (out >= roads)][0]
        raise ConfigError(f"{name}: lane {int(bad)} is outside [0, {roads})")
    return out


def lane_requests(
    before: np.ndarray, target: np.ndarray, present: np.ndarray, pending: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Which agents get a lane-change request at a decision, and whose old request is cancelled.

    A ``changeLane`` request stays active for ``lane_change_duration``; when that
    is longer than the decision interval, a change refused at one decision could
    still happen during a later one, after the driver chose to stay. So every
    driver that stays while a request of theirs is still active gets it cancelled.

    Args:
        before: Each agent's lane at the decision, shape ``(drivers,)``.
        target: Each agent's chosen lane, shape ``(drivers,)``.
        present: Whether each agent is in the simulation, shape ``(drivers,)``, bool.
        pending: Whether each agent has an earlier request still active, shape ``(drivers,)``, bool.

    Returns:
        ``(change, cancel)``: indices of agents to send a request to their target,
        and of agents (staying) whose active request is to be replaced by "stay".
    """
    stay = target == before
    return np.flatnonzero(~stay & present), np.flatnonzero(stay & present & pending)


def _as_int(name: str, value: Any, low: int, high: int | None = None) -> int:
    """Validate an integer argument in ``[low, high)``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ConfigError(f"{name}: expected an integer, got {value!r}")
    if value < low or (high is not None and value >= high):
        upper = "" if high is None else f" and < {high}"
        raise ConfigError(f"{name}: expected an integer >= {low}{upper}, got {value!r}")
    return int(value)


def libsumo_in_use() -> bool:
    """Whether a :class:`SumoHighway` holds this process's one libsumo simulation now."""
    with _LIBSUMO_LOCK:
        return _libsumo_in_use


class SumoHighway:
    """A SUMO highway whose lanes are the roads of the traffic problem.

    Use it as a context manager; :meth:`close` is idempotent::

        with SumoHighway(SumoConfig(network=path), roads=9, drivers=50, seed=1) as hw:
            lanes = hw.reset(start_lanes, episode_seed=7)
            result = hw.step(target_lanes)

    Only one libsumo-backed instance may be open per process (libsumo's own
    limit); opening a second raises :class:`~quicr_traffic.errors.SimulatorError`.
    TraCI-backed instances (``use_traci=True`` or ``config.gui``) run SUMO as a
    separate process and have no such limit.

    Agent ``i`` is SUMO vehicle ``"agent{i}"``; background vehicles are
    ``"bg{k}"``. Road ``j`` is lane ``j`` (0 = rightmost) of every edge of
    ``config.route``.

    Any error SUMO raises is turned into a :class:`SimulatorError` after the
    simulation has been closed.
    """

    #: Called after every simulation step of :meth:`step` when set; a subclass
    #: (the ring, :mod:`quicr_traffic.sumo.ring`) samples lane speeds through it.
    _sample_step: Any = None

    def __init__(
        self,
        config: SumoConfig,
        *,
        roads: int,
        drivers: int,
        seed: int,
        use_traci: bool = False,
    ) -> None:
        """Start SUMO on ``config.network``.

        Args:
            config: Network, timing and traffic settings.
            roads: Number of roads ``m``; lanes ``0 .. m-1`` of the edge are used, >= 1.
            drivers: Number of agent vehicles ``n``, >= 1.
            seed: SUMO ``--seed`` of the started simulation, in ``[0, 2**31)``.
                Each :meth:`reset` reloads with its own ``episode_seed``.
            use_traci: Run headless ``sumo`` over TraCI instead of libsumo
                (slower; for comparison). ``config.gui`` implies TraCI.

        Raises:
            ConfigError: a bad argument, or a network or route that fails
                :func:`~quicr_traffic.sumo.network.read_route` (e.g. fewer lanes than ``roads``).
            SimulatorError: another libsumo simulation is open in this process, no
                display for ``config.gui``, or SUMO failed to start.
        """
        if not isinstance(config, SumoConfig):
            raise ConfigError(f"config: expected a SumoConfig, got {type(config).__name__}")
        self._config = config
        self._roads = _as_int("roads", roads, 1)
        self._drivers = _as_int("drivers", drivers, 1)
        self._seed = _as_int("seed", seed, 0, 2**31)
        if not isinstance(use_traci, bool):
            raise ConfigError(f"use_traci: expected true or false, got {use_traci!r}")
        self._route: RouteInfo = read_route(config.network, config.route, roads=self._roads)
        self._backend = "sumo-gui" if config.gui else ("traci" if use_traci else "libsumo")
        self._closed = True
        self._holds_guard = False
        self._api: Any = None
        self._process: SumoProcess | None = None
        self._episode = False

        self._agent_ids = [f"agent{i}" for i in range(self._drivers)]
        self._bg_ids = [f"bg{k}" for k in range(config.background_vehicles)]
        self._index = {v: i for i, v in enumerate(self._agent_ids)}
        route = self._route
        # Every lane a vehicle on the route can be on, with its road index: the
        # edges' lanes and the junction lanes between consecutive edges.
        self._lane_index = [(f"{e.edge}_{j}", j) for e in route.edges for j in range(route.lanes)]
        self._lane_index += list(route.junction_lanes)
        self._vehicle_routes = self._build_vehicle_routes()
        self._steps = config.steps_per_decision
        self._args = [
            "--net-file", str(config.network.resolve()),
            "--step-length", repr(config.step_length),
            "--begin", "0",
            "--no-step-log", "true",
            # Collisions and teleports are counted by episode_measures(), so the
            # per-event warnings would only flood stderr.
            "--no-warnings", "true",
        ]
        if self._backend == "sumo-gui":
            # On the first start and on every reload: without --start sumo-gui waits
            # for a click and the next TraCI call blocks for ever.
            self._args += ["--start", "true", "--quit-on-end", "true"]
        self._lanes = np.zeros(self._drivers, dtype=np.int64)
        self._present = np.zeros(self._drivers, dtype=bool)
        # Simulated time until which each agent's last lane-change request is active.
        self._request_until = np.full(self._drivers, -math.inf)
        self._start_pos = np.zeros(self._drivers)
        self._counts = {"collisions": 0, "teleports": 0, "arrived": 0}
        self._t0 = 0.0
        self._distance0 = np.zeros(self._drivers)
        self._time_loss0 = np.zeros(self._drivers)
        self._distance = np.zeros(self._drivers)
        self._time_loss = np.zeros(self._drivers)
        #: Each agent's mean speed over the last measured interval (``step(..., measure=True)``),
        #: m/s, shape ``(drivers,)``.
        self.last_speeds = np.zeros(self._drivers)
        self._start()

    # ------------------------------------------------------------------ start/close

    def _start(self) -> None:
        global _libsumo_in_use
        cmd_args = self._args + ["--seed", str(self._seed)]
        if self._backend == "libsumo":
            libsumo = import_libsumo()
            self._errors: tuple[type[BaseException], ...] = (
                libsumo.TraCIException,
                libsumo.FatalTraCIError,
            )
            with _LIBSUMO_LOCK:
                if _libsumo_in_use:
                    raise SimulatorError(
                        "a libsumo SumoHighway is already open in this process; libsumo holds one "
                        "simulation per process (a second start would silently wipe the first). "
                        "close() the open one first, or pass use_traci=True (the PettingZoo env: backend=\"traci\")"
                    )
                if libsumo.simulation.isLoaded():
                    raise SimulatorError(
                        "libsumo already runs a simulation in this process (started outside "
                        "SumoHighway); close it first, or pass use_traci=True (the PettingZoo env: backend=\"traci\")"
                    )
                _libsumo_in_use = True
                self._holds_guard = True
            try:
                libsumo.start([sumo_binary("sumo"), *cmd_args])
            except self._errors as exc:
                self._release_guard()
                raise SimulatorError(f"libsumo failed to start on {self._args[1]!r}: {exc}") from exc
            except BaseException:
                self._release_guard()
                raise
            self._api = libsumo
            constants = libsumo.constants
        else:
            traci = import_traci()
            self._errors = (traci.exceptions.TraCIException, traci.exceptions.FatalTraCIError, OSError)
            if self._backend == "sumo-gui":
                check_display()
            binary = sumo_binary("sumo-gui" if self._backend == "sumo-gui" else "sumo")
            # The label only has to be unique among this process's live connections.
            label = f"quicr-traffic-{os.getpid()}-{id(self):x}"
            self._process = SumoProcess([binary, *cmd_args], label)
            self._api = self._process.connection
            constants = traci.constants
        # Simulation variables summed over steps: colliding, teleporting, arrived vehicles.
        self._sim_vars = [
            constants.VAR_COLLIDING_VEHICLES_NUMBER,
            constants.VAR_TELEPORT_STARTING_VEHICLES_NUMBER,
            constants.VAR_ARRIVED_VEHICLES_NUMBER,
        ]
        self._closed = False

    def _release_guard(self) -> None:
        global _libsumo_in_use
        if self._holds_guard:
            with _LIBSUMO_LOCK:
                _libsumo_in_use = False
            self._holds_guard = False

    def close(self) -> None:
        """Close the simulation and release the libsumo guard; safe to call again."""
        if self._closed:
            return
        self._closed = True
        self._episode = False
        api, self._api = self._api, None
        process, self._process = self._process, None
        try:
            if process is not None:
                process.close()  # the TraCI connection and the child process
            else:
                api.close()
        except self._errors:
            pass  # closing after a SUMO failure: nothing is left to release
        finally:
            self._release_guard()

    def __enter__(self) -> SumoHighway:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def _failure(self, exc: BaseException, during: str) -> SimulatorError:
        """Close the simulation and build the SimulatorError for ``exc``."""
        self.close()
        return SimulatorError(
            f"SUMO ({self._backend}) failed during {during}: {type(exc).__name__}: {exc}; "
            "the simulation was closed"
        )

    def _check_open(self, what: str) -> None:
        if self._closed:
            raise SimulatorError(f"{what}: this SumoHighway is closed")

    # ------------------------------------------------------------------ properties

    @property
    def config(self) -> SumoConfig:
        """The configuration this highway was built with."""
        return self._config

    @property
    def roads(self) -> int:
        """Number of roads (lanes used by agents)."""
        return self._roads

    @property
    def drivers(self) -> int:
        """Number of agent vehicles."""
        return self._drivers

    @property
    def backend(self) -> str:
        """``"libsumo"``, ``"traci"`` or ``"sumo-gui"``."""
        return self._backend

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return self._closed

    @property
    def route(self) -> RouteInfo:
        """The edges driven along: lane count, lengths, lane speeds, closed or not."""
        return self._route

    @property
    def agent_ids(self) -> tuple[str, ...]:
        """SUMO vehicle id of each agent, index ``i`` = driver ``i``."""
        return tuple(self._agent_ids)

    @property
    def lane_ids(self) -> tuple[str, ...]:
        """SUMO id of every lane read for occupancy: the edges' lanes in route order,
        then the junction lanes; on a one-edge route, index = lane index."""
        return tuple(lane for lane, _ in self._lane_index)

    @property
    def lanes(self) -> np.ndarray:
        """Each agent's lane as last read (a copy), shape ``(drivers,)``, int64."""
        return self._lanes.copy()

    @property
    def process_id(self) -> int | None:
        """Process id of the ``sumo``/``sumo-gui`` child over TraCI (None for libsumo)."""
        return None if self._process is None else self._process.pid

    @property
    def sumo_version(self) -> str:
        """SUMO's version string, e.g. ``"SUMO 1.28.0"``."""
        self._check_open("sumo_version")
        try:
            return str(self._api.getVersion()[1])
        except self._errors as exc:
            raise self._failure(exc, "sumo_version") from exc

    @property
    def sumo(self) -> ModuleType | Any:
        """The raw ``libsumo`` module or TraCI connection, for inspection.

        Commands sent through it bypass this object's bookkeeping; reading is safe.
        """
        self._check_open("sumo")
        return self._api

    # ------------------------------------------------------------------ episodes

    def reset(
        self,
        start_lanes: np.ndarray,
        *,
        episode_seed: int,
        start_positions: np.ndarray | None = None,
    ) -> np.ndarray:
        """Start a new episode in the running simulation (``load``, no new process).

        The simulation is reloaded with ``--seed episode_seed``; agent ``i`` is
        inserted on lane ``start_lanes[i]`` at a position drawn from
        ``numpy.random.default_rng(episode_seed)`` in the first
        ``config.start_region`` metres of the route (fronts at least 10 m apart per
        lane; the whole ring at most on a closed route), with ``departSpeed="max"``
        (the fastest safe speed; 0 on a closed route), and lane change mode 512. A vehicle placed on a
        later edge of the route starts its SUMO route there. Background vehicles get
        random lanes among the route's passenger lanes and keep SUMO's own lane changing.

        Args:
            start_lanes: Start lane of each agent, shape ``(drivers,)``, ints in ``[0, roads)``.
            episode_seed: Seed of SUMO and of the placement, in ``[0, 2**31)``.
            start_positions: Optional agent start positions (vehicle front), metres
                along the route from its start, shape ``(drivers,)``; replaces the
                drawn ones. Overlapping positions can delay insertion.

        Returns:
            The agents' actual lanes, shape ``(drivers,)``, int64.

        Raises:
            ConfigError: a bad argument, or the vehicles do not fit on the route.
            SimulatorError: the highway is closed, SUMO failed, or some vehicles
                could not be inserted within one decision interval.
        """
        self._check_open("reset")
        self._episode = False
        lanes = _as_lanes("start_lanes", start_lanes, self._drivers, self._roads)
        seed = _as_int("episode_seed", episode_seed, 0, 2**31)
        rng = np.random.default_rng(seed)
        route = self._route
        passenger = np.asarray(route.passenger_lanes, dtype=np.int64)
        bg_lanes = passenger[rng.integers(0, passenger.size, size=len(self._bg_ids))]
        all_lanes = np.concatenate([lanes, bg_lanes])
        region = min(self._config.start_region, route.length) if route.closed else self._config.start_region
        need = layout.required_length(all_lanes, region)
        if need > route.length:
            raise ConfigError(
                f"start_lanes: {int(np.bincount(all_lanes).max())} vehicles on one lane need "
                f"{need:.0f} m, more than the {route.length:.0f} m route {list(route.edge_ids)}"
            )
        pos = layout.start_positions(all_lanes, rng, region)
        if start_positions is not None:
            given = np.asarray(start_positions, dtype=np.float64)
            if given.shape != (self._drivers,):
                raise ConfigError(
                    f"start_positions: expected shape ({self._drivers},), got shape {given.shape}"
                )
            if not np.all((given >= 0) & (given <= route.length)):
                raise ConfigError(
                    f"start_positions: expected metres in [0, {route.length:g}], got {given!r}"
                )
            pos[: self._drivers] = given
        # The edge each vehicle starts on, and its position on that edge.
        offsets = np.asarray(route.offsets)
        edge_of = np.clip(np.searchsorted(offsets, pos, side="right") - 1, 0, offsets.size - 1)
        local = pos - offsets[edge_of]
        ids = self._agent_ids + self._bg_ids
        api = self._api
        try:
            api.load(self._args + ["--seed", str(seed)])
            for k, edges in enumerate(self._vehicle_routes):
                api.route.add(f"{_ROUTE_ID}{k}", edges)
            # Front to back, so each vehicle is inserted behind an already placed
            # leader and departSpeed="max" sees it. On a ring every vehicle has a
            # leader, and the first one inserted cannot see its own: there all start
            # at rest, so no vehicle is inserted onto a faster follower.
            speed = "0" if route.closed else "max"
            for k in np.argsort(-pos, kind="stable"):
                vid = ids[k]
                api.vehicle.add(
                    vid, f"{_ROUTE_ID}{edge_of[k]}", departLane=str(int(all_lanes[k])),
                    departPos=f"{local[k]:.2f}", departSpeed=speed,
                )
                if k < self._drivers:
                    self._configure_agent(vid)
            api.simulation.subscribe(self._sim_vars)
            api.simulationStep()
            settle = 0
            total = len(ids)
            while api.vehicle.getIDCount() < total and settle < self._steps:
                api.simulationStep()
                settle += 1
            inserted = api.vehicle.getIDCount()
            self._t0 = api.simulation.getTime()
            self._start_pos = pos[: self._drivers].copy()
            self._request_until[:] = -math.inf
            self._lanes[:] = lanes
            self._read_lanes()
            if settle:
                # Vehicles already moved while others waited: measure from here.
                self._distance0 = np.array([api.vehicle.getDistance(v) for v in self._agent_ids])
                self._time_loss0 = np.array([api.vehicle.getTimeLoss(v) for v in self._agent_ids])
            else:
                self._distance0 = np.zeros(self._drivers)
                self._time_loss0 = np.zeros(self._drivers)
        except self._errors as exc:
            raise self._failure(exc, "reset") from exc
        if inserted < total or not self._present.all():
            raise SimulatorError(
                f"reset: only {inserted} of {total} vehicles were inserted after {settle + 1} "
                f"simulation steps ({int(self._present.sum())} of {self._drivers} agents); "
                "start positions overlap or the route is too full"
            )
        self._distance = self._distance0.copy()
        self._time_loss = self._time_loss0.copy()
        self._counts = {"collisions": 0, "teleports": 0, "arrived": 0}
        self._episode = True
        return self._lanes.copy()

    def _build_vehicle_routes(self) -> list[list[str]]:
        """The SUMO route of a vehicle that starts on edge ``k`` of the route, for every ``k``.

        On an open route it is the rest of the route; on a closed one the loop
        from edge ``k``, repeated to last :data:`_LOOP_SECONDS` at full speed.
        """
        edges = list(self._route.edge_ids)
        if not self._route.closed:
            return [edges[k:] for k in range(len(edges))]
        reach = _LOOP_SECONDS * 2.0 * self._route.max_speed()
        loops = math.ceil(reach / self._route.length) + 1
        return [(edges[k:] + edges[:k]) * loops for k in range(len(edges))]

    def _read_lanes(self) -> None:
        """Update ``_lanes`` (keeping last known lanes) and ``_present`` from SUMO.

        One ``lane.getLastStepVehicleIDs`` call per lane of the route, not one call
        per vehicle.
        """
        get_ids = self._api.lane.getLastStepVehicleIDs
        index_get = self._index.get
        lanes = self._lanes
        present = self._present
        present[:] = False
        for lane_id, j in self._lane_index:
            rows = [r for r in map(index_get, get_ids(lane_id)) if r is not None]
            if rows:
                lanes[rows] = j
                present[rows] = True
        if self._route.lanes > self._roads and lanes.max(initial=0) >= self._roads:
            raise SimulatorError(
                f"an agent is on lane {int(lanes.max())}, outside the {self._roads} roads"
            )

    def _configure_agent(self, vid: str) -> None:
        """An agent's driving settings: lane-change mode 512 (no lane change of its own, safety
        kept) and the config's overtaking rule and driver imperfection. SUMO forgets the mode
        when it loads a saved state, so a replay calls this again for every agent."""
        vehicle = self._api.vehicle
        vehicle.setLaneChangeMode(vid, AGENT_LANE_CHANGE_MODE)
        if self._config.overtake_right:
            vehicle.setParameter(vid, "laneChangeModel.lcOvertakeRight", "1")
        if self._config.imperfection is not None:
            vehicle.setImperfection(vid, self._config.imperfection)

    def settle(self) -> StepResult:
        """One more decision interval in which every agent stays: each pending lane-change
        request is cancelled (:func:`lane_requests`), so the lanes at its start are the lanes
        all through it, and it is measured (:attr:`last_speeds`)."""
        self._check_open("settle")
        if not self._episode:
            raise SimulatorError("settle: call reset() first")
        return self.step(self._lanes.copy(), measure=True)

    def step(self, target_lanes: np.ndarray, *, measure: bool = False) -> StepResult:
        """Request lane changes, simulate one decision interval, read the lanes.

        ``vehicle.changeLane(v, target, config.lane_change_duration)`` is sent only
        for agents whose target differs from their current lane; an agent that
        stays while an earlier request of theirs is still active (a duration longer
        than the decision interval) has it replaced by a request to stay
        (:func:`lane_requests`). Then ``config.steps_per_decision`` simulation steps run.

        Args:
            target_lanes: Target lane of each agent, shape ``(drivers,)``, ints in ``[0, roads)``.
            measure: also measure each agent's mean speed over the interval (odometer
                difference over the interval's duration, m/s) into :attr:`last_speeds`;
                two getters per agent.

        Returns:
            The :class:`StepResult` of this decision step.

        Raises:
            ConfigError: bad ``target_lanes``.
            SimulatorError: the highway is closed, :meth:`reset` was not called, or
                SUMO failed.
        """
        self._check_open("step")
        if not self._episode:
            raise SimulatorError("step: call reset() before the first step()")
        target = _as_lanes("target_lanes", target_lanes, self._drivers, self._roads)
        before = self._lanes
        api = self._api
        c = self._sim_vars
        counts = self._counts
        try:
            change = self._send_lane_requests(before, target)
            if measure:
                started = self._odometers()
            step = api.simulationStep
            results = api.simulation.getSubscriptionResults
            col = tel = arr = 0
            sample = self._sample_step
            for _ in range(self._steps):
                step()
                r = results()
                col += r[c[0]]
                tel += r[c[1]]
                arr += r[c[2]]
                if sample is not None:
                    sample()
            self._read_lanes()
            if measure:
                # An agent that left during the interval counts as standing still.
                moved = np.nan_to_num(self._odometers() - started, nan=0.0)
                self.last_speeds = moved / (self._steps * self._config.step_length)
        except self._errors as exc:
            raise self._failure(exc, "step") from exc
        counts["collisions"] += col
        counts["teleports"] += tel
        counts["arrived"] += arr
        lanes = self._lanes.copy()
        occupancy = np.bincount(lanes, minlength=self._roads)
        completed = int(np.count_nonzero(lanes[change] == target[change]))
        return StepResult(
            lanes=lanes,
            occupancy=occupancy,
            requested=int(change.size),
            completed=completed,
            missing=int(self._drivers - np.count_nonzero(self._present)),
        )

    def _send_lane_requests(self, before: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Send this decision's ``changeLane`` commands; return the agents asked to change.

        Cancelling is a request for the current lane for one decision interval: it
        replaces the vehicle's active request, and with lane-change mode 512 the
        vehicle would not change lanes by itself anyway.
        """
        now = self._api.simulation.getTime()
        change, cancel = lane_requests(before, target, self._present, self._request_until > now)
        change_lane = self._api.vehicle.changeLane
        ids = self._agent_ids
        duration = self._config.lane_change_duration
        for i in change.tolist():
            change_lane(ids[i], int(target[i]), duration)
        interval = self._config.decision_interval
        for i in cancel.tolist():
            change_lane(ids[i], int(before[i]), interval)
        self._request_until[change] = now + duration
        self._request_until[cancel] = now + interval
        return change

    def _odometers(self) -> np.ndarray:
        """Each present agent's odometer (m); NaN for agents not in the simulation."""
        out = np.full(self._drivers, np.nan)
        distance = self._api.vehicle.getDistance
        ids = self._agent_ids
        for i in np.flatnonzero(self._present).tolist():
            out[i] = distance(ids[i])
        return out

    def positions(self) -> np.ndarray:
        """Each agent's position along the route (vehicle front), metres from its start.

        The start position plus the odometer, taken modulo the loop length on a
        closed route. One getter per agent: meant for pictures, not every step.

        Returns:
            Shape ``(drivers,)``, float64; NaN for agents no longer in the simulation.

        Raises:
            SimulatorError: the highway is closed, :meth:`reset` was not called, or SUMO failed.
        """
        self._check_open("positions")
        if not self._episode:
            raise SimulatorError("positions: call reset() first")
        out = np.full(self._drivers, np.nan)
        try:
            for i in np.flatnonzero(self._present).tolist():
                out[i] = self._start_pos[i] + self._api.vehicle.getDistance(self._agent_ids[i])
        except self._errors as exc:
            raise self._failure(exc, "positions") from exc
        return np.mod(out, self._route.length) if self._route.closed else out

    def episode_measures(self) -> dict[str, float]:
        """Traffic measures since the last :meth:`reset`.

        Returns:
            A dict with

            * ``mean_speed``: m/s, the agents' mean speed over agents and simulation
              steps, computed as total odometer distance / (drivers * elapsed time);
              an agent that left the simulation counts its distance up to the
              last call of this method while it was present, and 0 after;
            * ``time_loss``: s, total SUMO time loss of the agents (time lost against
              driving at their desired speed), same rule for agents that left;
            * ``collisions``: vehicles in collisions, summed over simulation steps
              (``simulation.getCollidingVehiclesNumber``; all vehicles);
            * ``teleports``: teleports started, summed over steps (all vehicles);
            * ``arrived``: vehicles that reached the end of the route (all vehicles);
            * ``missing``: agents not on the route after the last step;
            * ``elapsed``: simulated seconds since the end of :meth:`reset`.

        Raises:
            SimulatorError: the highway is closed, :meth:`reset` was not called, or
                SUMO failed.
        """
        self._check_open("episode_measures")
        if not self._episode:
            raise SimulatorError("episode_measures: call reset() first")
        api = self._api
        try:
            elapsed = api.simulation.getTime() - self._t0
            # One pair of getters per agent, but once per call (episode), not per step.
            for i in np.flatnonzero(self._present).tolist():
                v = self._agent_ids[i]
                self._distance[i] = api.vehicle.getDistance(v)
                self._time_loss[i] = api.vehicle.getTimeLoss(v)
        except self._errors as exc:
            raise self._failure(exc, "episode_measures") from exc
        distance = float(np.sum(self._distance - self._distance0))
        return {
            "mean_speed": distance / (self._drivers * elapsed) if elapsed > 0 else 0.0,
            "time_loss": float(np.sum(self._time_loss - self._time_loss0)),
            "collisions": int(self._counts["collisions"]),
            "teleports": int(self._counts["teleports"]),
            "arrived": int(self._counts["arrived"]),
            "missing": int(self._drivers - np.count_nonzero(self._present)),
            "elapsed": float(elapsed),
        }

