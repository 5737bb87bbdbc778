"""Scenario files: TOML into frozen, validated dataclasses, and back. Only data.

A scenario describes one experiment completely: the shared tables (``[roads]``,
``[drivers]``, ``[episode]``, ``[learning]``) defined here, and the table of its
model (``[sumo]``, ``[grid]``), which the model defines (:mod:`quicr_traffic.models`).
Every key is checked: an unknown key, a wrong type or an out-of-range value raises
:class:`~quicr_traffic.errors.ScenarioError` whose message names the file, the
key, the value and what was expected; the model's load-time checks (its files,
its network) run through the registry before anything is written. ``to_toml``
writes the fully resolved scenario, which ``loads`` reads back to an equal object
with the same digest (the CLI stores it as ``config.toml`` so that a run can be
reproduced bit for bit).
"""

from __future__ import annotations

import hashlib
import itertools
import math
import os
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Final

from quicr_traffic import models
from quicr_traffic.errors import ConfigError, ScenarioError
from quicr_traffic.learners.config import ALGORITHM_SCHEMES, ENGINES, RULES, TRACE_RULES, LearningConfig
from quicr_traffic.paths import PACKAGED, builtin_paths, canonical, packaged_networks, resolve
from quicr_traffic.road import DEFAULT_CAPACITY, DEFAULT_WEIGHT, EPISODE_KINDS, REFERENCE_DRIVERS, RoadSet
from quicr_traffic.tables import AXES, Point

__all__ = [
    "DEFAULT_SCENARIO", "PACKAGED", "SWEEP_AXES", "DriversSection", "EpisodeSection", "LearningSection", "Point",
    "RoadsSection", "Scenario", "builtin", "builtin_paths", "description", "load", "load_scenario", "loads",
    "packaged_networks", "point_seed", "to_toml", "toml_value", "with_overrides",
]

#: Road speed models of ``[roads].utility``.
UTILITIES: Final[tuple[str, ...]] = ("exponential", "calibrated", "neighbours")
#: The scenario `quicr-traffic run` uses when given none.
DEFAULT_SCENARIO: Final = "traffic_50"
#: Keys that may hold a list of values, each a sweep axis (besides ``[drivers].count``):
#: axis name (also its column in the result tables, :data:`quicr_traffic.tables.AXES`) ->
#: (section, field, item type).
SWEEP_AXES: Final[dict[str, tuple[str, str, type]]] = dict(zip(AXES, (
    ("learning", "epsilon", float),
    ("learning", "alpha", float),
    ("episode", "horizon", int),
)))
#: Marks a field that names a file: ``package:NAME`` or a path, resolved against the
#: scenario file on loading and written absolute (or relative to the results folder).
PATH_FIELD: Final = {"path": True}
#: Marks an optional field that a resolved scenario lists only when it differs from its default.
WRITTEN_WHEN_SET: Final = models.WRITTEN_WHEN_SET


def _one_or_many(values: Any) -> Any:
    """A list of one value is that value (so that ``epsilon = [0.05]`` is ``epsilon = 0.05``,
    with the same digest); a longer list becomes a tuple (a sweep axis)."""
    if isinstance(values, (list, tuple)):
        return values[0] if len(values) == 1 else tuple(values)
    return values


# --------------------------------------------------------------------------- the shared tables


