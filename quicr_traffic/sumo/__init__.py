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

import importlib
from typing import Any

#: Public name -> the submodule that defines it; loaded on first use, so that reading a
#: scenario's ``[sumo]`` table (:mod:`.config`) imports no backend.
_EXPORTS: dict[str, str] = {
    "SumoConfig": "config",
    "AGENT_LANE_CHANGE_MODE": "highway",
    "StepResult": "highway",
    "SumoHighway": "highway",
    "lane_requests": "highway",
    "EdgeInfo": "network",
    "RouteInfo": "network",
    "read_edge": "network",
    "read_route": "network",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'quicr_traffic.sumo' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"quicr_traffic.sumo.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
