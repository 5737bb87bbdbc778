"""Tabular learners, one per agent, batched over independent trials.

The package splits by what changes together:

* :mod:`.config`: algorithm names, engines, rules and :class:`LearningConfig` (what a scenario names);
* :mod:`.rule`: the epsilon-greedy action rule and the one-step TD updates the kernels mirror;
* :mod:`.traces`: the episode-level rules (Q(lambda), Sarsa(lambda), Monte Carlo) and :func:`apply_rule`;
* :mod:`.trials`: per-trial random streams and greedy evaluation points;
* :mod:`.traffic`: training on the road models (and the episode player SUMO shares);
* :mod:`.grid`: training on the grid world.

Every public name is importable from here (``from quicr_traffic.learners import train``);
they load on first use, so importing :mod:`.config` alone stays light.
"""

from __future__ import annotations

import importlib
from typing import Any

#: Public name -> the submodule that defines it.
_EXPORTS: dict[str, str] = {
    **dict.fromkeys(("ALGORITHM_SCHEMES", "ALGORITHMS", "DRAW_CHUNK", "ENGINES", "Engine", "GRID_ALGORITHMS",
                     "LearningConfig", "RULES", "TRACE_RULES", "scheme_for"), "config"),
    **dict.fromkeys(("select_actions", "td_update", "sarsa_update"), "rule"),
    **dict.fromkeys(("apply_rule", "first_visits", "lambda_update", "monte_carlo_update"), "traces"),
    **dict.fromkeys(("EVAL_STREAM", "Evaluation", "evaluation_generators", "evaluation_points", "trial_generators",
                     "trial_keys", "trial_seeds"), "trials"),
    **dict.fromkeys(("Episode", "TrainingResult", "load_kernels", "play_episode", "train"), "traffic"),
    **dict.fromkeys(("GridTrainingResult", "play_grid_episode", "train_grid"), "grid"),
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'quicr_traffic.learners' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"quicr_traffic.learners.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
