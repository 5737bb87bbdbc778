"""Snapshots of chosen SUMO episodes: where every agent was at each decision, as a tidy table.

The SUMO training loop feeds a :class:`SnapshotRecorder` in the episodes it was
asked for; :func:`quicr_traffic.plots.snapshot_figure` draws the table as a
lane-by-position picture, one panel per decision step.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Final

import numpy as np
import pandas as pd

#: Columns of a snapshot table, one row per (episode, step, driver).
SNAPSHOT_COLUMNS: Final = ("episode", "step", "driver", "lane", "position", "target", "refused")


class SnapshotRecorder:
    """Collects the state of the agents at every decision of chosen episodes.

    Args:
        episodes: Episode indices to record (others are ignored by :meth:`wants`).
    """

    def __init__(self, episodes: Iterable[int]) -> None:
        self.episodes = frozenset(int(e) for e in episodes)
        self._parts: list[pd.DataFrame] = []

    def wants(self, episode: int) -> bool:
        """Whether ``episode`` is one to record."""
        return episode in self.episodes

    def add(
        self, episode: int, step: int, lanes: np.ndarray, positions: np.ndarray,
        target: np.ndarray, after: np.ndarray,
    ) -> None:
        """Record one decision.

        Args:
            episode: Episode index.
            step: Decision index ``t`` (``T`` for the state after the last decision).
            lanes: Each agent's lane at the decision, shape ``(drivers,)``.
            positions: Each agent's position along the route, metres, shape ``(drivers,)``; NaN if gone.
            target: The lane each agent asked for, shape ``(drivers,)``.
            after: Each agent's lane after the decision interval, shape ``(drivers,)``.
        """
        lanes = np.asarray(lanes)
        target = np.asarray(target)
        self._parts.append(pd.DataFrame({
            "episode": episode,
            "step": step,
            "driver": np.arange(lanes.size),
            "lane": lanes,
            "position": np.asarray(positions, dtype=np.float64),
            "target": target,
            # Asked for another lane and was not on it one interval later.
            "refused": (target != lanes) & (np.asarray(after) != target),
        }))

    def frame(self) -> pd.DataFrame:
        """Every recorded row, columns :data:`SNAPSHOT_COLUMNS`."""
        if not self._parts:
            return pd.DataFrame({c: pd.Series(dtype="int64") for c in SNAPSHOT_COLUMNS})
        return pd.concat(self._parts, ignore_index=True)
