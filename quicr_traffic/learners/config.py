"""The learners' names and hyper-parameters: what a scenario may ask for, and nothing that runs.

Algorithms (each names the reward scheme it learns from), engines, learning rules
and :class:`LearningConfig`. The scenario layer reads these; the rules and the
trainers live beside them (:mod:`.rule`, :mod:`.traces`, :mod:`.traffic`, :mod:`.grid`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final, Literal

from quicr_traffic.errors import ConfigError

#: Algorithm names of the study and the reward scheme each learns from.
ALGORITHM_SCHEMES: Final[dict[str, str]] = {
    "q": "global",
    "local": "local",
    "quicr": "quicr",
    "dl": "dl",
    "per_driver": "per_driver",
    "quicr_episode": "quicr_episode",
}
#: The road models' algorithms: all but the grid world's ``quicr_episode`` (:data:`GRID_ALGORITHMS`).
ALGORITHMS: Final[tuple[str, ...]] = ("q", "local", "quicr", "dl", "per_driver")

Engine = Literal["numba", "numpy"]
ENGINES: Final[tuple[str, ...]] = ("numba", "numpy")

#: Episodes per block: one kernel call (and one progress report) per block of a trial.
#: On the grid world and in SUMO runs it is also part of the random stream's definition
#: (``(DRAW_CHUNK, n, T)`` draws of :func:`trial_generators` at a time); the abstract
#: model's counter-based stream does not depend on it.
DRAW_CHUNK: Final = 32

#: Learning rules and their codes in the compiled kernel. All are undiscounted and
#: tabular, and all apply an episode's updates in time order once it is played:
#:
#: * ``q``: TD(0) Q-learning, target ``r_t + max_a Q(s_{t+1}, a)`` (the seed's rule);
#: * ``sarsa``: Sarsa(0), target ``r_t + Q(s_{t+1}, a_{t+1})`` with the action actually taken;
#: * ``q_lambda``: Watkins's Q(lambda): the Q-learning error ``delta_t`` is passed back along
#:   traces decaying by ``lambda`` per step, and every trace is cut to 0 when the next action
#:   taken is not greedy (its Q-value is below the state's maximum; a tie counts as greedy);
#: * ``td_lambda``: Sarsa(lambda), i.e. TD(lambda) on action values, the Sarsa error along the
#:   same traces, never cut (both: all errors from the table the episode was played with,
#:   summed backwards per step, :func:`lambda_update`);
#: * ``monte_carlo``: constant-alpha Monte Carlo, target the return ``G_t = sum_{j>=t} r_j``.
#:
#: Watkins's variant (not Peng's) because it is the one whose lambda-return is a
#: return of the greedy policy, so it still learns ``Q*`` under exploration, and it is
#: the one the issue names; "not greedy" is judged on the values rather than on the draw,
#: so an exploration draw that happens to pick a greedy action does not cut the traces.
#: Accumulating and replacing traces coincide here: a driver's state ``(t, road)`` carries
#: the step, so no (state, action) recurs within an episode; for the same reason
#: first-visit and every-visit Monte Carlo coincide on this model (:func:`first_visits`).
RULES: Final[dict[str, int]] = {"q": 0, "sarsa": 1, "q_lambda": 2, "td_lambda": 3, "monte_carlo": 4}
#: Rules that read ``LearningConfig.lam``.
TRACE_RULES: Final[tuple[str, ...]] = ("q_lambda", "td_lambda")


@dataclass(frozen=True)
class LearningConfig:
    """Hyper-parameters of the learners (seed Sec. 4.1 defaults for traffic).

    Attributes:
        epsilon: exploration probability per action choice, in ``[0, 1]``.
        alpha: learning rate, in ``(0, 1]``.
        rule: the learning rule, one of :data:`RULES`.
        lam: trace decay ``lambda`` of ``q_lambda`` and ``td_lambda``, in ``[0, 1]``.
        first_visit: ``monte_carlo`` updates a (state, action) pair only at its first
            occurrence in an episode (else at every one).
    """

    epsilon: float = 0.05
    alpha: float = 0.5
    rule: str = "q"
    lam: float = 0.9
    first_visit: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.epsilon, bool) or not isinstance(self.epsilon, (int, float)) or not 0.0 <= self.epsilon <= 1.0:
            raise ConfigError(f"epsilon must be in [0, 1], got {self.epsilon!r}")
        if isinstance(self.alpha, bool) or not isinstance(self.alpha, (int, float)) or not 0.0 < self.alpha <= 1.0:
            raise ConfigError(f"alpha must be in (0, 1], got {self.alpha!r}")
        if self.rule not in RULES:
            raise ConfigError(f"rule must be one of {', '.join(RULES)}; got {self.rule!r}")
        if isinstance(self.lam, bool) or not isinstance(self.lam, (int, float)) or not 0.0 <= self.lam <= 1.0:
            raise ConfigError(f"lambda must be in [0, 1], got {self.lam!r}")
        if not isinstance(self.first_visit, bool):
            raise ConfigError(f"first_visit must be true or false, got {self.first_visit!r}")


def scheme_for(algorithm: str) -> str:
    """Reward scheme of a study algorithm (``q`` learns from ``global``)."""
    try:
        return ALGORITHM_SCHEMES[algorithm]
    except KeyError:
        raise ConfigError(f"algorithm must be one of {', '.join(ALGORITHM_SCHEMES)}; got {algorithm!r}") from None



#: Study algorithms the grid world has (the selfish share is a road-model notion). ``quicr_episode`` is QUICR with
#: the agent in the absorbing state for the whole episode (``rewards.token_rewards``); ``quicr`` removes it at the
#: current step only.
GRID_ALGORITHMS: Final[tuple[str, ...]] = ("q", "local", "quicr", "dl", "quicr_episode")


def is_discount(value: object) -> bool:
    """Whether ``value`` is a grid learner's discount gamma: a finite real number in (0, 1] (a bool is not)."""
    return (not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
            and 0.0 < value <= 1.0)
