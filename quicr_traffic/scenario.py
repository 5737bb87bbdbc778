"""Scenario files: TOML into frozen, validated dataclasses, and back.

A scenario describes one experiment completely. Every key is checked: an
unknown key, a wrong type or an out-of-range value raises
:class:`~quicr_traffic.errors.ScenarioError` whose message names the file, the
key, the value and what was expected. ``to_toml`` writes the fully resolved
scenario, which ``loads`` reads back to an equal object with the same digest (the CLI stores
it as ``config.toml`` so that a run can be reproduced bit for bit).
"""

from __future__ import annotations

import hashlib
import itertools
import math
import os
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

from quicr_traffic.errors import ConfigError, ScenarioError
from quicr_traffic.gridworld import DISTRIBUTIONS, GridProblem, scaled_size
from quicr_traffic.learners import ALGORITHMS, ENGINES, GRID_ALGORITHMS, RULES, TRACE_RULES, LearningConfig
from quicr_traffic.road import DEFAULT_CAPACITY, DEFAULT_WEIGHT, EPISODE_KINDS, REFERENCE_DRIVERS, RoadProblem, RoadSet

if TYPE_CHECKING:
    from quicr_traffic.sumo.config import SumoConfig

MODELS: Final[tuple[str, ...]] = ("abstract", "sumo", "gridworld")
#: Road speed models of ``[roads].utility``.
UTILITIES: Final[tuple[str, ...]] = ("exponential", "calibrated")
#: Placeholder in ``[sumo].network`` for the driver count.
DRIVERS_PLACEHOLDER: Final = "{drivers}"
#: The scenario `quicr-traffic run` uses when given none.
DEFAULT_SCENARIO: Final = "traffic_50"
#: ``[sumo].network = "package:NAME"`` names a network shipped with quicr-traffic.
PACKAGED: Final = "package:"
#: Keys that may hold a list of values, each a sweep axis (besides ``[drivers].count``):
#: axis name (also its column in the result tables) -> (section, field, item type).
SWEEP_AXES: Final[dict[str, tuple[str, str, type]]] = {
    "epsilon": ("learning", "epsilon", float),
    "alpha": ("learning", "alpha", float),
    "horizon": ("episode", "horizon", int),
}
#: One point of a sweep: ``((axis, value), ...)`` for the swept axes, in ``SWEEP_AXES`` order;
#: ``()`` for a scenario that sweeps none.
Point = tuple[tuple[str, "float | int"], ...]


def _one_or_many(values: Any) -> Any:
    """A list of one value is that value (so that ``epsilon = [0.05]`` is ``epsilon = 0.05``,
    with the same digest); a longer list becomes a tuple (a sweep axis)."""
    if isinstance(values, (list, tuple)):
        return values[0] if len(values) == 1 else tuple(values)
    return values


# --------------------------------------------------------------------------- sections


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
    """Road speed model: ``exponential`` (the seed's ``w k exp(-k / c)``) or ``calibrated``
    (``w k v̂(k)`` with SUMO's measured lane speeds; ``capacity`` is then unused)."""
    calibration: str = ""
    """With ``utility = "calibrated"``: the table of ``quicr-traffic calibrate`` (CSV);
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
        roads = RoadSet(self.capacity, self.weight)
        return roads.scaled(drivers, self.reference_drivers) if self.scale_capacity else roads

    def calibration_path(self) -> Path:
        """The calibration table file (``package:NAME`` resolved to the packaged folder)."""
        return _packaged_path(self.calibration)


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
    """Learners to compare: ``q``, ``local``, ``quicr``, ``dl``, ``per_driver``."""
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
    eval_every: int = 0
    """Greedy evaluation: every this many episodes (and before training), ``eval_episodes``
    epsilon-0 episodes run without learning and are written as ``phase = "eval"`` rows; 0 = off."""
    eval_episodes: int = 10
    """Greedy episodes per evaluation point, >= 1."""
    rule: str = "q"
    """Learning rule (``learners.RULES``): ``q`` (TD(0), the seed's), ``sarsa``, ``q_lambda``
    (Watkins), ``td_lambda`` (Sarsa(lambda)) or ``monte_carlo``; on every model."""
    lambda_: float = 0.9
    """TOML key ``lambda``: trace decay of ``q_lambda`` and ``td_lambda``, in [0, 1]."""
    first_visit: bool = False
    """``monte_carlo`` only: first-visit rather than every-visit (the same on the road models;
    they differ on the grid world with ``observe_time = false``, where a square can recur)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "epsilon", _one_or_many(self.epsilon))
        object.__setattr__(self, "alpha", _one_or_many(self.alpha))


