"""The model protocol and its registry: every model is data plus a step, reached by name.

A model is what ``model = "..."`` in a scenario names: the abstract road model, the
seed's grid world, SUMO lanes. Each one is a module of this package holding one
object that satisfies :class:`Model`, and one line of :data:`BUILTIN` (or a call
of :func:`register`, for a model that lives elsewhere, e.g. in a test). The
runner, the results files, the plots, ``analyze`` and the environments reach a
model only through :func:`get`; nothing outside this package asks which model a
scenario has.

A model module imports its heavy parts (learners, simulators) inside its methods, so
that the scenario loader can read a model's table and run its load-time checks
without importing any trainer.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, Protocol, runtime_checkable

import numpy as np
import pandas as pd

from quicr_traffic.errors import ConfigError

#: The built-in models: name -> the module whose ``MODEL`` implements :class:`Model`.
BUILTIN: Final[dict[str, str]] = {
    "abstract": "quicr_traffic.models.abstract",
    "sumo": "quicr_traffic.models.sumo",
    "gridworld": "quicr_traffic.models.grid",
}

#: The shared scenario tables every model reads.
ALWAYS_READ: Final = ("drivers", "learning")
#: Marks an optional field that a resolved scenario lists only when it differs from its default, so that adding
#: an option leaves the digests of scenarios without it as they were (here, below the scenario loader and the
#: models' tables, which both use it).
WRITTEN_WHEN_SET: Final = {"set_only": True}


@dataclass(frozen=True)
class Trained:
    """What a model's :meth:`Model.train` returns for one task.

    Attributes:
        tables: each run's episode table (:func:`quicr_traffic.tables.episode_table`), keyed by
            :class:`quicr_traffic.tasks.RunId`.
        simulator: the simulator's version string, ``"not used"`` for a model without one.
        q: each run's final Q-tables, when the task asked for them.
        snapshots: each run's snapshot table, when the task asked for them (SUMO).
    """

    tables: dict[Any, pd.DataFrame]
    simulator: str = "not used"
    q: dict[Any, np.ndarray] = field(default_factory=dict)
    snapshots: dict[Any, pd.DataFrame] = field(default_factory=dict)


@runtime_checkable
class Model(Protocol):
    """What a model supplies. ``s`` is always a resolved :class:`quicr_traffic.scenario.Scenario`."""

    name: str
    """The value of ``model = "..."``."""
    section: str | None
    """The model's own scenario table (``"sumo"``, ``"grid"``), or None if it has none."""
    options: type | None
    """The frozen dataclass of that table: it validates itself on construction and raises
    :class:`~quicr_traffic.errors.ScenarioError` naming ``[section].key``."""
    reads: tuple[str, ...]
    """The shared tables it reads besides ``drivers`` and ``learning`` (``roads``, ``episode``);
    a scenario of this model may not set any other."""
    algorithms: tuple[str, ...]
    """The study algorithms it can train."""
    agent_noun: str
    """``"drivers"`` or ``"agents"``, for titles and messages."""
    exclusive: bool
    """A task needs a process of its own (libsumo holds one simulation per process); its
    tasks then hold one seed each."""
    saves_q: bool
    """``--save-q`` can write its runs' Q-tables as policy files."""

    def check(self, s: Any) -> None:
        """Load-time checks that need the whole scenario (files, networks, tables); raise ScenarioError."""

    def input_paths(self, s: Any) -> tuple[Path, ...]:
        """Every file the results depend on besides the scenario itself (hashed when resuming)."""

    def problem(self, s: Any, agents: int) -> Any:
        """The model's problem for ``agents`` agents (of one sweep point)."""

    def extra_columns(self, s: Any, agents: int) -> tuple[str, ...]:
        """The columns its episode tables add after the shared ones (per-road counts, measures)."""

    def task_bytes(self, s: Any, agents: int, seeds: int) -> int:
        """Peak bytes a task of ``seeds`` runs at ``agents`` agents holds besides its episode tables."""

    def train(self, s: Any, task: Any, progress: Callable[[int], None] | None) -> Trained:
        """Train one task (:class:`quicr_traffic.tasks.Task`) of one sweep point into episode tables."""

    def simulator_version(self) -> str:
        """The simulator's version (part of a run's fingerprint), ``"not used"`` without one."""

    def dynamics(self, s: Any, agents: int, *, backend: str = "auto") -> Any:
        """Episode dynamics for the environments and policy evaluation (:mod:`quicr_traffic.dynamics`);
        ``backend`` is a simulator's (:data:`quicr_traffic.envs.BACKENDS`). Raise ConfigError for a
        model that has none."""

    def environment(self, s: Any, agents: int, *, backend: str = "auto") -> tuple[type, dict[str, Any]]:
        """The PettingZoo env of ``s`` (:func:`quicr_traffic.envs.parallel_env`): a logic class of
        :mod:`quicr_traffic.env_core` and the keyword arguments it takes besides ``reward``,
        ``observation`` and ``render_mode``. Raise ConfigError for a ``backend`` it cannot use."""

    def episode_cost(self, s: Any, agents: int) -> tuple[float, float | None]:
        """``(steps of one episode, steps per second of one worker)`` for the run-time estimate:
        agent-steps and None (the CLI times a short run), or a simulator's vehicle-steps and its
        measured speed."""

    def notices(self, s: Any) -> tuple[str, ...]:
        """Lines a user should read before a run of ``s`` starts (a setting that runs but
        probably misleads); the CLI prints them."""


_registered: dict[str, Model] = {}


def register(model: Model) -> Model:
    """Add a model under ``model.name`` (a built-in name may not be taken); returns it.

    Raises:
        ConfigError: the object does not satisfy :class:`Model`, or its name is taken.
    """
    if not isinstance(model, Model):
        missing = [name for name in _MEMBERS if not hasattr(model, name)]
        raise ConfigError(f"register: {model!r} is not a model (missing {', '.join(missing)})")
    if model.name in BUILTIN or (model.name in _registered and _registered[model.name] is not model):
        raise ConfigError(f"register: a model named {model.name!r} exists already")
    _registered[model.name] = model
    return model


def get(name: str) -> Model:
    """The model called ``name``.

    Raises:
        ConfigError: no model has that name (the message lists the names).
    """
    if name in _registered:
        return _registered[name]
    module = BUILTIN.get(name)
    if module is None:
        raise ConfigError(f"no model {name!r}; expected one of {', '.join(names())}")
    model = importlib.import_module(module).MODEL
    _registered[name] = model
    return model


def plugin_modules(name: str) -> tuple[str, ...]:
    """The module to import, in a worker process, for the model ``name`` to be registered there:
    ``()`` for a built-in model, else the module that defines the registered model's class."""
    return () if name in BUILTIN else (type(get(name)).__module__,)


def names() -> tuple[str, ...]:
    """Every model's name: the built-ins, then the registered ones."""
    return (*BUILTIN, *(name for name in _registered if name not in BUILTIN))


def section_owners() -> dict[str, str]:
    """Each model table's name -> the model it belongs to (``{"sumo": "sumo", "grid": "gridworld"}``)."""
    return {get(name).section: name for name in names() if get(name).section is not None}


_MEMBERS: Final = tuple(
    name for name in (*Model.__annotations__, *vars(Model)) if not name.startswith("_")
)