@dataclass(frozen=True)
class RoadsSection:
    """``[roads]``: the road (lane) set."""

    capacity: tuple[float, ...] = DEFAULT_CAPACITY
    """Ideal capacity ``c_j`` of each road, vehicles, > 0 (before scaling)."""
    weight: tuple[float, ...] = DEFAULT_WEIGHT
    """Benefit weight ``w_j`` of each road, >= 0; same length as ``capacity``."""
    scale_capacity: bool = True
    """Multiply capacities by ``drivers / reference_drivers`` (the seed's scaling)."""
    reference_drivers: int = REFERENCE_DRIVERS
    """Driver count at which ``capacity`` holds unscaled, >= 1."""
    utility: str = "exponential"
    """Road speed model: ``exponential`` (the seed's ``w k exp(-k / c)``), ``calibrated``
    (``w k v̂(k)`` with SUMO's measured lane speeds; ``capacity`` is then unused) or
    ``neighbours`` (SUMO models only: each lane's measured speed read from its own and its
    neighbours' counts, :mod:`quicr_traffic.neighbours`)."""
    calibration: str = field(default="", metadata=PATH_FIELD)
    """With ``utility = "calibrated"``: the table of ``quicr-traffic calibrate`` (CSV); with
    ``"neighbours"``, the file of ``quicr-traffic calibrate --neighbours``;
    ``package:NAME`` for a table shipped with quicr-traffic (beside its networks), else a
    path, relative to the scenario file (resolved on loading)."""

    def __post_init__(self) -> None:
        # Floats whether the values came from the defaults or a file, so that equal
        # scenarios serialise, and hash, identically.
        object.__setattr__(self, "capacity", tuple(float(c) for c in self.capacity))
        object.__setattr__(self, "weight", tuple(float(w) for w in self.weight))

    def road_set(self, drivers: int) -> RoadSet:
        """The road set for ``drivers`` drivers, scaled if asked (or read from its calibration)."""
        if self.utility == "calibrated":
            from quicr_traffic.calibration import load_calibration

            speed = load_calibration(self.calibration_path()).speed_table(drivers)
            return RoadSet(self.capacity, self.weight, speed)
        if self.utility == "neighbours":
            from quicr_traffic.neighbours import load_neighbours

            return RoadSet(self.capacity, self.weight, neighbours=load_neighbours(self.calibration_path()).model)
        roads = RoadSet(self.capacity, self.weight)
        return roads.scaled(drivers, self.reference_drivers) if self.scale_capacity else roads

    def calibration_path(self) -> Path:
        """The calibration table file (``package:NAME`` resolved to the packaged folder)."""
        return resolve(self.calibration)


@dataclass(frozen=True)
class DriversSection:
    """``[drivers]``."""

    count: tuple[int, ...] = (50,)
    """Number of drivers, >= 1; several values make a scaling sweep."""