@dataclass(frozen=True)
class SumoSection:
    """``[sumo]``: only for ``model = "sumo"``; see :class:`quicr_traffic.sumo.SumoConfig`."""

    network: str = "package:highway9.net.xml"
    """SUMO ``.net.xml``: ``package:NAME`` for a network shipped with quicr-traffic, else a
    path; a relative path is relative to the scenario file (made absolute on loading)."""
    route: tuple[str, ...] = ("highway",)
    """Edge ids the vehicles drive along, in order, each once: the same lane count, at
    least as many lanes as roads, lane indices kept across junctions; a route that
    leads back into its first edge is a ring. In the file, ``edge = "id"`` is short
    for ``route = ["id"]``."""
    decision_interval: float = 10.0
    """Simulated seconds between decisions, > 0; a whole multiple of ``step_length``."""
    lane_change_duration: float = 5.0
    """Seconds a lane-change request stays active, > 0 (a request still active at the next
    decision is cancelled there if the driver stays)."""
    step_length: float = 1.0
    """SUMO simulation step, seconds, > 0."""
    background_vehicles: int = 0
    """Non-learning vehicles with SUMO's own lane changing, >= 0."""
    start_region: float = 1000.0
    """Metres from the route start over which vehicles are placed, > 0 (at most a ring's length)."""
    gui: bool = False
    """Watch in sumo-gui (TraCI) instead of running headless libsumo."""


@dataclass(frozen=True)
class GridSection:
    """``[grid]``: only for ``model = "gridworld"`` (seed Sec. 4); ``[drivers].count`` is the agent count."""

    distribution: str = "edge"
    """Token values: ``edge`` (seed Fig. 2) or ``random`` (Fig. 5); see :mod:`quicr_traffic.gridworld`."""
    side: int = 20
    """Grid side N at ``reference_agents`` agents, squares, >= 2."""
    horizon: int = 20
    """Steps per episode at ``reference_agents`` agents, >= 1."""
    reference_agents: int = 40
    """Agent count at which ``side`` and ``horizon`` hold, >= 1."""
    scale: bool = True
    """Scale side and horizon with the agent count, holding agents per square and distance per step."""
    observe_time: bool = True
    """The state is (step, square); false: the square alone."""
    attractor_sigma: float = 1.5
    """Width of the ``random`` distribution's Gaussian attractors, squares, > 0."""
    token_seed: int = 0
    """Seed of the ``random`` layout, >= 0 (one instance per scenario)."""


