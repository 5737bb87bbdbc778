"""quicr-traffic: QUICR-learning and its rivals on traffic congestion, abstract and on SUMO.

The package is laid out by job:

* :mod:`quicr_traffic.rewards`: the one reward layer (occupancy -> rewards);
* :mod:`quicr_traffic.road`: the abstract road model;
* :mod:`quicr_traffic.gridworld`: the seed's multiagent token grid world (Sec. 4);
* :mod:`quicr_traffic.optimum`: the exact system optimum;
* :mod:`quicr_traffic.learners`: tabular TD(0) learners (numba kernel + numpy reference);
* :mod:`quicr_traffic.sumo`: the SUMO multi-lane backend (needs libsumo; imported lazily).

Importing the package has no side effects and does not import SUMO or numba.
"""

from __future__ import annotations

__version__ = "0.1.0"
