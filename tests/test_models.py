"""The model protocol and registry: the built-ins satisfy it, and a model from outside plugs in."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from quicr_traffic import models
from quicr_traffic import scenario as sio
from quicr_traffic.errors import ConfigError, ScenarioError

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent

TINY = """
name = "tiny-study"
model = "tiny"

[drivers]
count = [6, 9]

[learning]
algorithms = ["q", "quicr"]
episodes = 30
seeds = 3
engine = "numpy"

[tiny]
roads = 3
capacity = 2.0
"""


@pytest.mark.parametrize("name", models.BUILTIN)
def test_every_builtin_model_satisfies_the_protocol(name):
    model = models.get(name)
    assert isinstance(model, models.Model)
    assert model.name == name
    assert (model.section is None) == (model.options is None)
    assert set(model.reads) <= {"roads", "episode"}


def test_a_models_table_belongs_to_it_alone():
    assert models.section_owners() == {"sumo": "sumo", "grid": "gridworld"} or set(models.section_owners()) >= {
        "sumo", "grid"}
    with pytest.raises(ScenarioError, match=r'\[grid\]: only allowed with model = "gridworld"'):
        sio.loads('model = "abstract"\n[grid]\nside = 5\n')
    with pytest.raises(ScenarioError, match=r'\[roads\]: not used with model = "gridworld"; it is set in \[grid\]'):
        sio.loads('model = "gridworld"\n[roads]\ncapacity = [1.0]\nweight = [1.0]\n')


def test_an_unknown_model_is_refused_with_the_names():
    with pytest.raises(ScenarioError, match=r"model: expected one of abstract, sumo, gridworld.*got 'nope'"):
        sio.loads('model = "nope"\n')
    with pytest.raises(ConfigError, match="no model 'nope'"):
        models.get("nope")


def test_register_refuses_a_taken_name_and_an_object_that_is_no_model():
    class Impostor:
        name = "abstract"

    with pytest.raises(ConfigError, match="is not a model"):
        models.register(Impostor())
    with pytest.raises(ConfigError, match="exists already"):
        models.register(type(models.get("abstract"))())


def test_the_model_reaches_its_table_under_its_name():
    s = sio.builtin("grid_edge_40")
    assert s.grid is s.options and s.sumo is None
    with pytest.raises(AttributeError):
        s.no_such_table  # noqa: B018


def test_a_model_from_outside_the_package_registers_itself_and_runs_through_the_cli(tmp_path):
    scenario = tmp_path / "tiny.toml"
    scenario.write_text(TINY)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), str(REPO)])}
    command = [sys.executable, "-m", "quicr_traffic.cli", "run", "--plugin", "tiny_model", str(scenario),
               "--out", str(out), "--workers", "2", "--no-plots"]
    proc = subprocess.run(command, capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    episodes = pd.read_parquet(out / "episodes.parquet")
    assert set(episodes["model"]) == {"tiny"}
    assert len(episodes) == 2 * 2 * 3 * 30  # algorithms x driver counts x seeds x episodes
    assert [c for c in episodes.columns if c.startswith("k_")] == ["k_0", "k_1", "k_2"]
    assert (episodes[["k_0", "k_1", "k_2"]].sum(axis=1) == episodes["drivers"]).all()
    assert (episodes["performance"] <= 1 + 1e-12).all() and (episodes["performance"] > 0).all()
    assert "[tiny]" in (out / "config.toml").read_text()
    # Resuming reads the folder back through the registry: nothing left to do, same table.
    again = subprocess.run(command, capture_output=True, text=True, env=env, timeout=300)
    assert again.returncode == 0, again.stderr[-3000:]
    pd.testing.assert_frame_equal(pd.read_parquet(out / "episodes.parquet"), episodes)


def test_without_its_plugin_the_model_is_unknown_in_one_line(tmp_path):
    scenario = tmp_path / "tiny.toml"
    scenario.write_text(TINY)
    proc = subprocess.run([sys.executable, "-m", "quicr_traffic.cli", "run", str(scenario), "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "model: expected one of" in proc.stderr
    assert not (tmp_path / "out").exists()