@dataclass(frozen=True)
class Scenario:
    """One experiment, fully resolved."""

    name: str = "traffic-50"
    """Label, and the default output folder ``results/<name>``: one safe path component
    (no slash, backslash, control character or NUL; not empty, ``.`` or ``..``)."""
    model: str = "abstract"
    """``abstract`` (the road model) or ``sumo`` (lanes of a SUMO highway)."""
    roads: RoadsSection = field(default_factory=RoadsSection)
    drivers: DriversSection = field(default_factory=DriversSection)
    episode: EpisodeSection = field(default_factory=EpisodeSection)
    learning: LearningSection = field(default_factory=LearningSection)
    sumo: SumoSection | None = None
    grid: GridSection | None = None
    source: Path | None = field(default=None, compare=False)
    """The file it came from (relative SUMO paths resolve against it)."""

    def __post_init__(self) -> None:
        _validate(self)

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

    def problem(self, drivers: int) -> RoadProblem:
        """The abstract road problem for ``drivers`` drivers (of a scenario whose horizon is one value)."""
        self._scalar("horizon", "problem")
        return RoadProblem(self.roads.road_set(drivers), drivers, self.episode.kind, self.episode.horizon)

    def grid_problem(self, agents: int) -> GridProblem:
        """The grid world for ``agents`` agents (``model = "gridworld"``)."""
        if self.grid is None:
            raise ConfigError("grid_problem: this scenario has no [grid] table")
        g = self.grid
        side, horizon = scaled_size(agents, g.reference_agents, g.side, g.horizon) if g.scale else (g.side, g.horizon)
        return GridProblem.build(g.distribution, side, agents, horizon, token_seed=g.token_seed, sigma=g.attractor_sigma)

    def learning_config(self) -> LearningConfig:
        """Epsilon, alpha and the learning rule as the learners take them (of one sweep point)."""
        self._scalar("epsilon", "learning_config")
        self._scalar("alpha", "learning_config")
        ln = self.learning
        return LearningConfig(ln.epsilon, ln.alpha, rule=ln.rule, lam=ln.lambda_, first_visit=ln.first_visit)

    def network_path(self, drivers: int | None = None) -> Path:
        """The SUMO network file: a packaged one, or resolved against the scenario file's folder.

        A ``{drivers}`` in ``[sumo].network`` (the ring networks, whose length scales
        with the driver count) is replaced by ``drivers``; without ``drivers`` the
        path keeps the placeholder.
        """
        if self.sumo is None:
            raise ConfigError("network_path: this scenario has no [sumo] table")
        network = self.sumo.network
        if drivers is not None and DRIVERS_PLACEHOLDER in network:
            network = network.replace(DRIVERS_PLACEHOLDER, str(int(drivers)))
        if network.startswith(PACKAGED):
            return packaged_networks() / network[len(PACKAGED):]
        path = Path(network)
        if not path.is_absolute() and self.source is not None:
            path = self.source.parent / path
        return path

    def sumo_config(self, drivers: int | None = None) -> SumoConfig:
        """The SUMO backend's configuration of this scenario's ``[sumo]`` table (its network for ``drivers``)."""
        from quicr_traffic.sumo.config import SumoConfig  # no SUMO import: plain dataclass

        if self.sumo is None:
            raise ConfigError("sumo_config: this scenario has no [sumo] table")
        sm = self.sumo
        return SumoConfig(
            network=self.network_path(drivers),
            route=sm.route,
            decision_interval=sm.decision_interval,
            lane_change_duration=sm.lane_change_duration,
            step_length=sm.step_length,
            background_vehicles=sm.background_vehicles,
            start_region=sm.start_region,
            gui=sm.gui,
        )

    def input_paths(self) -> tuple[Path, ...]:
        """Every file the results depend on besides the scenario itself.

        These are the SUMO network of each driver count (a ``{drivers}`` network names one per
        count) and the calibration table of a calibrated road utility. Resuming hashes these
        files into the run fingerprint, so an input edited between an interrupted run and its
        rerun is refused instead of mixed in. A new input file kind is added here, and only here.
        """
        paths: list[Path] = []
        if self.sumo is not None:
            paths += sorted({self.network_path(n).resolve() for n in self.drivers.count})
        if self.roads.calibration:
            paths.append(self.roads.calibration_path().resolve())
        return tuple(paths)

    def digest(self) -> str:
        """A short hash of the resolved scenario (what makes its results)."""
        return hashlib.sha256(to_toml(self).encode()).hexdigest()[:16]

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


def builtin_paths() -> list[Path]:
    """Paths of the shipped scenario files.

    An installed wheel carries them in ``quicr_traffic/scenarios/`` (the top-level
    ``scenarios/`` mapped into the package by pyproject.toml); a source checkout
    has them in the repository's ``scenarios/``.
    """
    package = Path(__file__).resolve().parent
    for folder in (package / "scenarios", package.parent / "scenarios"):
        if folder.is_dir():
            return sorted(folder.glob("*.toml"))
    return []


