"""The SUMO backend: the traffic problem on a multi-lane SUMO highway.

Road ``j`` of the abstract model is lane ``j`` of one straight edge (lane 0 is
the rightmost); each driver is one SUMO vehicle. The learner picks target lanes,
:class:`SumoHighway` requests them from SUMO, and reports the lanes SUMO actually
put the vehicles on (a change can be refused or delayed by traffic).

Importing this package does not import SUMO; libsumo, traci and sumolib are
imported when a :class:`SumoHighway` is built, and a missing one raises
:class:`~quicr_traffic.errors.DependencyError` with the install command.

The roads can also be the lanes along a route of several edges, or around a
ring (:func:`read_route` checks a network before SUMO starts, and
:func:`~quicr_traffic.sumo.checks.check_setup` checks that a scenario's episodes
fit on it). The packaged networks live in the repository's ``networks/`` folder
(``highway9``, ``highway3``, and the congestible rings ``ring9_n{N}``, driven by
:class:`~quicr_traffic.sumo.ring.SumoRing`, which also measures lane flows).
"""

from __future__ import annotations

from quicr_traffic.sumo.config import SumoConfig
from quicr_traffic.sumo.highway import AGENT_LANE_CHANGE_MODE, StepResult, SumoHighway, lane_requests
from quicr_traffic.sumo.network import EdgeInfo, RouteInfo, read_edge, read_route

__all__ = [
    "AGENT_LANE_CHANGE_MODE",
    "EdgeInfo",
    "RouteInfo",
    "StepResult",
    "SumoConfig",
    "SumoHighway",
    "lane_requests",
    "read_edge",
    "read_route",
]
