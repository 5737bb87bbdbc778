"""Bad configuration values raise ConfigError naming the key (real files, real libsumo)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quicr_traffic.errors import ConfigError
from quicr_traffic.sumo import SumoConfig, SumoHighway


def test_missing_network_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="network") as info:
        SumoConfig(network=tmp_path / "nope.net.xml")
    assert "nope.net.xml" in str(info.value)


@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), "10"])
def test_decision_interval_must_be_positive(highway3: Path, value: object) -> None:
    with pytest.raises(ConfigError, match="decision_interval"):
        SumoConfig(network=highway3, decision_interval=value)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "key, value",
    [
        ("lane_change_duration", 0.0),
        ("step_length", -0.5),
        ("background_vehicles", -1),
        ("background_vehicles", 1.5),
        ("start_region", 0.0),
        ("route", ()),
        ("route", ("highway", "")),
        ("route", "highway"),
        ("gui", "yes"),
    ],
)
def test_other_bad_values_name_their_key(highway3: Path, key: str, value: object) -> None:
    with pytest.raises(ConfigError, match=key):
        SumoConfig(network=highway3, **{key: value})  # type: ignore[arg-type]


def test_decision_interval_must_be_a_multiple_of_step_length(highway3: Path) -> None:
    with pytest.raises(ConfigError, match="decision_interval: 10.0 s is not a whole multiple"):
        SumoConfig(network=highway3, decision_interval=10.0, step_length=0.3)
    with pytest.raises(ConfigError, match="decision_interval"):
        SumoConfig(network=highway3, decision_interval=0.5, step_length=1.0)
    assert SumoConfig(network=highway3, decision_interval=10.0, step_length=0.1).steps_per_decision == 100


def test_string_path_is_accepted(highway3: Path) -> None:
    assert SumoConfig(network=str(highway3)).network == highway3  # type: ignore[arg-type]


def test_network_with_fewer_lanes_than_roads(highway3: Path) -> None:
    with pytest.raises(ConfigError) as info:
        SumoHighway(SumoConfig(network=highway3), roads=9, drivers=5, seed=1)
    msg = str(info.value)
    assert "network/route" in msg and "3 lanes" in msg and "fewer than the 9 roads" in msg


def test_unknown_edge(highway3: Path) -> None:
    with pytest.raises(ConfigError, match="route: 'ring' is not an edge"):
        SumoHighway(SumoConfig(network=highway3, route=("ring",)), roads=3, drivers=5, seed=1)


def test_malformed_network_is_a_config_error_not_a_crash(tmp_path: Path) -> None:
    # libsumo 1.28 segfaults on this file; the backend must refuse it before SUMO starts.
    bad = tmp_path / "bad.net.xml"
    bad.write_text('<net><edge id="highway"')
    with pytest.raises(ConfigError, match="network"):
        SumoHighway(SumoConfig(network=bad), roads=3, drivers=5, seed=1)


@pytest.mark.parametrize("key, kwargs", [("roads", {"roads": 0}), ("drivers", {"drivers": 0}), ("seed", {"seed": -1})])
def test_bad_constructor_arguments(highway3: Path, key: str, kwargs: dict[str, int]) -> None:
    args = {"roads": 3, "drivers": 5, "seed": 1} | kwargs
    with pytest.raises(ConfigError, match=key):
        SumoHighway(SumoConfig(network=highway3), **args)


def test_bad_lanes_arguments(highway3: Path) -> None:
    with SumoHighway(SumoConfig(network=highway3), roads=3, drivers=4, seed=1) as hw:
        with pytest.raises(ConfigError, match="start_lanes: lane 3"):
            hw.reset(np.array([0, 1, 2, 3]), episode_seed=1)
        with pytest.raises(ConfigError, match=r"start_lanes: expected shape \(4,\)"):
            hw.reset(np.array([0, 1]), episode_seed=1)
        hw.reset(np.array([0, 1, 2, 1]), episode_seed=1)
        with pytest.raises(ConfigError, match="target_lanes"):
            hw.step(np.array([0.5, 1, 2, 1]))
        with pytest.raises(ConfigError, match="target_lanes: lane -1"):
            hw.step(np.array([-1, 1, 2, 1]))


def test_import_does_not_load_sumo() -> None:
    code = (
        "import sys, quicr_traffic, quicr_traffic.sumo\n"
        "bad = [m for m in ('libsumo', 'traci', 'sumolib') if m in sys.modules]\n"
        "print(bad)\n"
        "sys.exit(1 if bad else 0)\n"
    )
    root = Path(__file__).resolve().parents[2]
    done = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