@dataclass(frozen=True)
class EpisodeSection:
    """``[episode]``."""

    kind: str = "multi-step"
    """``multi-step`` (seed Sec. 5) or ``single-step`` (Sec. 6)."""
    horizon: int | tuple[int, ...] = 8
    """Decision steps per episode, >= 1; must be 1 for ``single-step``. A list of distinct
    values is a sweep axis (``Scenario.points``)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "horizon", _one_or_many(self.horizon))


@dataclass(frozen=True)
class LearningSection:
    """``[learning]``."""

    algorithms: tuple[str, ...] = ("q", "local", "quicr", "dl")
    """Learners to compare: ``q``, ``local``, ``quicr``, ``dl``, ``per_driver`` (road models); the grid world's
    ``q``, ``local``, ``quicr``, ``dl`` and ``quicr_episode``."""
    episodes: int = 2000
    """Episodes per run, >= 1."""
    epsilon: float | tuple[float, ...] = 0.05
    """Exploration probability, in [0, 1]; a list of distinct values is a sweep axis."""
    alpha: float | tuple[float, ...] = 0.5
    """Learning rate, in (0, 1]; a list of distinct values is a sweep axis."""
    seeds: int = 30
    """Independent trials per (algorithm, drivers), >= 1; trial ``i`` is seed ``i``."""
    seed: int = 0
    """Run seed, >= 0; every trial's random stream derives from it."""
    engine: str = "numba"
    """Abstract-model engine: ``numba`` (compiled) or ``numpy`` (reference); same results."""
    eval_every: int = field(default=0, metadata=WRITTEN_WHEN_SET)
    """Greedy evaluation: every this many episodes (and before training), ``eval_episodes``
    epsilon-0 episodes run without learning and are written as ``phase = "eval"`` rows; 0 = off."""
    eval_episodes: int = field(default=10, metadata=WRITTEN_WHEN_SET)
    """Greedy episodes per evaluation point, >= 1."""
    rule: str = field(default="q", metadata=WRITTEN_WHEN_SET)
    """Learning rule (``learners.RULES``): ``q`` (TD(0), the seed's), ``sarsa``, ``q_lambda``
    (Watkins), ``td_lambda`` (Sarsa(lambda)) or ``monte_carlo``; on every model."""
    lambda_: float = field(default=0.9, metadata=WRITTEN_WHEN_SET)
    """TOML key ``lambda``: trace decay of ``q_lambda`` and ``td_lambda``, in [0, 1]."""
    first_visit: bool = field(default=False, metadata=WRITTEN_WHEN_SET)
    """``monte_carlo`` only: first-visit rather than every-visit (the same on the road models;
    they differ on the grid world with ``observe_time = false``, where a square can recur)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "epsilon", _one_or_many(self.epsilon))
        object.__setattr__(self, "alpha", _one_or_many(self.alpha))


@dataclass(frozen=True)
class Scenario:
    """One experiment, fully resolved."""

    name: str = "traffic-50"
    """Label, and the default output folder ``results/<name>``: one safe path component
    (no slash, backslash, control character or NUL; not empty, ``.`` or ``..``)."""
    model: str = "abstract"
    """The model (:func:`quicr_traffic.models.names`): ``abstract`` (the road model), ``sumo``
    (lanes of a SUMO road) or ``gridworld`` (the seed's Sec. 4)."""
    roads: RoadsSection = field(default_factory=RoadsSection)
    drivers: DriversSection = field(default_factory=DriversSection)
    episode: EpisodeSection = field(default_factory=EpisodeSection)
    learning: LearningSection = field(default_factory=LearningSection)
    options: Any = None
    """The model's own table (``[sumo]``, ``[grid]``: the model's ``options`` dataclass), or
    None for a model without one; also readable under the table's name (``s.sumo``)."""
    source: Path | None = field(default=None, compare=False)
    """The file it came from (relative paths resolve against it)."""

    def __post_init__(self) -> None:
        _validate(self)

    def __getattr__(self, name: str) -> Any:
        # ``s.sumo``/``s.grid``: the model's table under its name, None under another model's.
        if name.startswith("_"):
            raise AttributeError(name)
        owners = models.section_owners()
        if name not in owners:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        return self.options if owners[name] == self.model else None

    @property
    def plugin(self) -> models.Model:
        """The scenario's model (:mod:`quicr_traffic.models`)."""
        return models.get(self.model)

    def axes(self) -> dict[str, tuple[float | int, ...]]:
        """The swept axes (``SWEEP_AXES`` keys holding several values) and their values, in order."""
        swept = {}
        for axis, (section, attribute, _) in SWEEP_AXES.items():
            value = getattr(getattr(self, section), attribute)
            if isinstance(value, tuple):
                swept[axis] = value
        return swept

    def points(self) -> list[Point]:
        """Every point of the sweep: the Cartesian product of the swept axes (``[()]`` if none)."""
        axes = self.axes()
        return [tuple(zip(axes, values)) for values in itertools.product(*axes.values())]

    def at(self, point: Point) -> Scenario:
        """The scalar scenario of one sweep point: its axis values, and its own run seed.

        The run seed is :func:`point_seed` of this scenario's seed and the point, so every
        point has random streams independent of the other points' (and of the same values
        run unswept), and the returned scenario, run on its own, reproduces the point's
        runs bit for bit. ``at(())`` is the scenario itself.

        Raises:
            ConfigError: ``point`` does not name exactly this scenario's swept axes, or a
                value that is not on its axis.
        """
        axes = self.axes()
        if tuple(axis for axis, _ in point) != tuple(axes):
            raise ConfigError(f"point: expected values of the swept axes ({', '.join(axes) or 'none'}), got {point!r}")
        if not point:
            return self
        sections = {"learning": self.learning, "episode": self.episode}
        for axis, value in point:
            if value not in axes[axis]:
                raise ConfigError(f"point: {axis} = {value!r} is not one of the scenario's values {list(axes[axis])}")
            section, attribute, _ = SWEEP_AXES[axis]
            sections[section] = replace(sections[section], **{attribute: value})
        sections["learning"] = replace(sections["learning"], seed=point_seed(self.learning.seed, point))
        return replace(self, **sections)

    def _scalar(self, axis: str, what: str) -> None:
        if axis in self.axes():
            raise ConfigError(f"{what}: this scenario sweeps {axis}; take one point first with Scenario.at(point)")

    def problem(self, agents: int) -> Any:
        """The model's problem for ``agents`` agents (of a scenario whose horizon is one value):
        a :class:`~quicr_traffic.road.RoadProblem` on the road models, a
        :class:`~quicr_traffic.gridworld.GridProblem` on the grid world."""
        self._scalar("horizon", "problem")
        return self.plugin.problem(self, agents)

    def learning_config(self) -> LearningConfig:
        """Epsilon, alpha and the learning rule as the learners take them (of one sweep point)."""
        self._scalar("epsilon", "learning_config")
        self._scalar("alpha", "learning_config")
        ln = self.learning
        return LearningConfig(ln.epsilon, ln.alpha, rule=ln.rule, lam=ln.lambda_, first_visit=ln.first_visit)

    def input_paths(self) -> tuple[Path, ...]:
        """Every file the results depend on besides the scenario itself (the model says which).

        Resuming hashes these files into the run fingerprint, so an input edited between
        an interrupted run and its rerun is refused instead of mixed in.
        """
        return self.plugin.input_paths(self)

    def digest(self) -> str:
        """A short hash of the resolved scenario (what makes its results).

        It names each input file (network, calibration table) but not its folder: a run's
        fingerprint holds the files' contents, so a project folder moved or copied elsewhere
        keeps its finished runs, and a file of the same name with other contents still
        recomputes them.
        """
        return hashlib.sha256(to_toml(self, locations=False).encode()).hexdigest()[:16]

    def run_digest(self) -> str:
        """A hash of what one run's numbers depend on: everything but the seed count.

        Trial ``i``'s random stream depends only on (run seed, ``i``), so a run is the
        same whether the study has 10 seeds or 30: adding seeds reuses every finished run.
        """
        return replace(self, learning=replace(self.learning, seeds=1)).digest()

    def study_digest(self) -> str:
        """A hash of the study a results folder holds: everything but the seed and episode counts.

        A folder may be extended with more seeds (finished runs are reused) or more
        episodes (runs are recomputed; their first episodes come out bit for bit the
        same, as a run of E episodes is a prefix of a longer one) without ``--force``.
        """
        return replace(self, learning=replace(self.learning, seeds=1, episodes=1)).digest()


def point_seed(seed: int, point: Point) -> int:
    """The run seed of one sweep point: a 63-bit hash of the study's run seed and the point's values.

    It depends on the values, not on their place in the lists, so adding a value to an axis
    leaves every other point's streams as they were. Within a point, trial ``i`` of every
    algorithm derives from ``(point seed, i)`` as in an unswept study (common random numbers
    across algorithms).
    """
    text = f"{int(seed)}|" + "|".join(f"{axis}={value!r}" for axis, value in point)
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "big") >> 1


