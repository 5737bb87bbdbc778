"""How drivers move: the road models as objects with a ``start`` and a ``move``.

These are the hooks of :func:`quicr_traffic.learners.play_episode` as objects,
for code that steps a model from outside the learners: the PettingZoo env
(:mod:`quicr_traffic.envs`) and policy evaluation (:mod:`quicr_traffic.policy`).

* :class:`RoadDynamics`: the abstract model, every driver gets the road it asked for;
* :class:`SumoDynamics`: SUMO vehicles on the lanes of a scenario's network, where a
  lane change can be refused or delayed.
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import NDArray


def episode_streams(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """The drivers' stream and, apart from it, the simulator's (SUMO's per-episode seeds).

    Apart, so that a SUMO run whose lane changes all complete sees exactly the start
    roads of the abstract run of the same seed.
    """
    drivers, simulator = np.random.SeedSequence(seed).spawn(2)
    return np.random.Generator(np.random.SFC64(drivers)), np.random.Generator(np.random.SFC64(simulator))


class RoadDynamics:
    """How drivers move in the abstract model: every driver gets the road it asked for."""

    requested_shifts = 0
    completed_shifts = 0

    def reseed(self, rng: np.random.Generator) -> None:
        """The abstract model draws nothing of its own."""

    def start(self, roads: NDArray[np.int64]) -> NDArray[np.int64]:
        """Place the drivers on their start roads; returns the roads they are on."""
        return roads

    def move(self, step: int, requested: NDArray[np.int64]) -> NDArray[np.int64]:
        """Move every driver to ``requested``; returns the roads they are on."""
        return requested

    def watch(self, mode: str) -> bool:
        """Prepare for an env's render mode; True if the simulator shows it itself (never here)."""
        return False

    def snapshot(self):
        """The episode so far as a snapshot table; None: the abstract model has no positions."""
        return None

    @property
    def simulator(self) -> str | None:
        """The simulator that runs the episodes: none."""
        return None

    def close(self) -> None:
        """Nothing to release."""


class SumoDynamics:
    """Drivers as SUMO vehicles: lanes are roads, and SUMO may refuse or delay a change.

    The simulation starts at the first ``reset`` and is reused through SUMO's
    ``load`` at every later one (one libsumo simulation per process).
    """

    def __init__(self, scenario, drivers: int, roads: int, *, backend: str = "auto"):
        self._scenario = scenario
        self._backend = backend
        self._drivers, self._roads = drivers, roads
        self._highway = None
        self._seeds: np.random.Generator | None = None
        self.requested_shifts = 0
        self.completed_shifts = 0
        self._recorder = None  # a SnapshotRecorder of the current episode, when an env draws rgb_array frames
        self._step = 0

    def reseed(self, rng: np.random.Generator) -> None:
        """Derive SUMO's per-episode ``--seed`` from ``rng`` (the caller's generator)."""
        self._seeds = rng

    def start(self, roads: NDArray[np.int64]) -> NDArray[np.int64]:
        """Insert the vehicles on their start lanes (starting SUMO once); returns their lanes."""
        from quicr_traffic.sumo.highway import libsumo_in_use
        from quicr_traffic.sumo.training import open_backend

        seed = int(self._seeds.integers(2**31)) if self._seeds is not None else 0
        if self._highway is None:
            use_traci = self._backend == "traci"
            if self._backend == "auto" and libsumo_in_use():
                # libsumo holds one simulation per process: a second env runs its own sumo.
                warnings.warn("another libsumo simulation is open in this process, so this SUMO env runs "
                              "over TraCI (a sumo child process; slower per step); pass backend='traci' to "
                              "choose it, or close the other env", RuntimeWarning, stacklevel=3)
                use_traci = True
            # The scenario's network for this driver count: a highway, or a ring.
            self._highway = open_backend(self._scenario, roads=self._roads, drivers=self._drivers, seed=seed,
                                         use_traci=use_traci)
        self.requested_shifts = self.completed_shifts = 0
        lanes = self._highway.reset(roads, episode_seed=seed)
        if self._recorder is not None:
            from quicr_traffic.sumo.snapshots import SnapshotRecorder

            self._recorder, self._step = SnapshotRecorder([0]), 0
        return lanes

    def move(self, step: int, requested: NDArray[np.int64]) -> NDArray[np.int64]:
        """Request the lanes and simulate one decision interval; returns the lanes SUMO reports."""
        if self._recorder is not None:
            lanes, where = self._highway.lanes, self._highway.positions()
        result = self._highway.step(requested)
        self.requested_shifts, self.completed_shifts = result.requested, result.completed
        if self._recorder is not None:
            # What --snapshots records at a decision: lanes and positions before it, the lane asked for.
            self._recorder.add(0, step, lanes, where, requested, result.lanes)
            self._step = step + 1
        return result.lanes

    def watch(self, mode: str) -> bool:
        """Prepare for an env's render mode (before the first ``start``).

        ``"human"`` runs sumo-gui over TraCI (SUMO shows the episode itself: True);
        ``"rgb_array"`` records every decision as ``--snapshots`` does (:meth:`snapshot`).
        """
        if mode == "human":
            from quicr_traffic.scenario import with_overrides

            self._scenario = with_overrides(self._scenario, gui=True)
            return True
        if mode == "rgb_array":
            from quicr_traffic.sumo.snapshots import SnapshotRecorder

            self._recorder = SnapshotRecorder([0])
        return False

    def snapshot(self):
        """The episode so far as ``--snapshots`` records it (:data:`~quicr_traffic.sumo.snapshots.SNAPSHOT_COLUMNS`,
        episode 0): a row per driver at every decision taken, and the current state at the next
        step; None unless :meth:`watch` was asked for ``rgb_array``, or before the first ``start``."""
        if self._recorder is None or self._highway is None:
            return None
        import pandas as pd

        now = self._highway.lanes
        current = type(self._recorder)([0])
        current.add(0, self._step, now, self._highway.positions(), now, now)
        return pd.concat([self._recorder.frame(), current.frame()], ignore_index=True)

    @property
    def simulator(self) -> str | None:
        """``"libsumo"``, ``"traci"`` or ``"sumo-gui"`` once SUMO runs, else None."""
        return None if self._highway is None else self._highway.backend

    def close(self) -> None:
        """Close the simulation (idempotent)."""
        if self._highway is not None:
            self._highway.close()
            self._highway = None
