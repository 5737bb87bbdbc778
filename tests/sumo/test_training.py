"""Learning on real SUMO: the shared learner and reward layer, SUMO lanes as the state.

libsumo holds one simulation per process; every run here opens and closes its own.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from quicr_traffic import scenario as scenario_io
from quicr_traffic.tables import SUMO_COLUMNS
from quicr_traffic.tasks import Task
from quicr_traffic.experiment import execute_task
from quicr_traffic.learners import DRAW_CHUNK, LearningConfig, play_episode, trial_generators
from quicr_traffic.rewards import SCHEME_CODES, agent_rewards, reward_tables
from quicr_traffic.road import SHIFT_DOWN, SHIFT_UP, STAY
from quicr_traffic.sumo import SumoHighway
from quicr_traffic.sumo.training import run_sumo, sumo_seeds

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "scenarios" / "sumo_highway.toml"


def small(drivers: int, episodes: int, **learning) -> scenario_io.Scenario:
    s = scenario_io.with_overrides(scenario_io.load(SCENARIO), episodes=episodes, seeds=1, drivers=(drivers,))
    return replace(s, learning=replace(s.learning, **learning)) if learning else s


def test_actions_map_to_lanes_including_both_edges() -> None:
    s = small(3, 1)
    problem = s.problem(3)
    with SumoHighway(s.sumo.config(), roads=9, drivers=3, seed=5) as hw:
        lanes = hw.reset(np.array([0, 4, 8]), episode_seed=3, start_positions=np.array([100.0, 400.0, 700.0]))
        # Down off lane 0 and up off lane 8 are stays; lane 4 shifts up.
        target = problem.next_road[lanes, [SHIFT_DOWN, SHIFT_UP, SHIFT_UP]]
        np.testing.assert_array_equal(target, [0, 5, 8])
        step = hw.step(target)
        np.testing.assert_array_equal(step.lanes, [0, 5, 8])
        assert (step.requested, step.completed) == (1, 1)
        # Up from 0, down from 5, stay on 8.
        step = hw.step(problem.next_road[step.lanes, [SHIFT_UP, SHIFT_DOWN, STAY]])
        np.testing.assert_array_equal(step.lanes, [1, 4, 8])
        assert (step.requested, step.completed) == (2, 2)


def test_uncongested_sumo_run_reproduces_the_abstract_run_exactly() -> None:
    # Nine spread-out vehicles: while every requested change completes, SUMO's lanes are
    # the abstract model's roads and both paths must agree bit for bit. (A rare change
    # that SUMO does not complete in time ends the comparison: from then on the lanes,
    # and so the learners, legitimately differ. With this seed's stream that happens
    # once, in episode 18 of 40, 1 change of 1,240.)
    s = small(9, 40)
    table, version = run_sumo(s, "dl", 9, 0)
    assert version.startswith("SUMO ")
    incomplete = np.flatnonzero(table["requested_shifts"] != table["completed_shifts"])
    exact = int(incomplete[0]) if incomplete.size else len(table)
    assert exact >= 10
    assert table["requested_shifts"][:exact].sum() > 100
    abstract = replace(s, model="abstract", options=None)
    (reference,) = execute_task(Task(scenario_io.to_toml(abstract), "dl", 9, (0,))).tables.values()
    occupancy = [f"k_{j}" for j in range(9)]
    pd.testing.assert_frame_equal(table[occupancy][:exact], reference[occupancy][:exact])
    np.testing.assert_array_equal(table["global_reward"][:exact], reference["global_reward"][:exact])
    np.testing.assert_array_equal(table["performance"][:exact], reference["performance"][:exact])


def test_sumo_counts_give_the_same_rewards_as_the_abstract_reward_layer() -> None:
    s = small(50, 1)
    problem = s.problem(50)
    capacity, weight = problem.roads.arrays()
    tables = reward_tables(50, capacity, weight)
    (generator,) = trial_generators(0, [0])
    draws = generator.random((DRAW_CHUNK, 50, problem.horizon + 1))
    with SumoHighway(s.sumo.config(), roads=9, drivers=50, seed=7) as hw:
        counted = []

        def move(t, requested):
            step = hw.step(requested)
            counted.append(step.occupancy)
            return step.lanes

        for scheme in ("global", "local", "quicr", "dl"):
            q = np.zeros((50, problem.horizon, problem.states, problem.actions))
            played = play_episode(
                q, draws[0], problem, LearningConfig(), SCHEME_CODES[scheme], tables,
                start=lambda lanes: hw.reset(lanes, episode_seed=11), move=move,
            )
            sumo_k = counted[-1]
            np.testing.assert_array_equal(played.occupancy, sumo_k)
            expected = agent_rewards(scheme, played.roads[:, -1], played.roads[:, -2], capacity, weight, k=sumo_k)
            np.testing.assert_array_equal(played.rewards, expected)


def test_congested_run_records_blocked_shifts_and_traffic_measures() -> None:
    s = small(200, 3)
    table, _ = run_sumo(s, "quicr", 200, 0)
    assert len(table) == 3
    for column in SUMO_COLUMNS:
        assert column in table.columns
    # The 8 km highway is long enough for 8 decisions: nobody leaves.
    assert (table["missing"] == 0).all() and (table["arrived"] == 0).all()
    assert (table["completed_shifts"] <= table["requested_shifts"]).all()
    assert table["requested_shifts"].sum() > 0
    assert (table["mean_speed"] > 5).all() and (table["mean_speed"] < 31).all()
    assert (table["collisions"] >= 0).all() and (table["teleports"] >= 0).all()
    assert (table[[f"k_{j}" for j in range(9)]].sum(axis=1) == 200).all()


def test_same_seed_same_table_and_sumo_seeds_derive_from_the_run_seed() -> None:
    s = small(30, 4)
    first, _ = run_sumo(s, "local", 30, 1)
    second, _ = run_sumo(s, "local", 30, 1)
    pd.testing.assert_frame_equal(first, second)
    other, _ = run_sumo(s, "local", 30, 2)
    assert not first["global_reward"].equals(other["global_reward"])
    np.testing.assert_array_equal(sumo_seeds(0, 1, 4), sumo_seeds(0, 1, 4))
    assert not np.array_equal(sumo_seeds(0, 1, 4), sumo_seeds(1, 1, 4))
    assert sumo_seeds(0, 1, 4).max() < 2**31


def test_cli_runs_the_sumo_scenario_end_to_end(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "quicr_traffic.cli", "run", str(SCENARIO), "--out", str(out),
         "--seeds", "1", "--episodes", "3", "--algorithms", "quicr,local", "--workers", "2"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
    )
    assert proc.returncode == 0, proc.stderr
    episodes = pd.read_parquet(out / "episodes.parquet")
    assert set(episodes["model"]) == {"sumo"}
    assert set(episodes["algorithm"]) == {"quicr", "local"}
    assert len(episodes) == 6
    for column in ("requested_shifts", "completed_shifts", "mean_speed", "collisions", "teleports"):
        assert column in episodes.columns
    assert (out / "learning_curves.png").stat().st_size > 1000
    provenance = (out / "runs" / "quicr-n50-s0.toml").read_text()
    assert 'sumo_version = "SUMO 1.' in provenance


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("highway9.net.xml", "missing.net.xml"), "does not exist"),
        (("highway9.net.xml", "highway3.net.xml"), "fewer than the 9 roads"),
        (("decision_interval = 10.0", "decision_interval = 0.0"), "[sumo].decision_interval"),
    ],
)
def test_bad_sumo_scenarios_fail_with_one_line_and_exit_2(tmp_path: Path, edit, message) -> None:
    text = SCENARIO.read_text().replace('"../networks', f'"{REPO}/networks').replace(*edit)
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    proc = subprocess.run(
        [sys.executable, "-m", "quicr_traffic.cli", "run", str(bad), "--out", str(tmp_path / "out")],
        cwd=tmp_path, capture_output=True, text=True, timeout=120,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
    )
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and message in lines[0] and "bad.toml" in lines[0]
    assert not (tmp_path / "out").exists()


def test_agents_that_leave_are_counted_per_episode_and_warned_about_once(nets, tmp_path: Path) -> None:
    # The scenario is checked against a 6 km stretch; then the file is swapped for a 700 m
    # one with the same edge ids (a network edited after loading): agents now drive off it.
    long = nets.straight(tmp_path / "long", lengths=(6000.0,), lanes=3)
    short = nets.straight(tmp_path / "short", lengths=(700.0,), lanes=3)
    text = SCENARIO.read_text().replace('"package:highway9.net.xml"', f'"{long}"').replace('["highway"]', '["e0"]')
    text = text.replace("capacity = [167, 83, 33, 17, 9, 17, 33, 83, 167]", "capacity = [10, 10, 10]")
    text = text.replace("weight   = [1, 5, 10, 1, 5, 10, 1, 5, 10]", "weight = [1, 5, 10]")
    text = text.replace("start_region = 1000.0", "start_region = 300.0")
    path = tmp_path / "own.toml"
    path.write_text(text)
    s = scenario_io.with_overrides(scenario_io.load(path), episodes=3, seeds=1, drivers=(12,))
    long.write_bytes(short.read_bytes())
    with pytest.warns(RuntimeWarning, match=r"left the route in episode 0") as caught:
        table, _ = run_sumo(s, "quicr", 12, 0)
    assert len([w for w in caught if issubclass(w.category, RuntimeWarning)]) == 1
    # 80 s at 12-30 m/s from the first 300 m: everyone has left the 700 m edge.
    assert (table["missing"] == 12).all() and (table["arrived"] == 12).all()
    assert table["missing"].dtype == np.int64 and table["arrived"].dtype == np.int64
