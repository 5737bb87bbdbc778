"""Scenario files: loading, validation, the TOML round trip and overrides."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quicr_traffic import models
from quicr_traffic import scenario as sio
from quicr_traffic.errors import ConfigError, ScenarioError
from quicr_traffic.learners import ALGORITHMS, RULES, TRACE_RULES

REPO = Path(__file__).resolve().parents[1]
SHIPPED = sorted((REPO / "scenarios").glob("*.toml"))


def test_scenarios_are_shipped():
    assert {p.stem for p in SHIPPED} >= {"traffic_50", "traffic_scaling", "single_step", "sumo_highway"}
    # builtin_paths() finds exactly the repository's files when the package is not installed.
    assert {p.stem for p in sio.builtin_paths()} == {p.stem for p in SHIPPED}


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_every_shipped_scenario_loads_and_round_trips(path):
    s = sio.load(path)
    assert s.source == path
    assert s.model in models.names()
    assert s.learning.episodes >= 1 and s.learning.seeds >= 1
    assert len(s.roads.capacity) == len(s.roads.weight) > 0
    assert set(s.learning.algorithms) <= set(ALGORITHMS)
    assert (s.sumo is not None) == (s.model == "sumo")

    text = sio.to_toml(s)
    again = sio.loads(text, source=path)
    assert again == s
    if s.sumo is not None:
        # A shipped scenario names a shipped network, and writes it package-relative.
        assert s.sumo.network.startswith(sio.PACKAGED) and f'network = "{s.sumo.network}"' in text
        # (A ring scenario's network names its driver count: ring9_n{drivers}.)
        assert again.sumo.network_path() == s.sumo.network_path()
        assert all(s.sumo.network_path(n).is_file() for n in s.drivers.count)
    assert again.digest() == s.digest()
    # Writing is a fixed point: the resolved text reproduces itself.
    assert sio.to_toml(again) == text


def test_sumo_scenario_round_trips_to_an_equal_object():
    s = sio.builtin("sumo_highway")
    assert sio.loads(sio.to_toml(s), source=s.source) == s


def test_builtin_traffic_50():
    s = sio.builtin("traffic_50")
    assert s.name == "traffic-50"
    assert s.model == "abstract"
    assert s.drivers.count == (50,)
    assert s.episode.kind == "multi-step" and s.episode.horizon == 8
    assert s.learning.algorithms == ("q", "local", "quicr", "dl")
    assert (s.learning.episodes, s.learning.seeds, s.learning.seed) == (2000, 30, 0)
    assert s.roads.capacity == (167, 83, 33, 17, 9, 17, 33, 83, 167)
    assert s.roads.weight == (1, 5, 10, 1, 5, 10, 1, 5, 10)
    assert s.sumo is None
    assert sio.builtin(sio.DEFAULT_SCENARIO) == s
    # Capacities scale with drivers / reference_drivers (500).
    assert s.roads.road_set(500).capacity[0] == pytest.approx(167)
    assert s.roads.road_set(50).capacity[0] == pytest.approx(16.7)


def test_builtin_unknown_name_lists_the_builtins():
    with pytest.raises(ScenarioError) as info:
        sio.builtin("traffic_51")
    message = str(info.value)
    assert "'traffic_51'" in message
    for stem in ("traffic_50", "traffic_scaling", "single_step"):
        assert stem in message


def test_scenario_error_is_a_value_error():
    # The CLI catches QuicrError; library users may catch ValueError.
    assert issubclass(ScenarioError, ConfigError) and issubclass(ScenarioError, ValueError)


def test_digest_depends_on_content_not_on_source():
    a = sio.loads(sio.to_toml(sio.builtin("traffic_50")), source=Path("/somewhere/a.toml"))
    b = sio.loads(sio.to_toml(sio.builtin("traffic_50")), source=None)
    assert a == b and a.digest() == b.digest()
    c = sio.with_overrides(a, seeds=3)
    assert c.digest() != a.digest()


def test_minimal_file_takes_the_documented_defaults():
    s = sio.loads('name = "tiny"\n')
    assert s == dataclasses.replace(sio.Scenario(), name="tiny")
    assert s.learning.engine == "numba" and s.roads.reference_drivers == 500


def test_integers_in_float_lists_are_accepted_and_stored_as_floats():
    s = sio.loads("[roads]\ncapacity = [10, 20.5]\nweight = [1, 2]\n")
    assert s.roads.capacity == (10.0, 20.5)
    assert all(isinstance(c, float) for c in s.roads.capacity + s.roads.weight)


def test_single_driver_count_may_be_a_scalar():
    assert sio.loads("[drivers]\ncount = 40\n").drivers.count == (40,)
    assert sio.loads("[drivers]\ncount = [40, 100]\n").drivers.count == (40, 100)


# --------------------------------------------------------------------------- validation (library level)

BAD = {
    "unknown_key": ("[roads]\ncapacty = [1, 2]\n", ["[roads].capacty", "capacity"]),
    "unknown_top_key": ('nmae = "x"\n', ["'nmae'"]),
    "wrong_type": ('[learning]\nepisodes = "ten"\n', ["[learning].episodes", "'ten'", "integer"]),
    "bool_for_int": ("[learning]\nseeds = true\n", ["[learning].seeds", "True"]),
    "capacity_zero": ("[roads]\ncapacity = [1, 0]\nweight = [1, 1]\n", ["[roads].capacity", "> 0"]),
    "capacity_negative": ("[roads]\ncapacity = [-1, 3]\nweight = [1, 1]\n", ["[roads].capacity"]),
    "length_mismatch": ("[roads]\ncapacity = [1, 2, 3]\nweight = [1, 2]\n", ["[roads].weight", "[roads].capacity"]),
    "unknown_algorithm": ('[learning]\nalgorithms = ["q", "sarsa"]\n', ["[learning].algorithms", "'sarsa'"]),
    "duplicate_algorithm": ('[learning]\nalgorithms = ["q", "q"]\n', ["[learning].algorithms", "distinct"]),
    "episodes_zero": ("[learning]\nepisodes = 0\n", ["[learning].episodes", "0"]),
    "epsilon_range": ("[learning]\nepsilon = 1.5\n", ["[learning].epsilon", "1.5"]),
    "alpha_zero": ("[learning]\nalpha = 0\n", ["[learning].alpha"]),
    "empty_driver_list": ("[drivers]\ncount = []\n", ["[drivers].count"]),
    "duplicate_drivers": ("[drivers]\ncount = [20, 20]\n", ["[drivers].count", "distinct"]),
    "single_step_horizon": ('[episode]\nkind = "single-step"\nhorizon = 8\n', ["[episode].horizon"]),
    "unknown_kind": ('[episode]\nkind = "many-step"\n', ["[episode].kind", "many-step"]),
    "unknown_model": ('model = "carla"\n', ["model", "carla"]),
    "section_not_table": ("roads = 3\n", ["[roads]"]),
    "sumo_table_for_abstract": ('[sumo]\nedge = "highway"\n', ["[sumo]"]),
    "malformed": ("[learning\nepisodes = 1\n", ["malformed TOML"]),
}


@pytest.mark.parametrize("case", BAD, ids=list(BAD))
def test_bad_scenario_text_names_file_and_key(case, tmp_path):
    text, needles = BAD[case]
    path = tmp_path / f"{case}.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        sio.load(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    assert "\n" not in message
    for needle in needles:
        assert needle in message


def test_loads_without_source_says_scenario():
    with pytest.raises(ScenarioError, match=r"^<scenario>: \[learning\]\.episodes"):
        sio.loads("[learning]\nepisodes = 0\n")


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="not found") as info:
        sio.load(tmp_path / "nope.toml")
    assert "nope.toml" in str(info.value)


def test_directory_instead_of_file(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read"):
        sio.load(tmp_path)


def test_constructing_an_invalid_scenario_directly_raises():
    with pytest.raises(ScenarioError, match=r"\[learning\]\.seeds"):
        sio.Scenario(learning=sio.LearningSection(seeds=0))


# --------------------------------------------------------------------------- overrides


def test_with_overrides_applies_each_value():
    base = sio.builtin("traffic_50")
    s = sio.with_overrides(base, seeds=3, episodes=25, drivers=(20, 40), algorithms=("dl", "local"))
    assert s.learning.seeds == 3
    assert s.learning.episodes == 25
    assert s.drivers.count == (20, 40)
    assert s.learning.algorithms == ("dl", "local")
    # Everything else is untouched, and the original is unchanged (frozen).
    assert s.roads == base.roads and s.episode == base.episode
    assert (s.learning.epsilon, s.learning.alpha, s.learning.seed) == (0.05, 0.5, 0)
    assert base.learning.seeds == 30 and base.drivers.count == (50,)
    # An override that changes nothing gives an equal scenario.
    assert sio.with_overrides(base) == base
    # And the result round-trips like any scenario.
    assert sio.loads(sio.to_toml(s)) == s


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        ({"seeds": 0}, "[learning].seeds"),
        ({"episodes": 0}, "[learning].episodes"),
        ({"drivers": (0,)}, "[drivers].count"),
        ({"drivers": (20, 20)}, "[drivers].count"),
        ({"algorithms": ("q", "nope")}, "[learning].algorithms"),
        ({"algorithms": ()}, "[learning].algorithms"),
    ],
)
def test_with_overrides_revalidates(overrides, key):
    with pytest.raises(ScenarioError) as info:
        sio.with_overrides(sio.builtin("traffic_50"), **overrides)
    message = str(info.value)
    assert message.startswith("command-line override: ")
    assert key in message


def test_with_overrides_rejects_an_empty_driver_list():
    with pytest.raises(ScenarioError, match=r"\[drivers\]\.count"):
        sio.with_overrides(sio.builtin("traffic_50"), drivers=())


# --------------------------------------------------------------------------- round trip, property-based

# A name is one safe folder name (results/<name>): printable, no slash or backslash, not "", "." or "..".
_names = st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=0x2FFF, blacklist_categories=("Cs", "Cc")),
                 min_size=1, max_size=20).filter(
    lambda n: n.strip() and n not in (".", "..") and "/" not in n and "\\" not in n and n.isprintable())
_positive = st.floats(min_value=1e-6, max_value=1e6, allow_nan=False, allow_infinity=False)
_nonneg = st.floats(min_value=0.0, max_value=1e6, allow_nan=False, allow_infinity=False)


@st.composite
def scenarios(draw):
    m = draw(st.integers(1, 9))
    kind = draw(st.sampled_from(["multi-step", "single-step"]))
    return sio.Scenario(
        name=draw(_names),
        roads=sio.RoadsSection(
            capacity=tuple(draw(st.lists(_positive, min_size=m, max_size=m))),
            # At least one weight > 0: with every weight 0, G* = 0 and the scenario is refused.
            weight=tuple(draw(st.lists(_nonneg, min_size=m, max_size=m).filter(lambda ws: any(w > 0 for w in ws)))),
            scale_capacity=draw(st.booleans()),
            reference_drivers=draw(st.integers(1, 10_000)),
        ),
        drivers=sio.DriversSection(tuple(draw(st.lists(st.integers(1, 1000), min_size=1, max_size=4, unique=True)))),
        episode=sio.EpisodeSection(kind=kind, horizon=1 if kind == "single-step" else draw(st.integers(1, 20))),
        learning=sio.LearningSection(
            algorithms=tuple(draw(st.lists(st.sampled_from(ALGORITHMS), min_size=1, unique=True))),
            episodes=draw(st.integers(1, 10**6)),
            epsilon=draw(st.floats(0.0, 1.0)),
            alpha=draw(st.floats(0.0, 1.0, exclude_min=True)),
            seeds=draw(st.integers(1, 1000)),
            seed=draw(st.integers(0, 2**63 - 1)),
            engine=draw(st.sampled_from(["numba", "numpy"])),
            **draw(_rules()),
        ),
    )


@st.composite
def _rules(draw) -> dict:
    """``rule`` with the keys it reads: ``lambda`` for the trace rules, ``first_visit`` for Monte Carlo."""
    rule = draw(st.sampled_from(list(RULES)))
    keys = {"rule": rule}
    if rule in TRACE_RULES:
        keys["lambda_"] = draw(st.floats(0.0, 1.0))
    if rule == "monte_carlo":
        keys["first_visit"] = draw(st.booleans())
    return keys


@settings(max_examples=150, deadline=None, database=None)
@given(scenarios())
def test_to_toml_loads_round_trip_is_exact(s):
    text = sio.to_toml(s)
    again = sio.loads(text)
    assert again == s
    assert again.digest() == s.digest()
    assert sio.to_toml(again) == text


@settings(max_examples=300, deadline=None, database=None)
@given(st.one_of(st.text(), st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=126))))
def test_a_toml_string_is_escaped_character_by_character(text):
    # toml_value writes a string with nothing to escape at once; it must be the escaping loop's text.
    escaped = "".join(sio._TOML_ESCAPES.get(ch, ch if ch.isprintable() or ch == " " else f"\\u{ord(ch):04X}")
                      for ch in text)
    assert sio.toml_value(text) == f'"{escaped}"'
    assert sio.toml_value("a\\b\"c d") == '"a\\\\b\\"c d"'


def test_digest_survives_the_round_trip_with_default_roads():
    s = sio.loads('name = "defaults"\n')
    again = sio.loads(sio.to_toml(s))
    assert again == s  # (holds: 167 == 167.0)
    assert again.digest() == s.digest()


@pytest.mark.parametrize("name", ["two\nlines", "bell\x07", "del\x7f", "nul\x00"])
def test_names_with_control_characters_are_refused(name):
    # TOML can spell them (escapes), but the name is the output folder results/<name>, and a
    # newline in it broke resuming: refused, naming the key and the character.
    escaped = "".join(c if c.isprintable() else f"\\u{ord(c):04x}" for c in name)
    with pytest.raises(ScenarioError, match=r"^<scenario>: name: expected one safe folder name") as info:
        sio.loads(f'name = "{escaped}"\n')
    assert repr(next(c for c in name if not c.isprintable())) in str(info.value)


def test_gui_override_sets_the_sumo_table_and_is_refused_for_the_abstract_model() -> None:
    sumo = sio.builtin("sumo_highway")
    assert sumo.sumo.gui is False
    assert sio.with_overrides(sumo, gui=True).sumo.gui is True
    with pytest.raises(ScenarioError, match="--gui needs a SUMO scenario"):
        sio.with_overrides(sio.builtin("traffic_50"), gui=True)


# --------------------------------------------------------------------------- [learning] rule, lambda, first_visit


def test_default_rule_is_q_and_is_not_written():
    s = sio.builtin("traffic_50")
    assert (s.learning.rule, s.learning.lambda_, s.learning.first_visit) == ("q", 0.9, False)
    text = sio.to_toml(s)
    # Existing scenarios, and the digests of their results, stay exactly as they were.
    assert "rule" not in text and "lambda" not in text and "first_visit" not in text


def test_rule_keys_load_and_are_written_when_set():
    s = sio.loads('[learning]\nrule = "q_lambda"\nlambda = 0.0\n')
    assert (s.learning.rule, s.learning.lambda_) == ("q_lambda", 0.0)
    config = s.learning_config()
    assert (config.rule, config.lam, config.first_visit) == ("q_lambda", 0.0, False)
    text = sio.to_toml(s)
    assert 'rule = "q_lambda"' in text and "lambda = 0.0" in text and "lambda_" not in text
    assert sio.loads(text) == s
    mc = sio.loads('[learning]\nrule = "monte_carlo"\nfirst_visit = true\n')
    assert mc.learning_config().first_visit is True
    assert "first_visit = true" in sio.to_toml(mc)
    assert sio.loads('[learning]\nrule = "sarsa"\n').digest() != sio.loads("").digest()
    # Every model takes every rule.
    grid = sio.loads('model = "gridworld"\n[learning]\nrule = "td_lambda"\nlambda = 0.3\nalgorithms = ["q"]\n')
    assert (grid.learning_config().rule, grid.learning_config().lam) == ("td_lambda", 0.3)


@pytest.mark.parametrize(
    "text, needles",
    [
        ('[learning]\nrule = "td0"\n', ["[learning].rule", "one of q, sarsa, q_lambda, td_lambda, monte_carlo", "'td0'"]),
        ("[learning]\nrule = 1\n", ["[learning].rule", "a string"]),
        ('[learning]\nrule = "q_lambda"\nlambda = 1.5\n', ["[learning].lambda", "[0, 1]", "1.5"]),
        ('[learning]\nrule = "q_lambda"\nlambda = -0.1\n', ["[learning].lambda", "[0, 1]"]),
        ('[learning]\nrule = "td_lambda"\nlambda = "high"\n', ["[learning].lambda", "a number"]),
        ('[learning]\nrule = "sarsa"\nlambda = 0.5\n', ["[learning].lambda", "q_lambda or td_lambda", "'sarsa'"]),
        ("[learning]\nlambda = 0.5\n", ["[learning].lambda", "'q'"]),
        ('[learning]\nrule = "monte_carlo"\nfirst_visit = 1\n', ["[learning].first_visit", "true or false"]),
        ('[learning]\nrule = "q_lambda"\nfirst_visit = true\n', ["[learning].first_visit", "monte_carlo"]),
        ('[learning]\nlambda_ = 0.5\n', ["unknown key [learning].lambda_"]),
    ],
)
def test_bad_rule_keys_name_the_key(text, needles):
    with pytest.raises(ScenarioError) as info:
        sio.loads(text)
    message = str(info.value)
    assert "\n" not in message
    for needle in needles:
        assert needle in message, f"{needle!r} not in {message!r}"


def test_sumo_takes_every_rule():
    s = sio.loads('model = "sumo"\n[learning]\nrule = "monte_carlo"\neval_every = 3\n')
    assert (s.learning_config().rule, s.learning.eval_every) == ("monte_carlo", 3)


def test_a_lambda_written_out_with_a_rule_without_traces_is_refused_even_at_its_default():
    # lambda = 0.9 is the default, so the section alone could not tell it was asked for;
    # rule = "sarsa" with it ran Sarsa(0) without a word.
    with pytest.raises(ScenarioError, match=r"\[learning\]\.lambda: only used with rule = .*not 'sarsa'"):
        sio.loads('[learning]\nrule = "sarsa"\nlambda = 0.9\n')
    assert sio.loads('[learning]\nrule = "td_lambda"\nlambda = 0.9\n').learning.lambda_ == 0.9


def test_watching_a_sumo_run_in_the_gui_is_not_part_of_its_digest():
    s = sio.builtin("sumo_highway")
    watched = sio.with_overrides(s, gui=True)
    assert watched.digest() == s.digest() and watched.study_digest() == s.study_digest()
    assert "gui = true" in sio.to_toml(watched)  # config.toml still says how it ran