def packaged_networks() -> Path:
    """The folder of the networks shipped with quicr-traffic (``package:NAME``).

    An installed wheel carries them in ``quicr_traffic/networks/``; a source
    checkout has them in the repository's ``networks/``.
    """
    package = Path(__file__).resolve().parent
    installed = package / "networks"
    return installed if installed.is_dir() else package.parent / "networks"


def _canonical_network(network: str, source: Path | None) -> str:
    """``package:NAME`` for a packaged network, else an absolute path (relative ones against ``source``).

    A path that points into the packaged folder becomes ``package:NAME`` too, so that the
    resolved scenario, its ``config.toml`` and its digest do not depend on where it is installed.
    """
    if network.startswith(PACKAGED):
        return network
    path = Path(network)
    if not path.is_absolute():
        if source is None:
            return network
        path = Path(source).parent / path
    path = path.resolve()
    folder = packaged_networks().resolve()
    if path.parent == folder:
        return PACKAGED + path.name
    return str(path)


def _packaged_path(name: str) -> Path:
    """The file a ``package:NAME`` (or plain path) string names."""
    return packaged_networks() / name[len(PACKAGED):] if name.startswith(PACKAGED) else Path(name)


_SECTIONS: Final = {
    "roads": RoadsSection,
    "drivers": DriversSection,
    "episode": EpisodeSection,
    "learning": LearningSection,
    "sumo": SumoSection,
    "grid": GridSection,
}
#: Sections the grid world does not read; a gridworld scenario may not set them.
_ROAD_ONLY: Final = ("roads", "episode", "sumo")
_TOP_KEYS: Final = ("name", "model")


def _from_dict(data: dict[str, Any], source: Path | None) -> Scenario:
    unknown = sorted(set(data) - set(_SECTIONS) - set(_TOP_KEYS))
    if unknown:
        raise ScenarioError(f"unknown key {unknown[0]!r}; expected one of {', '.join((*_TOP_KEYS, *_SECTIONS))}")
    top = {key: _typed(key, data[key], str) for key in _TOP_KEYS if key in data}
    sections: dict[str, Any] = {}
    for name, cls in _SECTIONS.items():
        if name not in data:
            continue
        table = data[name]
        if not isinstance(table, dict):
            raise ScenarioError(f"[{name}] must be a table, got {table!r}")
        sections[name] = _section(name, cls, table)
    model = top.get("model", "abstract")
    if model == "gridworld":
        for name in _ROAD_ONLY:
            if name in sections:
                raise ScenarioError(f'[{name}]: not used with model = "gridworld"; the grid world is set in [grid]')
        sections.setdefault("grid", GridSection())
    if model == "sumo" and "sumo" not in sections:
        sections["sumo"] = SumoSection()
    if "sumo" in sections:
        # Resolve against the file now, so that the scenario, its TOML and its digest
        # do not depend on where it was read from.
        network = _canonical_network(sections["sumo"].network, source)
        sections["sumo"] = replace(sections["sumo"], network=network)
    roads = sections.get("roads")
    if roads is not None and roads.calibration:
        # Like the network: a shipped table is written package:NAME, so that the digest does
        # not depend on where quicr-traffic is installed.
        sections["roads"] = replace(roads, calibration=_canonical_network(roads.calibration, source))
    return Scenario(**top, **sections, source=source)


