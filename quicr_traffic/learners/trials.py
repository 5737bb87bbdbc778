"""Per-trial random streams and greedy evaluation points, shared by every trainer (road, grid, SUMO)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import NDArray

from quicr_traffic.errors import ConfigError
from quicr_traffic.streams import trial_key



@dataclass(frozen=True)
class Evaluation:
    """Greedy (epsilon = 0) episodes played without learning at fixed points of training.

    They measure the learned policy itself, without the exploration that the
    training episodes' performance includes. Their draws come from a stream of
    their own per trial (:func:`evaluation_generators`), so asking for them does
    not change the training run in any bit.

    Attributes:
        after: training episodes completed at each evaluation point, shape ``(points,)``:
            ``0, N, 2N, …`` up to the run's length (0 is the untrained, uniformly random policy).
        global_reward: ``G`` of each greedy episode, shape ``(trials, points, K)``.
        optimum: its ``G*``, same shape.
        occupancy: final drivers per road, shape ``(trials, points, K, m)``.
    """

    after: NDArray[np.int64]
    global_reward: NDArray[np.float64]
    optimum: NDArray[np.float64]
    occupancy: NDArray[np.int64]

    @property
    def performance(self) -> NDArray[np.float64]:
        """``G / G*`` of each greedy episode, shape ``(trials, points, K)``."""
        return self.global_reward / self.optimum


#: Spawn-key component of the evaluation episodes' draws; no training stream uses it.
EVAL_STREAM: Final = 0x4556414C


def evaluation_points(episodes: int, eval_every: int | None) -> NDArray[np.int64]:
    """Training-episode counts after which a greedy evaluation runs: ``0, N, 2N, … <= episodes``."""
    if eval_every is None:
        return np.zeros(0, dtype=np.int64)
    if isinstance(eval_every, bool) or not isinstance(eval_every, (int, np.integer)) or eval_every < 1:
        raise ConfigError(f"eval_every must be an integer >= 1, got {eval_every!r}")
    return np.arange(0, episodes + 1, eval_every, dtype=np.int64)


def evaluation_size(episodes: int, eval_every: int, eval_episodes: int) -> tuple[int, int]:
    """``(evaluation points, greedy episodes per point)`` of one run (``eval_every = 0``: ``(0, 0)``)."""
    points = evaluation_points(episodes, eval_every or None).size
    return (points, eval_episodes) if points else (0, 0)


def evaluation_generators(seed: int, trial_indices: Sequence[int]) -> list[np.random.Generator]:
    """One generator per trial for the greedy evaluation episodes, apart from the training draws."""
    return [
        np.random.Generator(np.random.SFC64(np.random.SeedSequence(int(s.entropy), spawn_key=(*s.spawn_key, EVAL_STREAM))))
        for s in trial_seeds(seed, trial_indices)
    ]


def trial_seeds(seed: int, trial_indices: Sequence[int]) -> list[np.random.SeedSequence]:
    """Independent seed sequences for trials, derived from the run seed.

    Trial ``i``'s stream depends only on ``(seed, i)``, not on which other trials
    share its batch or which algorithm runs it, so the four algorithms see the
    same start roads and draws (common random numbers) and any split of the
    trials over workers gives identical results.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    for i in trial_indices:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or i < 0:
            raise ConfigError(f"trials must be integer indices >= 0, got {i!r}")
    return [np.random.SeedSequence(entropy=int(seed), spawn_key=(int(i),)) for i in trial_indices]


def trial_keys(seed: int, trial_indices: Sequence[int]) -> list[np.uint64]:
    """The stream key of each trial on the abstract model (:mod:`quicr_traffic.streams`)."""
    return [trial_key(s) for s in trial_seeds(seed, trial_indices)]


def trial_generators(seed: int, trial_indices: Sequence[int]) -> list[np.random.Generator]:
    """One generator per trial on SFC64, seeded by :func:`trial_seeds` (the grid world).

    SFC64 rather than numpy's default PCG64 because it draws doubles about 5x
    faster on this machine's CPUs, and the learners draw one per agent-step.
    """
    return [np.random.Generator(np.random.SFC64(s)) for s in trial_seeds(seed, trial_indices)]
