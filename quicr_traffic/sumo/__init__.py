"""The SUMO backend: the traffic problem on a multi-lane SUMO highway.

Road ``j`` of the abstract model is lane ``j`` of one straight edge (lane 0 is
the rightmost); each driver is one SUMO vehicle. The learner picks target lanes,
:class:`SumoHighway` requests them from SUMO, and reports the lanes SUMO actually
put the vehicles on (a change can be refused or delayed by traffic).

Importing this package does not import SUMO; libsumo, traci and sumolib are
imported when a :class:`SumoHighway` is built, and a missing one raises
:class:`~quicr_traffic.errors.DependencyError` with the install command.

Networks live in the repository's ``networks/`` folder (``highway9``, ``highway3``, and
the congestible rings ``ring9_n{N}``, driven by :class:`~quicr_traffic.sumo.ring.SumoRing`).
"""

from __future__ import annotations

from quicr_traffic.sumo.config import SumoConfig
from quicr_traffic.sumo.highway import AGENT_LANE_CHANGE_MODE, StepResult, SumoHighway
from quicr_traffic.sumo.network import EdgeInfo, read_edge

__all__ = [
    "AGENT_LANE_CHANGE_MODE",
    "EdgeInfo",
    "StepResult",
    "SumoConfig",
    "SumoHighway",
    "read_edge",
]