# --------------------------------------------------------------------------- loading


def load(path: str | Path, *, calibration: bool = True) -> Scenario:
    """Read and validate a scenario file.

    ``calibration=False`` drops ``[roads].utility`` and ``[roads].calibration`` (the
    exponential utility), for ``quicr-traffic calibrate``, which makes the table.

    Raises:
        ScenarioError: the file is missing or malformed, or a key is unknown,
            of the wrong type or out of range; the message names file and key.
    """
    path = Path(path)
    return loads(_read_scenario_file(path), source=path, calibration=calibration)


#: The most bytes a scenario file may hold (the shipped ones are under 2 kB).
SCENARIO_BYTES: Final = 16 * 2**20


def _read_scenario_file(path: Path) -> str:
    """The text of a scenario file: a regular file (or a link to one) of at most ``SCENARIO_BYTES``.

    A FIFO would block forever and ``/dev/zero`` would be read until memory runs out.
    """
    from quicr_traffic.safe_io import UnsafeFileError, read_regular

    try:
        return read_regular(path, follow=True, limit=SCENARIO_BYTES).decode("utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"{path}: scenario file not found") from None
    except UnsafeFileError as exc:
        reason = str(exc).removeprefix(f"{path}: ")
        raise ScenarioError(f"{path}: cannot read scenario file ({reason}; expected a TOML file of at most "
                            f"{SCENARIO_BYTES // 2**20} MiB)") from None
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ScenarioError(f"{path}: cannot read scenario file ({reason})") from None


def loads(text: str, *, source: Path | None = None, calibration: bool = True) -> Scenario:
    """Validate a scenario from TOML text; ``source`` names it in errors and anchors paths."""
    where = str(source) if source is not None else "<scenario>"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: malformed TOML: {exc}") from None
    except RecursionError:  # tomllib parses nested arrays and tables recursively
        raise ScenarioError(f"{where}: malformed TOML: arrays or tables nested too deeply") from None
    if not calibration and isinstance(data.get("roads"), dict):
        data["roads"] = {k: v for k, v in data["roads"].items() if k not in ("utility", "calibration")}
    try:
        return _from_dict(data, source)
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {exc}") from None
    except ConfigError as exc:  # raised by a dataclass's own validation
        raise ScenarioError(f"{where}: {exc}") from None


def builtin(name: str, *, calibration: bool = True) -> Scenario:
    """A scenario shipped with the package (``traffic_50``, ``traffic_scaling``, ...)."""
    for path in builtin_paths():
        if path.stem == name:
            return load(path, calibration=calibration)
    names = ", ".join(sorted(p.stem for p in builtin_paths()))
    raise ScenarioError(f"no built-in scenario {name!r}; the built-ins are: {names}")


def load_scenario(scenario: str | Path | None = None, *, calibration: bool = True) -> Scenario:
    """A scenario by built-in name or file path; ``None`` gives the default (``traffic_50``).

    A string that ends in ``.toml``, contains a ``/`` or names an existing file is read
    as a file; any other string is a built-in name. ``calibration=False``: as :func:`load`.

    Raises:
        ScenarioError: no such file or built-in, or an invalid scenario.
    """
    if scenario is None:
        return builtin(DEFAULT_SCENARIO)
    path = Path(scenario)
    text = str(scenario)
    if isinstance(scenario, Path) or path.suffix == ".toml" or path.exists() or "/" in text:
        if not path.exists() and path.stem in {p.stem for p in builtin_paths()}:
            raise ScenarioError(f"{path}: scenario file not found; for the built-in, run: quicr-traffic run {path.stem}")
        return load(path, calibration=calibration)
    return builtin(text, calibration=calibration)


def description(path: str | Path) -> str:
    """A scenario file's one-line description: its first comment line (``""`` if it has none)."""
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        stripped = line.strip()
        if stripped.startswith("#"):
            return stripped.lstrip("#").strip()
        if stripped:
            return ""
    return ""


_SECTIONS: Final = {
    "roads": RoadsSection,
    "drivers": DriversSection,
    "episode": EpisodeSection,
    "learning": LearningSection,
}
_TOP_KEYS: Final = ("name", "model")


def _lambda_without_traces(rule: str) -> ScenarioError:
    return ScenarioError(f"[learning].lambda: only used with rule = {' or '.join(TRACE_RULES)}, not {rule!r}")


def _from_dict(data: dict[str, Any], source: Path | None) -> Scenario:
    top = {key: _typed(key, data[key], str) for key in _TOP_KEYS if key in data}
    model_name = top.get("model", Scenario.model)
    try:
        model = models.get(model_name)
    except ConfigError:
        raise ScenarioError(f"model: expected one of {', '.join(models.names())}, got {model_name!r} (a plug-in's "
                            "model is known once its module is imported: quicr-traffic run --plugin MODULE)") from None
    owners = models.section_owners()
    known = (*_TOP_KEYS, *_SECTIONS, *owners)
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ScenarioError(f"unknown key {unknown[0]!r}; expected one of {', '.join(known)}")
    for name in data:
        table = data[name]
        if name in _TOP_KEYS:
            continue
        if not isinstance(table, dict):
            raise ScenarioError(f"[{name}] must be a table, got {table!r}")
        if name in owners and owners[name] != model.name:
            raise ScenarioError(f'[{name}]: only allowed with model = "{owners[name]}"')
        if name in _SECTIONS and name not in (*models.ALWAYS_READ, *model.reads):
            own = f"; it is set in [{model.section}]" if model.section else ""
            raise ScenarioError(f'[{name}]: not used with model = "{model.name}"{own}')
    sections = {name: _section(name, cls, data[name], source) for name, cls in _SECTIONS.items() if name in data}
    learning = sections.get("learning")
    if learning is not None and "lambda" in data["learning"] and learning.rule not in TRACE_RULES:
        # The check on the section sees only a value other than the default (0.9); a lambda
        # written out, even at 0.9, says its writer expected a trace rule.
        raise _lambda_without_traces(learning.rule)
    if model.options is not None:
        sections["options"] = _section(model.section, model.options, data.get(model.section, {}), source)
    return Scenario(**top, **sections, source=source)


def _section(name: str, cls: type, table: dict[str, Any], source: Path | None) -> Any:
    """One table as its dataclass: keys checked and typed, path fields resolved against ``source``."""
    normalize = getattr(cls, "normalized_table", None)
    if normalize is not None:  # a table's own short forms (``[sumo] edge = "id"``)
        table = normalize(table)
    known = {_toml_key(f.name): f for f in fields(cls)}
    unknown = sorted(set(table) - set(known))
    if unknown:
        raise ScenarioError(f"unknown key [{name}].{unknown[0]}; expected one of {', '.join(known)}")
    values = {}
    for key, value in table.items():
        f = known[key]
        value = _coerce(f"[{name}].{key}", value, getattr(cls(), f.name))
        if f.metadata.get("path") and value:
            # Resolve against the file now, so that the scenario, its TOML and its digest do
            # not depend on where it was read from (a shipped file is written package:NAME).
            value = canonical(value, source)
        values[f.name] = value
    return cls(**values)


def _toml_key(attribute: str) -> str:
    """The TOML key of a section field: a trailing ``_`` only dodges a Python keyword (``lambda_``)."""
    return attribute.removesuffix("_")


def _coerce(key: str, value: Any, default: Any) -> Any:
    """Check ``value`` against the type of the field's default."""
    sweep = {f"[{section}].{attribute}": item for section, attribute, item in SWEEP_AXES.values()}
    if key in sweep:
        if not isinstance(value, list):
            return _typed(key, value, sweep[key])
        if not value:
            raise ScenarioError(f"{key}: expected {_type_name(sweep[key])} or a non-empty list of them, got []")
        return _one_or_many([_typed(key, v, sweep[key]) for v in value])
    if key == "[drivers].count":
        items = value if isinstance(value, list) else [value]
        if not items:
            raise ScenarioError(f"{key}: expected an integer or a non-empty list of integers, got []")
        return tuple(_typed(key, v, int) for v in items)
    if isinstance(default, tuple):
        if not isinstance(value, list):
            raise ScenarioError(f"{key}: expected a list, got {value!r}")
        item_type = str if default and isinstance(default[0], str) else float
        return tuple(_typed(key, v, item_type) for v in value)
    return _typed(key, value, type(default))


def _typed(key: str, value: Any, expected: type) -> Any:
    if expected is bool:
        ok = isinstance(value, bool)
    elif expected is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif expected is float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    else:
        ok = isinstance(value, expected)
    if not ok:
        raise ScenarioError(f"{key}: expected {_type_name(expected)}, got {value!r}")
    return float(value) if expected is float else value


def _type_name(expected: type) -> str:
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string"}.get(expected, expected.__name__)


# --------------------------------------------------------------------------- validation


def _validate(s: Scenario) -> None:
    def fail(key: str, value: Any, expected: str) -> None:
        raise ScenarioError(f"{key}: expected {expected}, got {value!r}")

    try:
        model = models.get(s.model)
    except ConfigError:
        fail("model", s.model, f"one of {', '.join(models.names())}")
    _validate_name(s.name)
    r = s.roads
    if len(r.capacity) == 0:
        fail("[roads].capacity", list(r.capacity), "a non-empty list")
    if len(r.capacity) != len(r.weight):
        raise ScenarioError(
            f"[roads].weight: has {len(r.weight)} entries but [roads].capacity has {len(r.capacity)}; "
            "they must have the same length"
        )
    for c in r.capacity:
        if not math.isfinite(c) or c <= 0:
            fail("[roads].capacity", list(r.capacity), "every capacity > 0")
    for w in r.weight:
        if not math.isfinite(w) or w < 0:
            fail("[roads].weight", list(r.weight), "every weight >= 0")
    _check_some_weight(r)
    if r.reference_drivers < 1:
        fail("[roads].reference_drivers", r.reference_drivers, "an integer >= 1")
    if r.utility not in UTILITIES:
        fail("[roads].utility", r.utility, f"one of {', '.join(UTILITIES)}")
    if r.utility == "calibrated" and not r.calibration:
        raise ScenarioError('[roads].calibration: utility = "calibrated" needs a calibration table (quicr-traffic calibrate)')
    if r.utility == "neighbours" and not r.calibration:
        raise ScenarioError('[roads].calibration: utility = "neighbours" needs a neighbour calibration '
                            "(quicr-traffic calibrate SCENARIO --neighbours)")
    if r.utility == "exponential" and r.calibration:
        raise ScenarioError('[roads].calibration: only used with utility = "calibrated" or "neighbours"')
    if not s.drivers.count:
        fail("[drivers].count", [], "at least one driver count")
    for n in s.drivers.count:
        if n < 1:
            fail("[drivers].count", n, "driver counts >= 1")
    if len(set(s.drivers.count)) != len(s.drivers.count):
        fail("[drivers].count", list(s.drivers.count), "distinct driver counts")
    e = s.episode
    if e.kind not in EPISODE_KINDS:
        fail("[episode].kind", e.kind, f"one of {', '.join(EPISODE_KINDS)}")
    for horizon in _values(e.horizon):
        if horizon < 1:
            fail("[episode].horizon", horizon, "an integer >= 1")
        if e.kind == "single-step" and horizon != 1:
            fail("[episode].horizon", horizon, "1 for a single-step episode")
    ln = s.learning
    if not ln.algorithms:
        fail("[learning].algorithms", [], "at least one algorithm")
    for a in ln.algorithms:
        if a not in ALGORITHM_SCHEMES:
            fail("[learning].algorithms", a, f"algorithms among {', '.join(ALGORITHM_SCHEMES)}")
    if len(set(ln.algorithms)) != len(ln.algorithms):
        fail("[learning].algorithms", list(ln.algorithms), "distinct algorithms")
    if ln.episodes < 1:
        fail("[learning].episodes", ln.episodes, "an integer >= 1")
    for epsilon in _values(ln.epsilon):
        if not 0.0 <= epsilon <= 1.0:
            fail("[learning].epsilon", epsilon, "a number in [0, 1]")
    for alpha in _values(ln.alpha):
        if not 0.0 < alpha <= 1.0:
            fail("[learning].alpha", alpha, "a number in (0, 1]")
    for axis, values in s.axes().items():
        section, attribute, _ = SWEEP_AXES[axis]
        if len(set(values)) != len(values):
            fail(f"[{section}].{attribute}", list(values), "distinct values")
    if ln.seeds < 1:
        fail("[learning].seeds", ln.seeds, "an integer >= 1")
    if ln.seed < 0:
        fail("[learning].seed", ln.seed, "an integer >= 0")
    if ln.engine not in ENGINES:
        fail("[learning].engine", ln.engine, f"one of {', '.join(ENGINES)}")
    if ln.eval_every < 0:
        fail("[learning].eval_every", ln.eval_every, "an integer >= 0 (0: no greedy evaluation)")
    if ln.eval_episodes < 1:
        fail("[learning].eval_episodes", ln.eval_episodes, "an integer >= 1")
    if ln.rule not in RULES:
        fail("[learning].rule", ln.rule, f"one of {', '.join(RULES)}")
    if not 0.0 <= ln.lambda_ <= 1.0:
        fail("[learning].lambda", ln.lambda_, "a number in [0, 1]")
    if ln.lambda_ != LearningSection.lambda_ and ln.rule not in TRACE_RULES:
        raise _lambda_without_traces(ln.rule)
    if ln.first_visit and ln.rule != "monte_carlo":
        raise ScenarioError(f'[learning].first_visit: only used with rule = "monte_carlo", not {ln.rule!r}')
    for a in ln.algorithms:
        if a not in model.algorithms:
            fail("[learning].algorithms", a, f"algorithms of model {model.name!r} among {', '.join(model.algorithms)}")
    if (model.options is None) != (s.options is None) or (
            model.options is not None and not isinstance(s.options, model.options)):
        expected = f"a {model.options.__name__} ([{model.section}])" if model.options else "None"
        fail("options", s.options, f"{expected} for model = {model.name!r}")
    # What would fail or go wrong in the middle of a run fails here, before any output:
    # the model's own files and networks (SUMO: read with sumolib, no simulation).
    model.check(s)


#: The largest weight or capacity: far beyond any road, and small enough that G over half a
#: million drivers cannot overflow a float.
MAX_ROAD_VALUE: Final = 1e12


def _check_some_weight(r: RoadsSection) -> None:
    """All weights 0 make every utility 0, the optimum G* too, and performance G / G* NaN."""
    if not any(w > 0 for w in r.weight):
        raise ScenarioError(f"[roads].weight: expected at least one weight > 0 (with every weight 0 no road is "
                            f"worth anything and G / G* is undefined), got {list(r.weight)}")
    # G sums w_j k_j v_j over drivers and roads: keep it, and every difference of it, a finite float.
    for key, values in (("weight", r.weight), ("capacity", r.capacity)):
        if max(values) > MAX_ROAD_VALUE:
            raise ScenarioError(f"[roads].{key}: expected values <= {MAX_ROAD_VALUE:g} (G and its differences must "
                                f"stay finite floats), got {max(values)!r}")


def _values(value: Any) -> tuple:
    """The values of a key that may be a sweep axis: one, or the tuple of them."""
    return value if isinstance(value, tuple) else (value,)


def _validate_name(name: str) -> None:
    # The name is the default output folder results/<name>: it must stay one folder inside
    # results/, and survive a round trip through TOML and the file system.
    if not name.strip() or name in (".", ".."):
        raise ScenarioError(f"name: expected a non-empty folder name, got {name!r}")
    _check_name_length(name)
    bad = [ch for ch in name if ch in "/\\" or not ch.isprintable()]
    if bad:
        raise ScenarioError(
            f"name: expected one safe folder name (no '/', a backslash, control characters or NUL), "
            f"got {name!r} (it contains {bad[0]!r})"
        )


#: The longest scenario name, in characters (and ``NAME_BYTES`` in UTF-8): one folder name on
#: any file system (most allow 255 bytes), with room to spare, and run records of a few kB.
NAME_CHARACTERS: Final = 100
NAME_BYTES: Final = 200


def _check_name_length(name: str) -> None:
    size = len(name.encode("utf-8", "surrogatepass"))
    if len(name) > NAME_CHARACTERS or size > NAME_BYTES:
        shown = name[:20] + "..."
        raise ScenarioError(f"name: expected at most {NAME_CHARACTERS} characters ({NAME_BYTES} bytes in UTF-8), "
                            f"got {len(name)} characters, {size} bytes ({shown!r})")


# --------------------------------------------------------------------------- overrides and writing


def with_overrides(
    s: Scenario,
    *,
    seeds: int | None = None,
    episodes: int | None = None,
    drivers: tuple[int, ...] | None = None,
    algorithms: tuple[str, ...] | None = None,
    gui: bool | None = None,
    rewards: str | None = None,
    seed: int | None = None,
    epsilon: tuple[float, ...] | None = None,
    alpha: tuple[float, ...] | None = None,
    horizon: tuple[int, ...] | None = None,
) -> Scenario:
    """The scenario with CLI overrides applied (validated again); several values make a sweep axis."""
    if gui is not None and not hasattr(s.options, "gui"):
        raise ScenarioError('command-line override: --gui needs a SUMO scenario (model = "sumo")')
    if rewards is not None and not hasattr(s.options, "rewards"):
        raise ScenarioError('command-line override: --rewards needs a SUMO scenario (model = "sumo"); the '
                            f"{s.model} model's rewards are its own formulas")
    learning = s.learning
    if seeds is not None:
        learning = replace(learning, seeds=seeds)
    if episodes is not None:
        learning = replace(learning, episodes=episodes)
    if algorithms is not None:
        learning = replace(learning, algorithms=tuple(algorithms))
    if seed is not None:
        learning = replace(learning, seed=seed)
    if epsilon is not None:
        learning = replace(learning, epsilon=tuple(float(v) for v in epsilon))
    if alpha is not None:
        learning = replace(learning, alpha=tuple(float(v) for v in alpha))
    episode = s.episode if horizon is None else replace(s.episode, horizon=tuple(int(v) for v in horizon))
    if horizon is not None and "episode" not in s.plugin.reads:
        raise ScenarioError(f"command-line override: --horizon: model {s.model!r} has no [episode].horizon (the grid "
                            "world's horizon is [grid].horizon, scaled "
                            "with the agents), not a sweep axis")
    driver_section = s.drivers if drivers is None else DriversSection(tuple(drivers))
    options = s.options
    try:
        if gui is not None:
            options = replace(options, gui=gui)
        if rewards is not None:
            options = replace(options, rewards=rewards)
    except ScenarioError as exc:
        raise ScenarioError(f"command-line override: {exc}") from None
    try:
        return replace(s, learning=learning, drivers=driver_section, episode=episode, options=options)
    except ScenarioError as exc:
        raise ScenarioError(f"command-line override: {exc}") from None


def to_toml(s: Scenario, *, relative_to: Path | None = None, locations: bool = True) -> str:
    """The fully resolved scenario as TOML.

    A packaged file (network, calibration table) is written as ``package:NAME``; any
    other as an absolute path, or, with ``relative_to``, as a path relative to that
    folder (the results folder, where ``config.toml`` is read back from), or, with
    ``locations`` off, as its file name alone, and a field marked ``display_only`` at its
    default (the digest's form: watching a run in sumo-gui changes nothing in it). A field marked
    :data:`WRITTEN_WHEN_SET` is left out at its default, so that adding an option leaves
    the scenarios (and digests) of studies without it as they were.
    """
    lines = [f"name = {toml_value(s.name)}", f"model = {toml_value(s.model)}"]
    reads = (*models.ALWAYS_READ, *s.plugin.reads)
    tables = [(name, getattr(s, name)) for name in _SECTIONS if name in reads]
    if s.options is not None:
        tables.append((s.plugin.section, s.options))
    for name, section in tables:
        lines += ["", f"[{name}]"]
        for f in fields(section):
            value = getattr(section, f.name)
            if f.metadata.get("set_only") and value == f.default:
                continue
            if f.metadata.get("path") and value and not value.startswith(PACKAGED):
                value = str(Path(value).resolve())
                if not locations:
                    value = Path(value).name
                elif relative_to is not None:
                    value = Path(os.path.relpath(value, Path(relative_to).resolve())).as_posix()
            if not locations and f.metadata.get("display_only"):
                value = f.default  # watching a run changes nothing in it
            lines.append(f"{_toml_key(f.name)} = {toml_value(value)}")
    return "\n".join(lines) + "\n"


_TOML_ESCAPES: Final = {"\\": "\\\\", '"': '\\"', "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def toml_value(value: Any) -> str:
    """One TOML value (string, number, boolean or list of them)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        if value.isascii() and value.isprintable() and '"' not in value and "\\" not in value:
            return '"' + value + '"'  # nothing to escape (hashes, names): what the loop below gives, at once
        return '"' + "".join(_TOML_ESCAPES.get(ch, ch if ch.isprintable() or ch == " " else f"\\u{ord(ch):04X}")
                             for ch in value) + '"'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")