def _section(name: str, cls: type, table: dict[str, Any]) -> Any:
    if cls is SumoSection and "edge" in table:
        # ``edge = "id"``: the one-edge route, as scenarios wrote it before routes existed.
        if "route" in table:
            raise ScenarioError("[sumo].edge: give either edge or route, not both")
        table = {**table, "route": [_typed("[sumo].edge", table["edge"], str)]}
        del table["edge"]
    known = {_toml_key(f.name): f for f in fields(cls)}
    unknown = sorted(set(table) - set(known))
    if unknown:
        raise ScenarioError(f"unknown key [{name}].{unknown[0]}; expected one of {', '.join(known)}")
    values = {}
    for key, value in table.items():
        attribute = known[key].name
        values[attribute] = _coerce(f"[{name}].{key}", value, getattr(cls(), attribute))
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
        item_type = str if key in ("[learning].algorithms", "[sumo].route") else float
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

    if s.model not in MODELS:
        fail("model", s.model, f"one of {', '.join(MODELS)}")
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
    if r.utility != "calibrated" and r.calibration:
        raise ScenarioError('[roads].calibration: only used with utility = "calibrated"')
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
        if a not in ALGORITHMS:
            fail("[learning].algorithms", a, f"algorithms among {', '.join(ALGORITHMS)}")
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
        raise ScenarioError(f"[learning].lambda: only used with rule = {' or '.join(TRACE_RULES)}, not {ln.rule!r}")
    if ln.first_visit and ln.rule != "monte_carlo":
        raise ScenarioError(f'[learning].first_visit: only used with rule = "monte_carlo", not {ln.rule!r}')
    if s.model != "gridworld" and s.grid is not None:
        raise ScenarioError('[grid]: only allowed with model = "gridworld"')
    if s.grid is not None:
        g = s.grid
        if g.distribution not in DISTRIBUTIONS:
            fail("[grid].distribution", g.distribution, f"one of {', '.join(DISTRIBUTIONS)}")
        if g.side < 2:
            fail("[grid].side", g.side, "an integer >= 2")
        for key in ("horizon", "reference_agents"):
            if getattr(g, key) < 1:
                fail(f"[grid].{key}", getattr(g, key), "an integer >= 1")
        if not math.isfinite(g.attractor_sigma) or g.attractor_sigma <= 0:
            fail("[grid].attractor_sigma", g.attractor_sigma, "a number > 0")
        if g.token_seed < 0:
            fail("[grid].token_seed", g.token_seed, "an integer >= 0")
        for a in ln.algorithms:
            if a not in GRID_ALGORITHMS:
                fail("[learning].algorithms", a, f"grid-world algorithms among {', '.join(GRID_ALGORITHMS)}")
    if s.model == "abstract" and s.sumo is not None:
        raise ScenarioError('[sumo]: only allowed with model = "sumo"')
    if s.sumo is not None:
        sm = s.sumo
        for key in ("decision_interval", "lane_change_duration", "step_length", "start_region"):
            value = getattr(sm, key)
            if not math.isfinite(value) or value <= 0:
                fail(f"[sumo].{key}", value, "a number > 0")
        if sm.background_vehicles < 0:
            fail("[sumo].background_vehicles", sm.background_vehicles, "an integer >= 0")
        _check_sumo_step(sm)
        # Check the network(s) and the episodes on them now (sumolib, no simulation), so that
        # what would fail or go wrong in the middle of a run fails here, before any output.
        from quicr_traffic.sumo.checks import check_setup

        for n in s.drivers.count:
            network = s.network_path(n)
            _check_network_file(network)
            try:
                for horizon in _values(s.episode.horizon):
                    check_setup(s.sumo_config(n), roads=len(r.capacity), drivers=n, horizon=horizon)
            except ConfigError as exc:
                message = str(exc)
                key = "[drivers].count" if message.startswith("drivers:") else "[sumo]." + message.split(":")[0]
                raise ScenarioError(f"{key}:{message.partition(':')[2]}") from None
    if r.utility == "calibrated":
        _check_calibration(s)


def _check_some_weight(r: RoadsSection) -> None:
    """All weights 0 make every utility 0, the optimum G* too, and performance G / G* NaN."""
    if not any(w > 0 for w in r.weight):
        raise ScenarioError(f"[roads].weight: expected at least one weight > 0 (with every weight 0 no road is "
                            f"worth anything and G / G* is undefined), got {list(r.weight)}")


def _check_sumo_step(sm: SumoSection) -> None:
    """SUMO refuses a step under its minimum at run time; refuse it (and an interval under it) here."""
    from quicr_traffic.sumo.config import MIN_STEP_LENGTH, check_step_length

    try:
        check_step_length(sm.step_length)
    except ConfigError as exc:
        raise ScenarioError(f"[sumo].{exc}") from None
    if sm.decision_interval < MIN_STEP_LENGTH:
        raise ScenarioError(f"[sumo].decision_interval: expected at least SUMO's minimum step of "
                            f"{MIN_STEP_LENGTH:g} s, got {sm.decision_interval!r}")


