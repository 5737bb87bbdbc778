"""Runs and tasks: the identity of one run, and the unit of work a worker computes.

A **run** is one (scenario, model, algorithm, drivers, sweep point, seed); it is
the unit of a result file and of resuming. A **task** is what one worker executes:
one (algorithm, drivers, point) and a block of seeds (one seed where the model needs a
process of its own). Tasks carry the resolved scenario as TOML text, so they are
self-contained and cheap to ship to another process or a Dask worker.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from quicr_traffic.tables import AXIS_TAGS, Point, point_label


@dataclass(frozen=True)
class RunId:
    """Identity of one run inside a scenario."""

    algorithm: str
    drivers: int
    seed: int
    point: Point = ()
    """The run's sweep point, ``()`` in a study that sweeps nothing."""

    @property
    def stem(self) -> str:
        """File name stem of the run's result files; the swept axes' values come before the seed."""
        axes = "".join(f"-{AXIS_TAGS[axis]}{value!r}" for axis, value in self.point)
        return f"{self.algorithm}-n{self.drivers}{axes}-s{self.seed}"


@dataclass(frozen=True)
class Task:
    """A unit of work for one worker: one (algorithm, drivers) and some seeds."""

    scenario_toml: str
    algorithm: str
    drivers: int
    seeds: tuple[int, ...]
    snapshots: tuple[int, ...] = ()
    """SUMO only: episodes whose every decision is recorded for a snapshot picture."""
    exclusive: bool = False
    """It needs a process of its own while it runs (libsumo: one simulation per process)."""
    save_q: bool = False
    """Return each run's final Q-tables (abstract model), to be saved as a policy file."""
    point: Point = ()
    """The sweep point of every run of the task."""
    plugins: tuple[str, ...] = ()
    """Modules to import before reading the scenario: they register a model that is not
    built in (:func:`quicr_traffic.models.register`), in whichever process runs the task."""

    @property
    def runs(self) -> tuple[RunId, ...]:
        """The runs this task produces."""
        return tuple(RunId(self.algorithm, self.drivers, s, self.point) for s in self.seeds)

    @property
    def label(self) -> str:
        """Short human-readable description, for messages."""
        seeds = f"{self.seeds[0]}" if len(self.seeds) == 1 else f"{self.seeds[0]}..{self.seeds[-1]}"
        point = f" ({point_label(self.point)})" if self.point else ""
        return f"{self.algorithm} n={self.drivers}{point} seed {seeds}"


@dataclass(frozen=True)
class TaskResult:
    """What a task returns: per-run episode tables (also as the bytes of their files) and provenance.

    The files are encoded where the task ran (:func:`quicr_traffic.table_files.table_bytes`),
    so that this part of saving a run happens in parallel in the workers.
    """

    tables: dict[RunId, pd.DataFrame]
    files: dict[RunId, bytes]
    provenance: dict[str, str]
    seconds: float
    snapshots: dict[RunId, pd.DataFrame] = field(default_factory=dict)
    """SUMO only: each run's snapshot table (``quicr_traffic.sumo.snapshots``), if asked for."""
    q: dict[RunId, np.ndarray] = field(default_factory=dict)
    """Each run's final Q-tables ``(n, T, S, A)``, if the task was asked to save them."""
