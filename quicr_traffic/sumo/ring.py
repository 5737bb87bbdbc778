"""The congestible SUMO ring: a closed two-edge loop whose density stays constant.

On the straight highway, vehicles spread over 8 km drive in free flow, where a
lane's speed does not depend on how many vehicles share it. On a closed ring
(``networks/ring9_n{N}.net.xml``, built by ``networks/make_rings.py``) nobody
leaves and the lap length scales with the driver count, so a lane's density is
set by its vehicle count alone and runs from free flow to a jam.

:class:`SumoRing` is a :class:`~quicr_traffic.sumo.highway.SumoHighway` with
three differences:

* vehicles loop over the route ``ab, ba, ab, ...`` and are placed around the
  whole lap at reset, evenly spread per lane with a random offset and jitter;
* a lane index is read on both edges and on the ~1 m junction lanes between
  them (netconvert keeps lane ``i`` -> lane ``i`` across the junctions), so a
  vehicle crossing the junction keeps its road;
* ``step(..., measure=True)`` samples each lane's sum of vehicle speeds after
  every simulation step of the interval: the lane's *flow* in vehicle-metres per
  second, the quantity the road utility ``f_j(k) = w_j k v_j(k)`` models.

Background vehicles are not supported on the ring (every vehicle is an agent),
so the lane sums are sums over agents.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quicr_traffic.calibration import network_digest
from quicr_traffic.errors import ConfigError, SimulatorError
from quicr_traffic.sumo._deps import import_sumolib
from quicr_traffic.sumo.config import SumoConfig
from quicr_traffic.sumo.network import RING_EDGES
from quicr_traffic.sumo.highway import StepResult, SumoHighway, _as_int, _as_lanes

#: The edge a vehicle enters from each junction of the ring (``networks/make_rings.py``: node
#: ``a`` joins ``ba`` to ``ab``, node ``b`` joins ``ab`` to ``ba``), by internal edge id prefix.
_EDGE_AFTER = {":a": "ab", ":b": "ba"}
#: Smallest front-to-front distance between two vehicles placed on one lane, metres:
#: SUMO's default car is 5 m long and keeps a 2.5 m minimum gap.
MIN_SPACING = 7.6
#: Metres kept free at the start of each edge, so that a vehicle's body is on its edge.
EDGE_MARGIN = 7.5
#: Metres of route per vehicle: far more than any episode drives (30 m/s for an hour).
_ROUTE_METRES = 120_000.0


@dataclass(frozen=True)
class RingInfo:
    """The geometry of a ring network.

    Attributes:
        lanes: lanes per edge (the same on both edges).
        edge_lengths: length of ``ab`` and ``ba``, metres.
        lap: metres of one lap of a lane (both edges plus the junction lanes).
        speeds: speed limit per lane index, m/s.
        lane_index: lane id -> lane index, for every lane of the ring (junction lanes included).
        digest: :func:`network_digest` of the file.
    """

    lanes: int
    edge_lengths: tuple[float, float]
    lap: float
    speeds: tuple[float, ...]
    lane_index: dict[str, int]
    digest: str

    @property
    def usable(self) -> float:
        """Metres of lap on which vehicle fronts are placed at reset."""
        return sum(self.edge_lengths) - 2 * EDGE_MARGIN

    def capacity(self) -> int:
        """Most vehicles one lane holds at reset (``usable / MIN_SPACING``)."""
        return int(self.usable // MIN_SPACING)


def read_ring(network: Path) -> RingInfo:
    """Read and check a ring network.

    Raises:
        ConfigError: the file is not a readable network, or not a ring: edges other
            than ``ab`` and ``ba``, different lane counts or speeds on the two, or a
            junction that does not keep the lane index.
    """
    sumolib = import_sumolib()
    try:
        net = sumolib.net.readNet(str(network), withInternal=True)
    except Exception as exc:  # sumolib raises KeyError, SAXParseException, ... on bad files
        raise ConfigError(f"network: {str(network)!r} is not a readable SUMO network ({type(exc).__name__}: {exc})") from exc
    edges = sorted(e.getID() for e in net.getEdges(withInternal=False))
    if edges != sorted(RING_EDGES):
        raise ConfigError(f"network: {str(network)!r} is not a ring: expected edges 'ab' and 'ba', found {edges}")
    ab, ba = net.getEdge("ab"), net.getEdge("ba")
    speeds = tuple(float(lane.getSpeed()) for lane in ab.getLanes())
    if ab.getLaneNumber() != ba.getLaneNumber() or speeds != tuple(float(lane.getSpeed()) for lane in ba.getLanes()):
        raise ConfigError(f"network: the ring {str(network)!r} has different lanes on 'ab' and 'ba'")
    lane_index: dict[str, int] = {}
    junction = 0.0
    for here, there in ((ab, ba), (ba, ab)):
        for lane in here.getLanes():
            lane_index[lane.getID()] = lane.getIndex()
            outgoing = [c for c in lane.getOutgoing() if c.getToLane().getEdge() is there]
            if [c.getToLane().getIndex() for c in outgoing] != [lane.getIndex()]:
                raise ConfigError(
                    f"network: lane {lane.getID()!r} of the ring {str(network)!r} does not continue on lane "
                    f"{lane.getIndex()} of {there.getID()!r} (build it with networks/build.py)"
                )
            via = outgoing[0].getViaLaneID()
            if via:
                # SumoRing reads a vehicle's road as its lane index, on the junction too.
                if net.getLane(via).getIndex() != lane.getIndex():
                    raise ConfigError(
                        f"network: the junction lane {via!r} of the ring {str(network)!r} has index "
                        f"{net.getLane(via).getIndex()}, not that of {lane.getID()!r} ({lane.getIndex()})"
                    )
                lane_index[via] = lane.getIndex()
                if lane.getIndex() == 0:
                    junction += net.getLane(via).getLength()
    return RingInfo(
        lanes=ab.getLaneNumber(),
        edge_lengths=(float(ab.getLength()), float(ba.getLength())),
        lap=float(ab.getLength() + ba.getLength() + junction),
        speeds=speeds,
        lane_index=lane_index,
        digest=network_digest(network),
    )


def ring_positions(lanes: np.ndarray, rng: np.random.Generator, usable: float) -> np.ndarray:
    """Where each vehicle's front starts, as metres along the usable lap.

    The ``k`` vehicles of a lane are spread evenly (spacing ``s = usable / k``),
    with a random offset of the whole lane and a random jitter of each vehicle of
    up to a quarter of the free gap ``s - MIN_SPACING``, so two vehicles are
    always at least ``MIN_SPACING`` apart.

    Args:
        lanes: lane index of each vehicle, shape ``(n,)``.
        rng: source of randomness; the result is a pure function of its state.
        usable: metres of lap available, > 0.

    Returns:
        Positions in ``[0, usable)``, shape ``(n,)``.
    """
    lanes = np.asarray(lanes, dtype=np.int64)
    pos = np.empty(lanes.shape[0], dtype=np.float64)
    for lane in np.unique(lanes):
        idx = np.flatnonzero(lanes == lane)
        k = idx.size
        spacing = usable / k
        jitter = max(0.0, spacing - MIN_SPACING) / 4
        slots = rng.uniform(0.0, spacing) + spacing * np.arange(k) + rng.uniform(-jitter, jitter, size=k)
        pos[idx[rng.permutation(k)]] = np.mod(slots, usable)
    return pos


def ring_departures(pos: np.ndarray, edge_lengths: tuple[float, float]) -> list[tuple[str, float]]:
    """``(edge, departPos)`` of each position along the usable lap (see :func:`ring_positions`).

    The first ``EDGE_MARGIN`` metres of each edge are skipped, so a vehicle's body
    (5 m) is on its own edge and not across the junction.
    """
    first = edge_lengths[0] - EDGE_MARGIN
    return [("ab", EDGE_MARGIN + p) if p < first else ("ba", EDGE_MARGIN + p - first) for p in np.asarray(pos).tolist()]


class SumoRing(SumoHighway):
    """A SUMO ring whose lanes are the roads of the traffic problem.

    Same use as :class:`SumoHighway` (context manager, ``reset``/``step``,
    ``episode_measures``); ``config.route`` must be ``["ab", "ba"]``. On top,
    ``step(targets, measure=True)`` returns, in :attr:`last_flow`, each lane's
    flow averaged over the interval's simulation steps.
    """

    def __init__(self, config: SumoConfig, *, roads: int, drivers: int, seed: int, use_traci: bool = False) -> None:
        """Start SUMO on the ring ``config.network``.

        Raises:
            ConfigError: as :class:`SumoHighway`, or the network is not a ring, the
                config asks for background vehicles, or ``drivers`` vehicles would not
                fit on one lane.
        """
        if not isinstance(config, SumoConfig):
            raise ConfigError(f"config: expected a SumoConfig, got {type(config).__name__}")
        self._ring = read_ring(config.network)
        if config.background_vehicles:
            raise ConfigError("background_vehicles: the ring has no background traffic (every vehicle is an agent); use 0")
        if tuple(config.route) != RING_EDGES:
            raise ConfigError(f"route: a ring is driven along ['ab', 'ba'], got {list(config.route)!r}")
        capacity = self._ring.capacity()
        if isinstance(drivers, (int, np.integer)) and not isinstance(drivers, bool) and drivers > capacity:
            raise ConfigError(
                f"drivers: {drivers} vehicles do not fit on one lane of the {self._ring.lap:.0f} m ring "
                f"{str(config.network)!r} (at most {capacity}); use the ring built for this driver count"
            )
        super().__init__(config, roads=roads, drivers=drivers, seed=seed, use_traci=use_traci)
        # Every lane of the ring (both edges and the junction lanes) with its road index: the
        # base class's bulk lane read then covers the junctions too.
        self._lane_index = list(self._ring.lane_index.items())
        laps = math.ceil(_ROUTE_METRES / self._ring.lap)
        self._routes = {"ab": ["ab", "ba"] * laps, "ba": ["ba", "ab"] * laps}
        self._flow_sum = np.zeros(self._roads)
        self._samples = 0
        self.last_flow = np.zeros(self._roads)
        # The saved state of the settled interval: (file, lanes, presence, request bookkeeping).
        self._state_dir: str | None = None
        self._state: tuple[str, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._measures_before_replay: dict[str, float] | None = None

    @property
    def ring(self) -> RingInfo:
        """The ring's geometry."""
        return self._ring

    # ------------------------------------------------------------------ episodes

    def reset(self, start_lanes: np.ndarray, *, episode_seed: int, start_positions: np.ndarray | None = None) -> np.ndarray:
        """Start a new episode: reload SUMO and place every agent on its lane around the ring.

        Args:
            start_lanes: start lane of each agent, shape ``(drivers,)``, ints in ``[0, roads)``.
            episode_seed: seed of SUMO and of the placement, in ``[0, 2**31)``.
            start_positions: optional metres along the usable lap per agent,
                shape ``(drivers,)``, replacing the drawn ones.

        Returns:
            The agents' actual lanes, shape ``(drivers,)``.

        Raises:
            ConfigError: a bad argument.
            SimulatorError: the ring is closed, SUMO failed, or some vehicles could
                not be inserted within one decision interval.
        """
        self._check_open("reset")
        self._episode = False
        self._state = None
        self._measures_before_replay = None
        lanes = _as_lanes("start_lanes", start_lanes, self._drivers, self._roads)
        seed = _as_int("episode_seed", episode_seed, 0, 2**31)
        rng = np.random.default_rng(seed)
        usable = self._ring.usable
        pos = ring_positions(lanes, rng, usable)
        if start_positions is not None:
            given = np.asarray(start_positions, dtype=np.float64)
            if given.shape != (self._drivers,) or not np.all((given >= 0) & (given < usable)):
                raise ConfigError(f"start_positions: expected shape ({self._drivers},) and metres in [0, {usable:g})")
            pos = given
        departures = ring_departures(pos, self._ring.edge_lengths)
        api = self._api
        try:
            api.load(self._args + ["--seed", str(seed)])
            for edge, route in self._routes.items():
                api.route.add(f"quicr_loop_{edge}", route)
            # Standing starts: on a closed lap some vehicle always has a follower inserted
            # behind it, and a moving one would make that insertion unsafe (refused).
            for i in np.argsort(-pos, kind="stable").tolist():
                edge, front = departures[i]
                vid = self._agent_ids[i]
                api.vehicle.add(vid, f"quicr_loop_{edge}", departLane=str(int(lanes[i])),
                                departPos=f"{front:.2f}", departSpeed="0")
                self._configure_agent(vid)
            # No lane subscriptions: SUMO refreshes a subscription after every simulation
            # step, and 4 x lanes vehicle-id lists per step cost more than the one bulk
            # read per decision they would replace (measured: benchmarks/bench_sumo.py --ring).
            api.simulation.subscribe(self._sim_vars)
            api.simulationStep()
            settle = 0
            while api.vehicle.getIDCount() < self._drivers and settle < self._steps:
                api.simulationStep()
                settle += 1
            inserted = api.vehicle.getIDCount()
            self._t0 = api.simulation.getTime()
            self._lanes[:] = lanes
            self._read_lanes()
            self._distance0 = np.array([api.vehicle.getDistance(v) for v in self._agent_ids]) if settle else np.zeros(self._drivers)
            self._time_loss0 = np.array([api.vehicle.getTimeLoss(v) for v in self._agent_ids]) if settle else np.zeros(self._drivers)
        except self._errors as exc:
            raise self._failure(exc, "reset") from exc
        if inserted < self._drivers or not self._present.all():
            raise SimulatorError(
                f"reset: only {inserted} of {self._drivers} vehicles were inserted on the ring after {settle + 1} "
                "simulation steps; the lane is too full"
            )
        self._distance = self._distance0.copy()
        self._time_loss = self._time_loss0.copy()
        self._counts = {"collisions": 0, "teleports": 0, "arrived": 0}
        # The base class's bookkeeping: no lane-change request is active, and positions()
        # counts along the lap from where each agent was placed.
        self._request_until[:] = -math.inf
        junction = self._ring.lap - sum(self._ring.edge_lengths)
        self._start_pos = np.array([front if edge == "ab" else self._ring.edge_lengths[0] + junction / 2 + front
                                    for edge, front in departures])
        self._episode = True
        return self._lanes.copy()

    def _read_lanes(self) -> None:
        """Update lanes and presence: each vehicle's lane index, on the edges and the junction lanes alike.

        Every vehicle on the ring is an agent and :func:`read_ring` checked that a
        junction lane has the index of the lanes it joins, so one id list and one
        getter per present vehicle replace one id list per lane (a third of the time).
        """
        api = self._api
        on_road = api.vehicle.getIDList()  # collided, teleporting or arrived vehicles are not listed
        rows = [self._index[v] for v in on_road]
        lane_of = api.vehicle.getLaneIndex
        self._present[:] = False
        self._present[rows] = True
        self._lanes[rows] = [lane_of(v) for v in on_road]
        if self._lanes.max(initial=0) >= self._roads:
            raise SimulatorError(f"an agent is on lane {int(self._lanes.max())}, outside the {self._roads} roads")

    def _sample_flow(self) -> None:
        # Sum of speeds per lane index = mean speed x vehicle count, over both edges
        # and the junction lanes; every vehicle on the ring is an agent. Two plain
        # getters per lane: cheaper than a subscription refreshed after every step.
        count_of = self._api.lane.getLastStepVehicleNumber
        speed_of = self._api.lane.getLastStepMeanSpeed
        flow, roads = self._flow_sum, self._roads
        for lane_id, j in self._lane_index:
            count = count_of(lane_id)
            if count and j < roads:
                flow[j] += speed_of(lane_id) * count
        self._samples += 1

    def step(self, target_lanes: np.ndarray, *, measure: bool = False) -> StepResult:
        """One decision step as :meth:`SumoHighway.step`; with ``measure``, also the lane flows.

        Args:
            target_lanes: target lane of each agent, shape ``(drivers,)``.
            measure: sample every lane's sum of speeds after each simulation step and
                store the mean over the interval in :attr:`last_flow` (vehicle-m/s per lane,
                shape ``(roads,)``).
        """
        if not measure:
            return super().step(target_lanes)
        self._flow_sum = np.zeros(self._roads)
        self._samples = 0
        self._sample_step = self._sample_flow
        try:
            result = super().step(target_lanes, measure=True)
        finally:
            self._sample_step = None
        self.last_flow = self._flow_sum / max(self._samples, 1)
        return result

    # ------------------------------------------------------------------ counterfactual replays

    def settle(self, *, save_state: bool = False) -> StepResult:
        """The settled interval (:meth:`SumoHighway.settle`), measured: :attr:`last_flow` and
        :attr:`last_speeds` are of it.

        Args:
            save_state: first save SUMO's state, so that :meth:`replay` can re-simulate the
                interval with a vehicle removed or moved.
        """
        self._check_open("settle")
        if not self._episode:
            raise SimulatorError("settle: call reset() first")
        if save_state:
            if self._state_dir is None:
                self._state_dir = tempfile.mkdtemp(prefix="quicr-traffic-state-")
            self._state = (str(Path(self._state_dir) / "settle.xml"), self._lanes.copy(), self._present.copy(),
                           self._request_until.copy())
            try:
                self._api.simulation.saveState(self._state[0])
            except self._errors as exc:
                raise self._failure(exc, "settle") from exc
        self._measures_before_replay = None
        step = self.step(self._lanes.copy(), measure=True)
        return step

    def replay(self, *, remove: int | Sequence[int] | None = None, move: tuple[int, int] | None = None) -> np.ndarray:
        """Re-simulate the settled interval from its saved state with one agent removed or moved.

        The same SUMO state and, with drivers that do not dawdle (``imperfection = 0``), the
        same dynamics: a replay with no edit reproduces the interval's flows to within the
        state file's rounding. The simulation is left at the end of the replay; the episode's
        measures (:meth:`episode_measures`) stay those of the factual interval.

        Args:
            remove: an agent index, or several: those vehicles leave before the interval (QUICR's
                counterfactual: the driver in the absorbing state; several at once for the joint
                estimate, one per lane).
            move: ``(agent, lane)``: that vehicle is put on ``lane`` of its current edge, in the
                middle of the largest gap between that lane's vehicles there (DL's counterfactual:
                the driver on the lane it came from).

        Returns:
            Each lane's flow over the replayed interval, veh·m/s, shape ``(roads,)``.

        Raises:
            SimulatorError: no saved state (``settle(save_state=True)``), or SUMO failed.
        """
        self._check_open("replay")
        if self._state is None:
            raise SimulatorError("replay: no saved state; call settle(save_state=True) first")
        if remove is not None and move is not None:
            raise ConfigError("replay: give remove or move, not both")
        if self._measures_before_replay is None:
            self._measures_before_replay = SumoHighway.episode_measures(self)
        path, lanes, present, request_until = self._state
        api = self._api
        try:
            api.simulation.loadState(path)
            api.simulation.subscribe(self._sim_vars)  # a load drops the subscription too
            for i in np.flatnonzero(present).tolist():
                self._configure_agent(self._agent_ids[i])
            self._lanes[:], self._present[:], self._request_until[:] = lanes, present, request_until
            for agent in ([] if remove is None else np.atleast_1d(remove).tolist()):
                api.vehicle.remove(self._agent_ids[agent])
                self._present[agent] = False
            if move is not None:
                self._move_into_gap(*move)
            self._flow_sum = np.zeros(self._roads)
            self._samples = 0
            self._sample_step = self._sample_flow
            try:
                SumoHighway.step(self, self._lanes.copy())
            finally:
                self._sample_step = None
        except self._errors as exc:
            raise self._failure(exc, "replay") from exc
        return self._flow_sum / max(self._samples, 1)

    def _move_into_gap(self, agent: int, lane: int) -> None:
        vehicle = self._api.vehicle
        vid = self._agent_ids[agent]
        edge = vehicle.getRoadID(vid)
        if edge not in RING_EDGES:
            # Its front is on a junction lane (node a joins ba to ab, node b ab to ba): put it on
            # the edge it is entering, which is on its route.
            edge = _EDGE_AFTER.get(edge[:2])
            if edge is None:
                raise SimulatorError(f"replay: agent {agent} is on {vehicle.getRoadID(vid)!r}, not on the ring")
        taken = sorted(vehicle.getLanePosition(v) for v in self._api.lane.getLastStepVehicleIDs(f"{edge}_{lane}"))
        length = self._ring.edge_lengths[RING_EDGES.index(edge)]
        bounds = [EDGE_MARGIN, *taken, length]
        gaps = np.diff(bounds)
        widest = int(np.argmax(gaps))
        vehicle.moveTo(vid, f"{edge}_{lane}", float(bounds[widest] + gaps[widest] / 2))
        self._lanes[agent] = lane

    def episode_measures(self) -> dict[str, float]:
        """As :meth:`SumoHighway.episode_measures`; after a :meth:`replay`, those of the factual episode."""
        if self._measures_before_replay is not None:
            return dict(self._measures_before_replay)
        return super().episode_measures()

    def close(self) -> None:
        """Close the simulation (idempotent) and remove the saved state."""
        self._sample_step = None
        super().close()
        if self._state_dir is not None:
            shutil.rmtree(self._state_dir, ignore_errors=True)
            self._state_dir = None
            self._state = None
