"""The seed's multiagent token grid world (Sec. 4), as a model beside the road model.

``n`` agents move on an ``N x N`` grid for ``T`` steps. Squares are numbered
``y * N + x``. Each step every agent picks one of four moves:

* ``RIGHT`` (0): ``x + 1``. The seed calls it "action 0" (Sec. 4.1), and the
  ``dl`` counterfactual puts the agent where this move would have taken it;
* ``UP`` (1): ``y + 1``;  ``LEFT`` (2): ``x - 1``;  ``DOWN`` (3): ``y - 1``.

A move off the grid leaves the agent where it is (it still observes that
square's token, which has usually been observed already).

**Tokens.** Every square holds one token of value ``V_x`` in ``[0, 1]`` (a value
of 0 is the same as no token). After each step every agent observes the token
of the square it is on; only the first observation in an episode pays, and it
pays ``V_x`` once however many agents observe it at that step (``token_pay =
"once"``, the default: this project's reading of the seed's "rewards are only
received on the first observation of the token"). The system reward ``r_t`` is
the value of the tokens first observed at step ``t`` (seed eq. 11); an
episode's value is ``G = sum_t r_t``. The start square is not an observation:
its token can be observed by moving back onto it. ``token_pay = "per_agent"``
reads eq. 11, ``r_t = sum_i sum_j V_j I(s_{t,i} = L_j)``, literally: a token
first observed at step ``t`` pays ``V_x`` to each agent on it at that step.

**Start.** All agents start on the centre square ``(N // 2, N // 2)``. The
seed scales "the furthest grid square from the agents' starting point" with
``T`` (20 steps on 20 x 20, 63 on 63 x 63): one common starting point, and
from the centre the furthest square is ``N`` (even ``N``) or ``N - 1`` moves
away, i.e. about ``T``. The Edge distribution's valuable edge tokens are then
"observed close to the end of an episode", as the seed says.

**State.** By default (``[grid] observe_time = true``, every shipped grid
scenario) the learner's state is (step, square): the seed says "the observable
state space for the agent is its grid coordinate"; the step index is this
package's addition, and the report's state ablation measures what each learner
makes of the square alone (``observe_time = false``). This module defines the squares;
the learners (:mod:`quicr_traffic.learners.grid`) add the step.

**Token distributions.**

* ``edge`` (seed Fig. 2): with ``r`` the Chebyshev distance from the grid's
  centre over ``(N - 1) / 2`` (0 in the centre, 1 on the border),
  ``V = min(1, exp(-(r / 0.25)^2) + 0.5 r^4)``: the most valuable tokens in
  the centre, falling towards the edge and rising again there.
* ``random`` (seed Fig. 5): ``max(1, round(n / 3))`` Gaussian attractors with
  centres uniform over the grid and a width of ``sigma`` squares,
  ``V = min(1, sum_k exp(-d_k^2 / (2 sigma^2)))``. With ``sigma`` fixed in
  squares, the total token value grows with the number of attractors, i.e.
  with ``n``, as the seed's scaling requires.

**Normaliser.** :func:`upper_bound` relaxes the episode to its slots: agent
``i`` observes one square per step, and a square at Manhattan distance ``d``
from the start can only be observed at step ``tau >= max(1, d)`` (1-based). The
best assignment of distinct tokens to the ``n T`` slots under this rule is a
max-weight independent set of a transversal matroid, which the greedy rule by
value solves exactly. Every real episode observes distinct tokens in distinct
slots that obey the rule, so the bound is never below the true optimum
(checked against brute force on tiny grids). When ``n T`` exceeds the number
of squares and every square is reachable, as in all the seed's settings, the
bound is the total token value. With ``token_pay = "per_agent"`` each agent is
paid a token at most once (its own later visits find it observed), so the
bound is ``n`` times the one-agent bound, ``n * upper_bound(values, distance,
1, T)``; it is reached when every agent walks the best one-agent path together.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Final

import numpy as np
from numpy.typing import NDArray

from quicr_traffic.errors import ConfigError

RIGHT: Final = 0
UP: Final = 1
LEFT: Final = 2
DOWN: Final = 3
#: The moves as ``(dx, dy)``, indexed by action.
MOVES: Final[tuple[tuple[int, int], ...]] = ((1, 0), (0, 1), (-1, 0), (0, -1))
ACTIONS: Final = 4

DISTRIBUTIONS: Final[tuple[str, ...]] = ("edge", "random")
#: How a token's first observation pays (``[grid] token_pay``): ``once`` however many agents observe it at that
#: step (the default), or ``per_agent``, once per agent on it (seed eq. 11 read literally).
TOKEN_PAYS: Final[tuple[str, ...]] = ("once", "per_agent")
#: Width of the Edge distribution's central peak, in units of the centre-to-border distance.
EDGE_PEAK_WIDTH: Final = 0.25
#: Value of the Edge distribution's border ring.
EDGE_RIM_VALUE: Final = 0.5


def edge_tokens(side: int) -> NDArray[np.float64]:
    """The Edge token values (seed Fig. 2), shape ``(side * side,)``, square ``y * side + x``."""
    _check_int("side", side, 2)
    centre = (side - 1) / 2
    y, x = np.divmod(np.arange(side * side), side)
    r = np.maximum(np.abs(x - centre), np.abs(y - centre)) / centre
    return np.minimum(1.0, np.exp(-((r / EDGE_PEAK_WIDTH) ** 2)) + EDGE_RIM_VALUE * r**4)


def random_tokens(side: int, attractors: int, sigma: float, rng: np.random.Generator) -> NDArray[np.float64]:
    """The Random token values (seed Fig. 5): Gaussian attractors with uniform random centres.

    Args:
        side: grid side ``N``.
        attractors: number of attractors (the seed: ``n / 3``).
        sigma: attractor width, squares, > 0.
        rng: draws the centres (two uniforms per attractor, x then y).

    Returns:
        Values in ``[0, 1]``, shape ``(side * side,)``.
    """
    _check_int("side", side, 2)
    _check_int("attractors", attractors, 1)
    if not (isinstance(sigma, (int, float)) and math.isfinite(sigma) and sigma > 0):
        raise ConfigError(f"sigma must be a number > 0, got {sigma!r}")
    centres = rng.random((attractors, 2)) * (side - 1)
    y, x = np.divmod(np.arange(side * side), side)
    d2 = (x[:, None] - centres[None, :, 0]) ** 2 + (y[:, None] - centres[None, :, 1]) ** 2
    return np.minimum(1.0, np.exp(-d2 / (2.0 * sigma**2)).sum(axis=1))


def transition_table(side: int) -> NDArray[np.int64]:
    """``next_square[s, a]``: the square after move ``a``; off-grid moves stay. Shape ``(S, 4)``."""
    _check_int("side", side, 1)
    y, x = np.divmod(np.arange(side * side), side)
    table = np.empty((side * side, ACTIONS), dtype=np.int64)
    for a, (dx, dy) in enumerate(MOVES):
        nx, ny = x + dx, y + dy
        inside = (nx >= 0) & (nx < side) & (ny >= 0) & (ny < side)
        table[:, a] = np.where(inside, ny * side + nx, y * side + x)
    return table


def scaled_size(agents: int, reference_agents: int, side: int, horizon: int) -> tuple[int, int]:
    """Grid side and horizon for ``agents``, holding the seed's ratios at the reference.

    Agents per square (so agents per total token value) and furthest distance
    per step stay constant: ``side_n = round(side sqrt(n / n_ref))`` and
    ``T_n = round(horizon side_n / side)`` (40 agents on 20 x 20 for 20 steps
    gives 400 agents on 63 x 63 for 63 steps, the seed's pair).
    """
    for name, value in (("agents", agents), ("reference_agents", reference_agents), ("side", side),
                        ("horizon", horizon)):
        _check_int(name, value, 1)
    side_n = max(2, int(round(side * math.sqrt(agents / reference_agents))))
    return side_n, max(1, int(round(horizon * side_n / side)))


@dataclass(frozen=True)
class GridProblem:
    """One grid world: its size, agents, horizon and token values.

    Attributes:
        side: grid side ``N >= 2``.
        agents: number of agents ``n >= 1``.
        horizon: steps per episode ``T >= 1``.
        values: token value of each square, ``N * N`` numbers in ``[0, 1]``.
        token_pay: ``once`` or ``per_agent`` (:data:`TOKEN_PAYS`, module docstring).
    """

    side: int
    agents: int
    horizon: int
    values: tuple[float, ...]
    token_pay: str = "once"
    _next_square: NDArray[np.int64] = field(init=False, repr=False, compare=False)
    _values: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _check_int("side", self.side, 2)
        _check_int("agents", self.agents, 1)
        _check_int("horizon", self.horizon, 1)
        values = np.asarray(self.values, dtype=np.float64)
        if values.shape != (self.side * self.side,):
            raise ConfigError(f"values must hold side * side = {self.side * self.side} numbers, got shape {values.shape}")
        if not np.all(np.isfinite(values)) or values.min() < 0 or values.max() > 1:
            raise ConfigError("values must lie in [0, 1]")
        if self.token_pay not in TOKEN_PAYS:
            raise ConfigError(f"token_pay must be one of {', '.join(TOKEN_PAYS)}; got {self.token_pay!r}")
        values.setflags(write=False)
        table = transition_table(self.side)
        table.setflags(write=False)
        object.__setattr__(self, "values", tuple(float(v) for v in values))
        object.__setattr__(self, "_values", values)
        object.__setattr__(self, "_next_square", table)

    @classmethod
    def build(cls, distribution: str, side: int, agents: int, horizon: int, *, token_seed: int = 0,
              sigma: float = 1.5, token_pay: str = "once") -> GridProblem:
        """A problem with the ``edge`` or ``random`` token distribution.

        The ``random`` layout is drawn from ``token_seed`` alone, so every trial
        and every algorithm of a scenario sees the same instance.
        """
        if distribution == "edge":
            values = edge_tokens(side)
        elif distribution == "random":
            rng = np.random.Generator(np.random.SFC64(np.random.SeedSequence(token_seed)))
            values = random_tokens(side, max(1, round(agents / 3)), sigma, rng)
        else:
            raise ConfigError(f"distribution must be one of {', '.join(DISTRIBUTIONS)}; got {distribution!r}")
        return cls(side, agents, horizon, tuple(values), token_pay)

    @property
    def squares(self) -> int:
        """Number of squares ``S = N * N`` (the learner's states)."""
        return self.side * self.side

    @property
    def per_agent(self) -> bool:
        """A token pays once per agent on it (``token_pay = "per_agent"``, eq. 11 read literally)."""
        return self.token_pay == "per_agent"

    @property
    def start(self) -> int:
        """The common start square, the centre ``(N // 2, N // 2)``."""
        return (self.side // 2) * self.side + self.side // 2

    @property
    def token_values(self) -> NDArray[np.float64]:
        """Read-only token values, shape ``(S,)``."""
        return self._values

    @property
    def next_square(self) -> NDArray[np.int64]:
        """Read-only transition table, shape ``(S, 4)``."""
        return self._next_square

    def distance(self) -> NDArray[np.int64]:
        """Manhattan distance of every square from the start, shape ``(S,)``."""
        y, x = np.divmod(np.arange(self.squares), self.side)
        return np.abs(x - self.side // 2) + np.abs(y - self.side // 2)

    def upper_bound(self) -> float:
        """The normaliser: an upper bound on the episode value ``G`` (module docstring)."""
        if self.per_agent:
            return self.agents * upper_bound(self.token_values, self.distance(), 1, self.horizon)
        return upper_bound(self.token_values, self.distance(), self.agents, self.horizon)


def upper_bound(values: NDArray[np.float64], distance: NDArray[np.int64], agents: int, horizon: int) -> float:
    """Best value of distinct tokens in ``agents * horizon`` slots, a square at distance ``d`` needing step ``>= max(1, d)``.

    Greedy by value is exact on this transversal matroid. Hall's condition for
    the nested neighbourhoods is one inequality per step ``D``: at most
    ``agents * (horizon - D + 1)`` chosen tokens may need step ``D`` or later.

    Args:
        values: token values, shape ``(S,)``.
        distance: moves from the start to each square, shape ``(S,)``.
        agents, horizon: ``n`` and ``T``.
    """
    need = np.maximum(1, np.asarray(distance, dtype=np.int64))
    capacity = agents * (horizon - np.arange(1, horizon + 1) + 1)  # slots at step >= D, D = 1..T
    used = np.zeros(horizon, dtype=np.int64)  # chosen tokens needing step >= D
    total = 0.0
    for x in np.argsort(-np.asarray(values), kind="stable"):
        if values[x] <= 0 or need[x] > horizon:
            continue
        d = need[x]
        if np.all(used[:d] < capacity[:d]):
            used[:d] += 1
            total += float(values[x])
    return total


# --------------------------------------------------------------------------- one step's outcome


def step_outcome(square: NDArray[np.int64], squares: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """What the reward layer needs from one step: agents per square and the occupied squares.

    Args:
        square: each agent's square after the step, shape ``(n,)``.
        squares: ``S``.

    Returns:
        ``(count, occupied)``: agents per square, shape ``(S,)``; the distinct
        occupied squares in order of their lowest-numbered agent, shape ``(o,)``.
    """
    count = np.bincount(square, minlength=squares)
    _, first = np.unique(square, return_index=True)
    return count, square[np.sort(first)]


def episode_value(problem: GridProblem, actions: NDArray[np.int64]) -> float:
    """``G`` of one episode in which agent ``i`` takes ``actions[i, t]`` (no learning)."""
    from quicr_traffic.rewards import token_step_value

    actions = np.asarray(actions, dtype=np.int64)
    if actions.shape != (problem.agents, problem.horizon):
        raise ConfigError(f"actions must have shape {(problem.agents, problem.horizon)}, got {actions.shape}")
    remaining = problem.token_values.copy()
    square = np.full(problem.agents, problem.start, dtype=np.int64)
    total = 0.0
    for t in range(problem.horizon):
        square = problem.next_square[square, actions[:, t]]
        count, occupied = step_outcome(square, problem.squares)
        total += token_step_value(occupied, remaining, count, problem.per_agent)
        remaining[occupied] = 0.0
    return total


def brute_force_optimum(problem: GridProblem) -> float:
    """The true best ``G`` over every joint action sequence (``4^(n T)`` of them: tiny grids only)."""
    cells = problem.agents * problem.horizon
    if cells > 8:
        raise ConfigError(f"brute force enumerates 4^(n T) episodes; n T = {cells} is too many (at most 8)")
    best = 0.0
    for flat in itertools.product(range(ACTIONS), repeat=cells):
        best = max(best, episode_value(problem, np.array(flat).reshape(problem.agents, problem.horizon)))
    return best


def _check_int(name: str, value: object, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")
