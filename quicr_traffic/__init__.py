"""quicr-traffic: QUICR-learning and its rivals on traffic congestion, abstract and on SUMO.

The package is laid out by job:

* :mod:`quicr_traffic.rewards`: the one reward layer (occupancy -> rewards);
* :mod:`quicr_traffic.road`: the abstract road model;
* :mod:`quicr_traffic.gridworld`: the seed's multiagent token grid world (Sec. 4);
* :mod:`quicr_traffic.optimum`: the exact system optimum;
* :mod:`quicr_traffic.learners`: tabular TD(0) learners (numba kernel + numpy reference);
* :mod:`quicr_traffic.envs`: PettingZoo environments (the ``[envs]`` extra);
* :mod:`quicr_traffic.sumo`: the SUMO multi-lane backend (needs libsumo; imported lazily).

The public names below are importable from the package itself
(``from quicr_traffic import train``). They load on first use, so importing the
package has no side effects and imports neither SUMO, numba nor PettingZoo.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: Public name -> the module that defines it.
_EXPORTS: dict[str, str] = {
    "Scenario": "quicr_traffic.scenario",
    "load_scenario": "quicr_traffic.scenario",
    "RoadProblem": "quicr_traffic.road",
    "RoadSet": "quicr_traffic.road",
    "LearningConfig": "quicr_traffic.learners",
    "train": "quicr_traffic.learners",
    "agent_rewards": "quicr_traffic.rewards",
    "system_utility": "quicr_traffic.rewards",
    "reward_tables": "quicr_traffic.rewards",
    "optimal_allocation": "quicr_traffic.optimum",
    "run_study": "quicr_traffic.study",
    "SumoHighway": "quicr_traffic.sumo",
    "SumoConfig": "quicr_traffic.sumo",
    "parallel_env": "quicr_traffic.envs",
    "aec_env": "quicr_traffic.envs",
    "QuicrError": "quicr_traffic.errors",
    "ConfigError": "quicr_traffic.errors",
}

__all__ = ["__version__", *_EXPORTS]

if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from quicr_traffic.envs import aec_env, parallel_env
    from quicr_traffic.errors import ConfigError, QuicrError
    from quicr_traffic.learners import LearningConfig, train
    from quicr_traffic.optimum import optimal_allocation
    from quicr_traffic.rewards import agent_rewards, reward_tables, system_utility
    from quicr_traffic.road import RoadProblem, RoadSet
    from quicr_traffic.scenario import Scenario, load_scenario
    from quicr_traffic.study import run_study
    from quicr_traffic.sumo import SumoConfig, SumoHighway


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'quicr_traffic' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
