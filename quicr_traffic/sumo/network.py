"""Reading and checking the part of a SUMO network the backend drives on, before SUMO starts.

Reading the file in Python first matters: libsumo 1.28 crashes the whole
process (segmentation fault) on a malformed ``.net.xml``, and a network that
loads but does not fit (a bus lane among the roads, a junction that shifts
lanes) fails only in the middle of a run. Everything found here is a
:class:`~quicr_traffic.errors.ConfigError` naming the key.

The roads are the lanes along a **route**, a sequence of edges with the same
lane count: road ``j`` is lane ``j`` of every edge (0 = rightmost), so each
junction between two consecutive edges must connect lane ``j`` to lane ``j``.
A route whose last edge connects back to its first in the same way is
**closed** (a ring) and is driven in a loop.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quicr_traffic.errors import ConfigError
from quicr_traffic.sumo._deps import import_sumolib

#: The SUMO vehicle class of agent and background vehicles (SUMO's default car).
VEHICLE_CLASS = "passenger"


@dataclass(frozen=True)
class EdgeInfo:
    """One edge of a SUMO network.

    Attributes:
        edge: Edge id.
        lanes: Number of lanes.
        length: Edge length, metres.
        speeds: Speed limit of each lane by lane index (0 = rightmost), m/s.
    """

    edge: str
    lanes: int
    length: float
    speeds: tuple[float, ...]


@dataclass(frozen=True)
class RouteInfo:
    """The edges the vehicles drive along, as checked by :func:`read_route`.

    Attributes:
        edges: The route's edges, in driving order (each edge once).
        closed: Whether the last edge leads back into the first, keeping lanes
            (a ring); a closed route is driven in a loop.
        junction_lanes: ``(internal lane id, lane index)`` of the junction lanes
            that join consecutive edges (including last to first when closed);
            a vehicle crossing a junction is on one of these.
        passenger_lanes: Lane indices that allow passenger cars on every edge.
    """

    edges: tuple[EdgeInfo, ...]
    closed: bool
    junction_lanes: tuple[tuple[str, int], ...]
    passenger_lanes: tuple[int, ...]

    @property
    def edge_ids(self) -> tuple[str, ...]:
        """Edge ids in driving order."""
        return tuple(e.edge for e in self.edges)

    @property
    def lanes(self) -> int:
        """Lane count, the same on every edge."""
        return self.edges[0].lanes

    @property
    def length(self) -> float:
        """Metres along the route: the sum of the edge lengths (junctions are not counted)."""
        return float(sum(e.length for e in self.edges))

    @property
    def offsets(self) -> tuple[float, ...]:
        """Metres from the route start to the start of each edge, shape ``(edges,)``."""
        out, total = [], 0.0
        for e in self.edges:
            out.append(total)
            total += e.length
        return tuple(out)

    def max_speed(self, lanes: int | None = None) -> float:
        """Fastest speed limit among lanes ``0 .. lanes-1`` (default: all) of every edge, m/s."""
        k = self.lanes if lanes is None else lanes
        return max(max(e.speeds[:k]) for e in self.edges)


def read_edge(network: Path, edge: str) -> EdgeInfo:
    """Read lane count, length and lane speeds of ``edge`` in ``network``.

    Args:
        network: Path of a ``.net.xml`` file.
        edge: Edge id.

    Returns:
        The edge's :class:`EdgeInfo`.

    Raises:
        ConfigError: the file cannot be read as a SUMO network (key ``network``),
            or it has no edge ``edge`` (key ``edge``).
    """
    net = _read_net(network)
    if not net.hasEdge(edge):
        known = sorted(e.getID() for e in net.getEdges() if e.getFunction() != "internal")
        raise ConfigError(f"edge: {edge!r} is not an edge of network {str(network)!r} (edges: {known})")
    return _edge_info(net.getEdge(edge))


def read_route(network: Path, route: tuple[str, ...] | list[str], *, roads: int) -> RouteInfo:
    """Read and check the route whose lanes ``0 .. roads-1`` are the roads.

    Checks, each a one-line error: the file is a SUMO network whose edges name
    existing junctions and whose lane ids are unique; every route edge exists,
    appears once, and has the same number of lanes, at least ``roads``; lanes
    ``0 .. roads-1`` allow passenger cars; each pair of consecutive edges is
    joined by connections that keep every lane index.

    Args:
        network: Path of a ``.net.xml`` file.
        route: Edge ids in driving order, at least one.
        roads: Number of roads ``m`` (lanes used by the learners), >= 1.

    Returns:
        The route's :class:`RouteInfo`.

    Raises:
        ConfigError: any check fails; the message starts with ``network`` or ``route``.
    """
    route = tuple(route)
    if not route or not all(isinstance(e, str) and e for e in route):
        raise ConfigError(f"route: expected a non-empty list of edge ids, got {list(route)!r}")
    twice = sorted({e for e in route if route.count(e) > 1})
    if twice:
        raise ConfigError(
            f"route: edge {twice[0]!r} appears more than once in {list(route)!r}; "
            "give each edge once (a closed route is driven in a loop by itself)"
        )
    _check_structure(network)
    net = _read_net(network)
    edges = []
    for edge_id in route:
        if not net.hasEdge(edge_id) or net.getEdge(edge_id).getFunction() == "internal":
            known = sorted(e.getID() for e in net.getEdges() if e.getFunction() != "internal")
            raise ConfigError(f"route: {edge_id!r} is not an edge of network {str(network)!r} (edges: {known})")
        edges.append(net.getEdge(edge_id))
    infos = tuple(_edge_info(e) for e in edges)
    lanes = infos[0].lanes
    for info in infos:
        if info.lanes != lanes:
            raise ConfigError(
                f"route: edge {info.edge!r} has {info.lanes} lanes but {infos[0].edge!r} has {lanes}; "
                "every edge of a route needs the same lane count"
            )
    if lanes < roads:
        raise ConfigError(
            f"network/route: edge {infos[0].edge!r} of {str(network)!r} has {lanes} lanes, "
            f"fewer than the {roads} roads"
        )
    for e in edges:
        for j in range(roads):
            if not e.getLane(j).allows(VEHICLE_CLASS):
                raise ConfigError(
                    f"network: lane {e.getLane(j).getID()!r} (road {j}) does not allow passenger cars; "
                    f"roads are lanes 0..{roads - 1} of every route edge"
                )
    passenger = tuple(j for j in range(lanes) if all(e.getLane(j).allows(VEHICLE_CLASS) for e in edges))
    junction_lanes: list[tuple[str, int]] = []
    for a, b in zip(edges, edges[1:]):
        junction_lanes += _lane_keeping_links(net, a, b, lanes, strict=True)
    closing = _lane_keeping_links(net, edges[-1], edges[0], lanes, strict=False)
    closed = closing is not None
    if closed:
        junction_lanes += closing
    return RouteInfo(edges=infos, closed=closed, junction_lanes=tuple(junction_lanes), passenger_lanes=passenger)


# --------------------------------------------------------------------------- helpers


def _read_net(network: Path) -> Any:
    sumolib = import_sumolib()
    try:
        return sumolib.net.readNet(str(network), withInternal=True)
    except Exception as exc:  # sumolib raises KeyError, SAXParseException, ... on bad files
        raise ConfigError(
            f"network: {str(network)!r} is not a readable SUMO network ({type(exc).__name__}: {exc})"
        ) from exc


def _edge_info(edge: Any) -> EdgeInfo:
    return EdgeInfo(
        edge=edge.getID(),
        lanes=edge.getLaneNumber(),
        length=float(edge.getLength()),
        speeds=tuple(float(lane.getSpeed()) for lane in edge.getLanes()),
    )


def _check_structure(network: Path) -> None:
    """Refuse what sumolib reads without complaint but SUMO cannot use.

    Raises:
        ConfigError: malformed XML, an edge naming a junction the file does not
            define, or a lane id given twice.
    """
    junctions: set[str] = set()
    ends: list[tuple[str, str]] = []
    lane_ids: set[str] = set()
    try:
        for _, element in ET.iterparse(network):
            if element.tag == "junction":
                junctions.add(element.get("id", ""))
            elif element.tag == "edge" and element.get("function") != "internal":
                ends += [(element.get("id", ""), element.get(end, "")) for end in ("from", "to")]
            elif element.tag == "lane":
                lane = element.get("id", "")
                if lane in lane_ids:
                    raise ConfigError(f"network: lane id {lane!r} appears twice in {str(network)!r}")
                lane_ids.add(lane)
    except ET.ParseError as exc:
        raise ConfigError(f"network: {str(network)!r} is not a readable SUMO network (XML: {exc})") from None
    for edge, junction in ends:
        if junction not in junctions:
            raise ConfigError(
                f"network: edge {edge!r} of {str(network)!r} ends at junction {junction!r}, "
                "which the network does not define"
            )


def _lane_keeping_links(net: Any, a: Any, b: Any, lanes: int, *, strict: bool) -> list[tuple[str, int]] | None:
    """Junction lanes joining lane ``j`` of edge ``a`` to lane ``j`` of edge ``b``, for every ``j``.

    Args:
        strict: raise when a lane does not continue; otherwise return None.

    Returns:
        ``(internal lane id, j)`` pairs (none when the network has no internal
        lanes), or None when not every lane continues and ``strict`` is off.
    """
    links = [(c.getFromLane().getIndex(), c.getToLane().getIndex(), c) for c in a.getOutgoing().get(b, [])]
    out: list[tuple[str, int]] = []
    for j in range(lanes):
        kept = [c for i, k, c in links if i == j and k == j]
        if not kept:
            if not strict:
                return None
            targets = sorted(k for i, k, _ in links if i == j)
            joined = f"it leads to lanes {targets}" if targets else "no connection"
            raise ConfigError(
                f"route: lane {j} of edge {a.getID()!r} does not continue on lane {j} of the next edge "
                f"{b.getID()!r} ({joined}); road indices must be kept across junctions"
            )
        via = kept[0].getViaLaneID()
        while via:
            out.append((via, j))
            # A long junction splits its lane into a chain of internal lanes.
            via = next((c.getViaLaneID() for c in net.getLane(via).getOutgoing() if c.getViaLaneID()), "")
    return out


#: A ring's two edges, in driving order (:mod:`quicr_traffic.sumo.ring`).
RING_EDGES = ("ab", "ba")


def is_ring(network: Path) -> bool:
    """Whether ``network`` has exactly the ring's edges ``ab`` and ``ba`` (a cheap text check)."""
    text = Path(network).read_text(encoding="utf-8")
    ids = set(re.findall(r'<edge id="([^":][^"]*)"', text))
    return ids == set(RING_EDGES)
