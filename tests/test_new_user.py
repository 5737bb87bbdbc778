"""What a new user trips on (issue 24): starting from a built-in, one-seed output, help, notices."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from quicr_traffic import gridworld, models
from quicr_traffic import scenario as sio
from quicr_traffic.plots import LINESTYLES, learning_curves
from tests.test_cli import assert_ok, assert_user_error, cli


def test_scenarios_show_prints_a_builtin_ready_to_copy_and_run(tmp_path: Path) -> None:
    proc = cli("scenarios", "--show", "sumo_ring", cwd=tmp_path)
    assert_ok(proc)
    first, second = proc.stdout.splitlines()[:2]
    assert first.startswith("# Seed paper Fig. 8 on real traffic")
    assert second.startswith("# the built-in 'sumo_ring', from ") and second.endswith("sumo_ring.toml")
    copy = tmp_path / "elsewhere" / "mine.toml"
    copy.parent.mkdir()
    copy.write_text(proc.stdout)
    # Saved anywhere, it is the built-in: shipped files are named package:NAME, not relative paths.
    assert sio.load(copy).digest() == sio.builtin("sumo_ring").digest()
    assert 'network = "package:ring9_n{drivers}.net.xml"' in proc.stdout


def test_scenarios_show_of_an_unknown_name_lists_the_builtins(tmp_path: Path) -> None:
    assert_user_error(cli("scenarios", "--show", "nope", cwd=tmp_path), "--show: no built-in scenario 'nope'",
                      "traffic_50")


def test_the_scenarios_table_keeps_its_columns_aligned(tmp_path: Path) -> None:
    proc = cli("scenarios", cwd=tmp_path)
    assert_ok(proc)
    lines = proc.stdout.splitlines()
    start = lines[0].index("description")
    names = {p.stem for p in sio.builtin_paths()}
    assert {line.split()[0] for line in lines[1:]} == names
    for line in lines[1:]:
        assert line[start - 2:start] == "  " and line[start] != " ", line  # long driver lists fit their column


#: A small abstract study on the numpy engine (no kernel to compile in a fresh checkout).
SMALL = """
name = "small"
[drivers]
count = 20
[learning]
algorithms = ["quicr"]
episodes = 10
seeds = 1
engine = "numpy"
"""


def test_a_one_seed_run_prints_no_spread(tmp_path: Path) -> None:
    (tmp_path / "small.toml").write_text(SMALL)
    proc = cli("run", "small.toml", "--no-plots", "--workers", "1", "--out", tmp_path / "out", cwd=tmp_path)
    assert_ok(proc)
    row = next(line for line in proc.stdout.splitlines() if line.startswith("abstract"))
    assert "± n/a" in row and "± 0.000" not in row


def test_help_names_what_each_option_is_for(tmp_path: Path) -> None:
    run = cli("run", "--help", cwd=tmp_path).stdout
    assert "abstract scenarios: save" not in run and "road models (abstract and SUMO)" in run
    for command in ("plot", "analyze"):
        text = cli(command, "--help", cwd=tmp_path).stdout
        assert "a results directory written by quicr-traffic run" in text


def test_an_uncalibrated_ring_gets_a_notice_that_names_the_fix() -> None:
    ring = sio.builtin("sumo_ring", calibration=False)  # the exponential utility on a SUMO ring
    (note,) = models.get("sumo").notices(ring)
    assert "quicr-traffic calibrate" in note and "above 1" in note
    assert models.get("sumo").notices(sio.builtin("sumo_ring")) == ()  # calibrated: nothing to say
    assert models.get("sumo").notices(sio.builtin("sumo_highway")) == ()  # a highway in free flow


def test_analyze_says_not_run_for_a_learner_without_runs(tmp_path: Path) -> None:
    out = tmp_path / "out"
    (tmp_path / "small.toml").write_text(SMALL)
    assert_ok(cli("run", "small.toml", "--no-plots", "--workers", "1", "--out", out, cwd=tmp_path))
    proc = cli("analyze", out, "--starts", "2", "--alignment-episodes", "5", "--no-plots", cwd=tmp_path)
    assert_ok(proc)
    local = next(line for line in proc.stdout.splitlines() if line.strip().startswith("local"))
    assert local.rstrip().endswith("not run") and "nan" not in proc.stdout


def test_learners_whose_curves_coincide_are_drawn_apart() -> None:
    # Local Q and QUICR learn the same for the first episodes of a short run: their lines
    # must differ in more than colour, and so must DL's.
    episodes = pd.DataFrame([
        {"model": "abstract", "algorithm": a, "drivers": 50, "seed": 0, "episode": e, "global_reward": 1.0,
         "optimum": 2.0, "performance": 0.5}
        for a in ("local", "quicr", "dl") for e in range(5)
    ])
    fig = learning_curves(episodes)
    styles = {line.get_label(): line.get_linestyle() for line in fig.axes[0].get_lines()}
    assert len({styles["Local Q"], styles["QUICR"], styles["DL"]}) == 3
    assert LINESTYLES["local"] != LINESTYLES["quicr"] != LINESTYLES["dl"]


def test_the_grid_worlds_docstring_names_the_default_state() -> None:
    assert "(step, square)" in gridworld.__doc__ and "observe_time" in gridworld.__doc__


def test_analyze_on_a_grid_world_folder_is_one_clear_line(tmp_path: Path) -> None:
    (tmp_path / "grid.toml").write_text(
        'name = "grid"\nmodel = "gridworld"\n[drivers]\ncount = 8\n[learning]\nalgorithms = ["quicr"]\n'
        'episodes = 3\nseeds = 1\nengine = "numpy"\n[grid]\nside = 6\nhorizon = 4\nreference_agents = 8\n')
    assert_ok(cli("run", "grid.toml", "--no-plots", "--workers", "1", "--out", tmp_path / "out", cwd=tmp_path))
    assert_user_error(cli("analyze", tmp_path / "out", cwd=tmp_path), "analyze studies the road models",
                      "'gridworld'")


def test_a_policy_plays_on_a_scenario_given_by_name() -> None:
    import numpy as np

    from quicr_traffic.policy import Policy, evaluate

    s = sio.builtin("traffic_50")
    problem = s.problem(50)
    policy = Policy(np.zeros((50, problem.horizon, problem.states, problem.actions)), "quicr", problem, {})
    np.testing.assert_array_equal(evaluate(policy, 2, scenario="traffic_50"), evaluate(policy, 2, scenario=s))