def _check_network_file(network: Path) -> None:
    """The network must be a regular file: a folder or ``/dev/zero`` is named for what it is."""
    from quicr_traffic.sumo.config import network_file_problem

    problem = network_file_problem(network)
    if problem is not None:
        raise ScenarioError(f"[sumo].network: SUMO network file {str(network)!r} {problem}")


def _values(value: Any) -> tuple:
    """The values of a key that may be a sweep axis: one, or the tuple of them."""
    return value if isinstance(value, tuple) else (value,)


def _check_calibration(s: Scenario) -> None:
    """The calibration table must exist and match the lanes, drivers and (SUMO) networks."""
    from quicr_traffic.calibration import load_calibration

    digests = timing = None
    if s.sumo is not None:
        from quicr_traffic.calibration import network_digest

        digests = {n: network_digest(s.network_path(n)) for n in s.drivers.count}
        timing = (s.episode.horizon, s.sumo.decision_interval, s.sumo.step_length)
    try:
        load_calibration(s.roads.calibration_path()).check(len(s.roads.weight), s.drivers.count, digests, timing)
    except ConfigError as exc:
        raise ScenarioError(f"[roads].calibration: {exc}") from None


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
    seed: int | None = None,
    epsilon: tuple[float, ...] | None = None,
    alpha: tuple[float, ...] | None = None,
    horizon: tuple[int, ...] | None = None,
) -> Scenario:
    """The scenario with CLI overrides applied (validated again); several values make a sweep axis."""
    if gui is not None and s.sumo is None:
        raise ScenarioError('command-line override: --gui needs a SUMO scenario (model = "sumo")')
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
    if horizon is not None and s.model == "gridworld":
        raise ScenarioError("command-line override: --horizon: the grid world's horizon is [grid].horizon (scaled "
                            "with the agents), not a sweep axis")
    driver_section = s.drivers if drivers is None else DriversSection(tuple(drivers))
    sumo = s.sumo if gui is None else replace(s.sumo, gui=gui)
    try:
        return replace(s, learning=learning, drivers=driver_section, episode=episode, sumo=sumo)
    except ScenarioError as exc:
        raise ScenarioError(f"command-line override: {exc}") from None


#: Optional keys that a resolved scenario lists only when they differ from their default.
_WRITTEN_WHEN_SET: Final = {
    ("learning", "eval_every"), ("learning", "eval_episodes"),
    ("learning", "rule"), ("learning", "lambda_"), ("learning", "first_visit"),
}


def to_toml(s: Scenario, *, relative_to: Path | None = None) -> str:
    """The fully resolved scenario as TOML.

    A packaged SUMO network or calibration table is written as ``package:NAME``; any
    other as an absolute path, or, with ``relative_to``, as a path relative to that
    folder (the results folder, where ``config.toml`` is read back from).
    """
    lines = [f"name = {toml_value(s.name)}", f"model = {toml_value(s.model)}"]
    for name in _SECTIONS:
        section = getattr(s, name)
        if section is None or (s.model == "gridworld" and name in _ROAD_ONLY):
            continue
        lines += ["", f"[{name}]"]
        for f in fields(section):
            value = getattr(section, f.name)
            if (name, f.name) in _WRITTEN_WHEN_SET and value == f.default:
                continue  # so that the scenarios (and digests) of studies without the option stay as they were
            if name == "sumo" and f.name == "network" and not value.startswith(PACKAGED):
                value = str(s.network_path().resolve())
                if relative_to is not None:
                    value = Path(os.path.relpath(value, Path(relative_to).resolve())).as_posix()
            if name == "roads" and f.name == "calibration" and value and not value.startswith(PACKAGED):
                value = str(Path(value).resolve())
                if relative_to is not None:
                    value = Path(os.path.relpath(value, Path(relative_to).resolve())).as_posix()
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
        return '"' + "".join(_TOML_ESCAPES.get(ch, ch if ch.isprintable() or ch == " " else f"\\u{ord(ch):04X}")
                             for ch in value) + '"'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")
