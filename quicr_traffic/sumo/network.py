"""Reading the facts the backend needs about a SUMO network, before SUMO starts.

Reading the file in Python first matters: libsumo 1.28 crashes the whole
process (segmentation fault) on a malformed ``.net.xml``, so a broken file must
be caught here and reported as a :class:`~quicr_traffic.errors.ConfigError`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from quicr_traffic.errors import ConfigError
from quicr_traffic.sumo._deps import import_sumolib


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
    sumolib = import_sumolib()
    try:
        net = sumolib.net.readNet(str(network))
    except Exception as exc:  # sumolib raises KeyError, SAXParseException, ... on bad files
        raise ConfigError(
            f"network: {str(network)!r} is not a readable SUMO network ({type(exc).__name__}: {exc})"
        ) from exc
    if not net.hasEdge(edge):
        known = sorted(e.getID() for e in net.getEdges())
        raise ConfigError(f"edge: {edge!r} is not an edge of network {str(network)!r} (edges: {known})")
    e = net.getEdge(edge)
    return EdgeInfo(
        edge=edge,
        lanes=e.getLaneNumber(),
        length=float(e.getLength()),
        speeds=tuple(float(lane.getSpeed()) for lane in e.getLanes()),
    )
