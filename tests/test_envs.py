"""The PettingZoo environments: the standard checkers, and the engine's semantics step for step."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("pettingzoo", reason="the [envs] extra (pettingzoo, gymnasium) is not installed")

from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test  # noqa: E402

from quicr_traffic import envs  # noqa: E402
from quicr_traffic.errors import ConfigError  # noqa: E402
from quicr_traffic.learners import DRAW_CHUNK, LearningConfig, select_actions, td_update, train, trial_keys  # noqa: E402
from quicr_traffic.streams import episode_draws  # noqa: E402
from quicr_traffic.rewards import SCHEMES, agent_rewards, scheme_function  # noqa: E402
from quicr_traffic.road import RoadProblem, default_roads, start_roads  # noqa: E402


@pytest.fixture(autouse=True)
def _quiet_checkers():
    # PettingZoo's checkers advise Box/Discrete observations; (t, road) is a MultiDiscrete on purpose
    # (it is what a tabular learner indexes), and the first observation at t = 0 on road 0 is all zeros.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Observation space for each agent probably should be")
        warnings.filterwarnings("ignore", message="Observation numpy array is all zeros")
        warnings.filterwarnings("ignore", message="Observation is not a NumPy array")
        yield


@pytest.mark.parametrize("scenario", ["traffic_50", "single_step", "grid_edge_40", "grid_random_40"])
@pytest.mark.parametrize("observation", ["position", "occupancy"])
def test_parallel_env_passes_pettingzoos_checkers(scenario: str, observation: str) -> None:
    parallel_api_test(envs.parallel_env(scenario, observation=observation), num_cycles=40)
    parallel_seed_test(lambda: envs.parallel_env(scenario, observation=observation), num_cycles=40)


def test_aec_env_passes_the_aec_checker() -> None:
    api_test(envs.aec_env("traffic_50", reward="dl"), num_cycles=40)


def _td_rollouts(env, problem: RoadProblem, config: LearningConfig, episodes: int, seed: int):
    """The package's own TD(0) rule driving the env, with the engine's draws."""
    n, horizon = problem.drivers, problem.horizon
    q = np.zeros((n, horizon, problem.states, problem.actions))
    agent = np.arange(n)
    (key,) = trial_keys(seed, [0])
    g = []
    for first in range(0, episodes, DRAW_CHUNK):
        for u in episode_draws(key, first, min(DRAW_CHUNK, episodes - first), n, horizon + 1):
            obs, _ = env.reset(options={"start_roads": start_roads(u[:, 0], problem.m)})
            roads = np.empty((n, horizon + 1), dtype=np.int64)
            actions = np.empty((n, horizon), dtype=np.int64)
            step_rewards = np.zeros((n, horizon))
            for t in range(horizon):
                roads[:, t] = [obs[f"driver_{i}"][1] for i in range(n)]
                state = roads[:, t] if problem.observes_road else np.zeros(n, dtype=np.int64)
                actions[:, t] = select_actions(q[agent, t, state], u[:, t + 1], config.epsilon)
                obs, rew, term, _, info = env.step({f"driver_{i}": actions[i, t] for i in range(n)})
                step_rewards[:, t] = [rew[f"driver_{i}"] for i in range(n)]
            roads[:, horizon] = [obs[f"driver_{i}"][1] for i in range(n)]
            assert all(term.values()) and env.agents == []
            states = roads if problem.observes_road else np.zeros_like(roads)
            td_update(q, states, actions, step_rewards, config.alpha)
            g.append(info["driver_0"]["G"])
    return np.array(g), q


@pytest.mark.parametrize("kind, algorithm", [("multi-step", "quicr"), ("multi-step", "dl"), ("single-step", "local")])
def test_env_with_the_td_rule_reproduces_the_engine_bit_for_bit(kind: str, algorithm: str) -> None:
    problem = RoadProblem(default_roads(12), 12, kind, 4 if kind == "multi-step" else 1)
    config = LearningConfig()
    reward = {"quicr": "quicr", "dl": "dl", "local": "local"}[algorithm]
    env = envs.env_from_problem(problem, reward)
    g, q = _td_rollouts(env, problem, config, episodes=70, seed=3)
    result = train(problem, algorithm, 70, seed=3, trials=[0], config=config, engine="numba")
    np.testing.assert_array_equal(g, result.global_reward[0])
    np.testing.assert_array_equal(q, result.q[0])


def test_rewards_are_zero_before_the_last_step_and_the_reward_layers_at_it() -> None:
    problem = RoadProblem(default_roads(20), 20, "multi-step", 3)
    for scheme in SCHEMES:
        env = envs.env_from_problem(problem, scheme)
        obs, _ = env.reset(seed=11)
        rng = np.random.default_rng(0)
        for t in range(problem.horizon):
            before = np.array([obs[f"driver_{i}"][1] for i in range(20)])
            obs, rew, term, trunc, info = env.step({a: int(rng.integers(3)) for a in env.agents})
            after = np.array([obs[f"driver_{i}"][1] for i in range(20)])
            got = np.array([rew[f"driver_{i}"] for i in range(20)])
            if t < problem.horizon - 1:
                assert not any(term.values()) and np.all(got == 0.0)
        expected = agent_rewards(scheme, after, before, *problem.roads.arrays())
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
        assert all(term.values()) and not any(trunc.values())
        np.testing.assert_array_equal(info["driver_0"]["occupancy"], np.bincount(after, minlength=9))


def test_reset_with_a_seed_is_deterministic_and_observations_are_t_and_road() -> None:
    a, b = envs.parallel_env("traffic_50"), envs.parallel_env("traffic_50")
    obs_a, info_a = a.reset(seed=5)
    obs_b, _ = b.reset(seed=5)
    assert all(np.array_equal(obs_a[k], obs_b[k]) for k in obs_a)
    assert obs_a["driver_0"].tolist()[0] == 0 and 0 <= obs_a["driver_0"][1] < 9
    assert a.observation_space("driver_0").contains(obs_a["driver_0"])
    assert info_a["driver_0"]["G_star"] > info_a["driver_0"]["G"] > 0
    obs_c, _ = a.reset(seed=6)
    assert any(not np.array_equal(obs_a[k], obs_c[k]) for k in obs_a)


def test_a_user_defined_reward_function_drives_the_env_and_train() -> None:
    problem = RoadProblem(default_roads(10), 10, "multi-step", 3)

    def own_road_count(road, prev_road, k, utility, share):
        """Minus the number of drivers on one's own road: prefer empty roads."""
        return -k[road].astype(float)

    env = envs.env_from_problem(problem, own_road_count)
    env.reset(seed=0)
    for _ in range(3):
        obs, rew, *_ = env.step({a: 0 for a in env.agents})
    roads = np.array([obs[f"driver_{i}"][1] for i in range(10)])
    assert [rew[f"driver_{i}"] for i in range(10)] == (-np.bincount(roads, minlength=9)[roads]).tolist()
    # A built-in scheme as a function is the built-in scheme, bit for bit, through train.
    custom = train(problem, scheme_function("quicr"), 40, seed=2, trials=2)
    builtin = train(problem, "quicr", 40, seed=2, trials=2)
    np.testing.assert_array_equal(custom.q, builtin.q)
    np.testing.assert_array_equal(custom.global_reward, builtin.global_reward)

    def wrong_shape(road, prev_road, k, utility, share):
        return np.zeros(3)

    with pytest.raises(ConfigError, match="returned shape"):
        train(problem, wrong_shape, 1)


def test_bad_use_gives_clear_errors() -> None:
    env = envs.parallel_env("traffic_50")
    env.reset(seed=0)
    with pytest.raises(ConfigError, match="no action for driver_1"):
        env.step({"driver_0": 0})
    with pytest.raises(ConfigError, match="must be an integer in"):
        env.step({a: 3 for a in env.agents})
    with pytest.raises(ConfigError, match="start_roads"):
        env.reset(options={"start_roads": np.zeros(3, dtype=int)})
    with pytest.raises(ConfigError, match="render_mode"):
        envs.parallel_env("traffic_50", render_mode="video")
    with pytest.raises(ConfigError, match="not one of the scenario's driver counts"):
        envs.parallel_env("traffic_50", drivers=7)
    with pytest.raises(ConfigError, match="scheme must be one of"):
        envs.parallel_env("traffic_50", reward="selfish")
    single = envs.parallel_env("single_step")
    single.reset(seed=0)
    single.step({a: 0 for a in single.agents})
    with pytest.raises(ConfigError, match="episode is over"):
        single.step({})


def test_render_modes_show_the_occupancy() -> None:
    text_env = envs.parallel_env("traffic_50", render_mode="ansi")
    text_env.reset(seed=1)
    text = text_env.render()
    counts = [int(line.split()[4]) for line in text.splitlines()[1:]]
    assert counts == text_env.occupancy().tolist() and sum(counts) == 50
    image_env = envs.parallel_env("traffic_50", render_mode="rgb_array")
    image_env.reset(seed=1)
    image = image_env.render()
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3 and image.std() > 0


def test_sumo_env_moves_real_vehicles_and_matches_the_abstract_env_when_uncongested() -> None:
    pytest.importorskip("libsumo")
    from quicr_traffic.scenario import builtin, with_overrides

    s = with_overrides(builtin("sumo_highway"), drivers=(9,))
    sumo_env = envs.parallel_env(s, reward="quicr")
    abstract_env = envs.env_from_problem(s.problem(9), "quicr")
    try:
        starts = np.arange(9)
        rng = np.random.default_rng(4)
        sumo_env.reset(seed=0, options={"start_roads": starts})
        abstract_env.reset(options={"start_roads": starts})
        requested = 0
        for _ in range(s.episode.horizon):
            actions = {a: int(rng.integers(3)) for a in sumo_env.agents}
            obs_s, rew_s, _, _, info_s = sumo_env.step(actions)
            obs_a, rew_a, _, _, info_a = abstract_env.step(actions)
            requested += info_s["driver_0"]["requested_shifts"]
            assert info_s["driver_0"]["completed_shifts"] <= info_s["driver_0"]["requested_shifts"]
        # Nine vehicles, one per lane and far apart: SUMO completes every change.
        assert requested > 0
        assert {a: o.tolist() for a, o in obs_s.items()} == {a: o.tolist() for a, o in obs_a.items()}
        assert rew_s == rew_a
    finally:
        sumo_env.close()


def test_the_package_exports_its_api_lazily() -> None:
    import subprocess
    import sys

    code = (
        "import sys, quicr_traffic as q\n"
        "heavy = [m for m in ('numba', 'libsumo', 'traci', 'pettingzoo', 'gymnasium') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "assert set(q.__all__) <= set(dir(q))\n"
        "from quicr_traffic import train, parallel_env, RoadProblem, agent_rewards, run_study, load_scenario\n"
        "assert train.__module__ == 'quicr_traffic.learners.traffic' and parallel_env.__module__ == 'quicr_traffic.envs'\n"
        "assert load_scenario('traffic_50').name == 'traffic-50'\n"
        "try:\n    q.no_such_name\nexcept AttributeError as e:\n    print('ok', e)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "ok module 'quicr_traffic' has no attribute 'no_such_name'" in done.stdout


def test_sumo_ring_env_passes_the_parallel_checker_on_real_sumo() -> None:
    pytest.importorskip("libsumo")
    env = envs.parallel_env("sumo_ring", reward="quicr")
    try:
        parallel_api_test(env, num_cycles=16)
        env.reset(seed=1)
        for i, agent in enumerate(env.possible_agents):
            env.action_space(agent).seed(i)
        while env.agents:
            *_, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
        info = infos["driver_0"]
        assert info["occupancy"].sum() == 50 and 0 < info["G"] <= info["G_star"]
        assert 0 < info["completed_shifts"] <= info["requested_shifts"]
    finally:
        env.close()


def test_sumo_highway_env_passes_the_parallel_checker_on_real_sumo() -> None:
    pytest.importorskip("libsumo")
    env = envs.parallel_env("sumo_highway", reward="dl")
    try:
        parallel_api_test(env, num_cycles=16)
    finally:
        env.close()


def test_the_measured_freeway_refusal_gives_a_line_that_opens_it_on_the_model_and_the_checkers_pass() -> None:
    # sumo_freeway is taught by SUMO's measurements, which only quicr-traffic run makes; the
    # refusal's own Python line opens it on the neighbour model instead.
    pytest.importorskip("libsumo")
    import re

    from quicr_traffic import scenario

    with pytest.raises(ConfigError, match="rewards = \"measured\" runs in quicr-traffic run only") as refused:
        envs.parallel_env("sumo_freeway")
    (line,) = re.findall(r"parallel_env\(with_overrides\(.*?\)\)", str(refused.value))
    namespace = {"parallel_env": envs.parallel_env, "with_overrides": scenario.with_overrides,
                 "load_scenario": scenario.load_scenario}
    made = []

    def make():
        made.append(eval(line, namespace))  # noqa: S307 - the message's own call, as a user would paste it
        return made[-1]

    try:
        parallel_api_test(make(), num_cycles=10)
        with pytest.warns(RuntimeWarning, match="runs over TraCI"):
            parallel_seed_test(make, num_cycles=10)
    finally:
        for env in made:
            env.close()


def test_the_env_takes_the_clis_name_q_for_the_global_reward() -> None:
    env = envs.parallel_env("traffic_50", reward="q")
    same = envs.parallel_env("traffic_50", reward="global")
    for e in (env, same):
        e.reset(seed=4)
    actions = {a: i % env.action_space(a).n for i, a in enumerate(env.agents)}
    assert env.step(actions)[1] == same.step(actions)[1]


@pytest.mark.parametrize("scenario", ["sumo_ring", "sumo_highway"])
def test_pettingzoos_seed_test_passes_on_sumo_with_two_envs_in_one_process(scenario: str) -> None:
    # parallel_seed_test opens two envs at once: the first takes libsumo, the second, by the
    # automatic rule, a sumo child process over TraCI; both must play the same bits.
    pytest.importorskip("libsumo")
    made = []

    def make():
        made.append(envs.parallel_env(scenario, reward="quicr"))
        return made[-1]

    try:
        with pytest.warns(RuntimeWarning, match="runs over TraCI"):
            parallel_seed_test(make, num_cycles=10)
    finally:
        for env in made:
            env.close()


def test_two_sumo_envs_side_by_side_over_traci_play_the_same_episode() -> None:
    pytest.importorskip("libsumo")
    first = envs.parallel_env("sumo_ring", backend="traci")
    second = envs.parallel_env("sumo_ring", backend="traci")
    try:
        a, _ = first.reset(seed=4)
        b, _ = second.reset(seed=4)
        for agent in first.possible_agents:
            assert (a[agent] == b[agent]).all()
        actions = {agent: i % 3 for i, agent in enumerate(first.agents)}
        *_, info_a = first.step(actions)
        *_, info_b = second.step(actions)
        assert (info_a["driver_0"]["occupancy"] == info_b["driver_0"]["occupancy"]).all()
    finally:
        first.close()
        second.close()


def test_a_backend_is_a_sumo_choice_and_checked() -> None:
    with pytest.raises(ConfigError, match="backend must be one of auto, libsumo, traci"):
        envs.parallel_env("sumo_ring", backend="socket")
    with pytest.raises(ConfigError, match="the abstract model runs no simulator"):
        envs.parallel_env("traffic_50", backend="traci")


def test_render_without_a_mode_warns_and_the_state_has_a_space() -> None:
    env = envs.parallel_env("traffic_50")
    env.reset(seed=2)
    with pytest.warns(UserWarning, match="without specifying any render mode"):
        assert env.render() is None
    assert env.state_space.contains(env.state())
    assert env.state_space.shape == (1 + env.problem.m,)


def test_the_ansi_bars_start_in_one_column() -> None:
    env = envs.parallel_env("traffic_scaling", drivers=500, render_mode="ansi")
    env.reset(seed=3)
    rows = env.render().splitlines()[1:]
    starts = {row.index("#") for row in rows if "#" in row}
    assert len(starts) == 1, rows


@pytest.mark.parametrize("token_pay", ["once", "per_agent"])
def test_the_grid_env_plays_the_grid_engine_bit_for_bit(token_pay: str) -> None:
    # The engine's reference rule, play_grid_episode, and the env driven by the same actions agree
    # on every step's rewards and on the episode value, for every scheme and either token pay.
    from quicr_traffic.gridworld import GridProblem, episode_value
    from quicr_traffic.learners.config import LearningConfig
    from quicr_traffic.learners.grid import play_grid_episode
    from quicr_traffic.rewards import GRID_SCHEMES, SCHEME_CODES

    problem = GridProblem.build("random", 6, 5, 6, token_seed=2, token_pay=token_pay)
    rng = np.random.default_rng(8)
    for scheme in GRID_SCHEMES:
        env = envs.env_from_problem(problem, scheme)
        obs, info = env.reset(seed=0)
        assert {o[1] for o in obs.values()} == {problem.start} and info["agent_0"]["G"] == 0.0
        # Random Q-tables with epsilon 0: play_grid_episode's greedy actions are argmax of q.
        q = rng.normal(size=(problem.agents, problem.horizon, problem.squares, 4))
        config = LearningConfig(epsilon=0.0)
        expected_value = play_grid_episode(q.copy(), rng.random((problem.agents, problem.horizon)), problem, config,
                                           SCHEME_CODES[scheme], learn=False)
        total = np.zeros(problem.agents)
        taken = np.empty((problem.agents, problem.horizon), dtype=np.int64)
        for t in range(problem.horizon):
            squares = np.array([obs[f"agent_{i}"][1] for i in range(problem.agents)])
            taken[:, t] = actions = q[np.arange(problem.agents), t, squares].argmax(axis=1)
            obs, rewards, term, trunc, info = env.step({f"agent_{i}": int(a) for i, a in enumerate(actions)})
            total += [rewards[f"agent_{i}"] for i in range(problem.agents)]
        assert all(term.values()) and not any(trunc.values()) and env.agents == []
        assert info["agent_0"]["G"] == expected_value
        assert info["agent_0"]["G_star"] == problem.upper_bound()
        if scheme == "global":
            assert total[0] == pytest.approx(expected_value)
        if scheme == "quicr_episode":  # each agent's episode sums to G − G_{-i}, the others' replay without it
            rest = GridProblem(problem.side, problem.agents - 1, problem.horizon, problem.values, token_pay)
            without = [episode_value(rest, np.delete(taken, i, axis=0)) for i in range(problem.agents)]
            assert total == pytest.approx(expected_value - np.array(without))


def test_the_grid_env_is_made_through_the_model_registry_and_checks_its_arguments() -> None:
    env = envs.parallel_env("grid_edge_40", reward="dl", render_mode="ansi")
    assert type(env).__name__ == "GridParallelEnv" and len(env.possible_agents) == 40
    obs, _ = env.reset(seed=1)
    assert env.observation_space("agent_0").contains(obs["agent_0"]) and env.action_space("agent_0").n == 4
    assert env.state_space.contains(env.state())
    text = env.render().splitlines()
    side = env.problem.side
    # Top row first: all 40 agents on the centre square (x, y) = (10, 10), shown as "+" (more than 9).
    assert len(text) == 1 + side and text[1 + (side - 1 - side // 2)][side // 2] == "+"
    assert sum(row.count("+") for row in text[1:]) == 1
    with pytest.raises(ConfigError, match="the grid world's schemes are global, local, quicr, dl"):
        envs.parallel_env("grid_edge_40", reward="per_driver")
    with pytest.raises(ConfigError, match="the grid world runs no simulator"):
        envs.parallel_env("grid_edge_40", backend="traci")
    image = envs.parallel_env("grid_random_40", render_mode="rgb_array")
    image.reset(seed=0)
    frame = image.render()
    assert frame.dtype == np.uint8 and frame.shape[2] == 3 and frame.std() > 0


@pytest.mark.parametrize("scenario", ["traffic_50", "grid_edge_40"])
def test_human_render_draws_in_one_matplotlib_window(scenario: str) -> None:
    import matplotlib

    matplotlib.use("Agg")  # no display here: the window's figure is drawn, not shown
    import matplotlib.pyplot as plt

    env = envs.parallel_env(scenario, render_mode="human")
    env.reset(seed=3)
    before = set(plt.get_fignums())
    # Agg shows no window, and the first render says so (once: the second is silent).
    with pytest.warns(UserWarning, match="opens no window"):
        assert env.render() is None and env.window is not None
    env.step({a: 1 for a in env.agents})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert env.render() is None
    assert set(plt.get_fignums()) | before == before | {env.window.number}  # one window, redrawn
    (ax,) = env.window.axes
    if scenario == "traffic_50":
        # The bars are the drivers per road after the step.
        assert [round(p.get_height()) for p in ax.patches] == env.occupancy().tolist()
    else:
        # One dot per occupied square, where the agents are (all 40 moved up from the centre).
        (dots,) = ax.collections
        side = env.problem.side
        assert dots.get_offsets().tolist() == [[side // 2, side // 2 + 1]]
    assert "t = 1/" in ax.get_title()
    window = env.window.number
    env.close()
    assert env.window is None and window not in plt.get_fignums()


def test_sumo_rgb_array_is_the_snapshots_picture(tmp_path) -> None:
    pytest.importorskip("libsumo")
    import subprocess
    import sys
    from pathlib import Path

    import pandas as pd
    from matplotlib.image import imread

    from quicr_traffic.env_core import snapshot_pixels
    from quicr_traffic.scenario import builtin, with_overrides
    from quicr_traffic.sumo.snapshots import SNAPSHOT_COLUMNS

    # The picture --snapshots writes, from the table it writes, is what the env's frames are made of.
    out = tmp_path / "run"
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run([sys.executable, "-m", "quicr_traffic.cli", "run", "sumo_highway", "--seeds", "1",
                           "--drivers", "5", "--episodes", "1", "--algorithms", "quicr", "--snapshots", "0",
                           "--out", str(out)], capture_output=True, text=True, timeout=600,
                          env={"PYTHONPATH": str(root), "PATH": f"{Path(sys.executable).parent}:/usr/bin:/bin"})
    assert done.returncode == 0, done.stderr
    (table_path,) = (out / "runs").glob("*.snapshots.csv")
    table = pd.read_csv(table_path)
    stem = table_path.name[: -len(".snapshots.csv")]
    title = (f"{stem}, episode 0: agents at each decision, coloured by driver "
             f"({int(table['refused'].sum())} changes refused)")
    png = np.round(imread(out / "snapshots" / f"{stem}-e0.png")[:, :, :3] * 255).astype(np.uint8)
    assert np.array_equal(snapshot_pixels(table, title), png)

    # The env records the same table as it plays, and renders it.
    s = with_overrides(builtin("sumo_highway"), drivers=(5,))
    env = envs.parallel_env(s, render_mode="rgb_array")
    try:
        env.reset(seed=0)
        assert env.snapshot()["step"].tolist() == [0] * 5
        for i, agent in enumerate(env.possible_agents):
            env.action_space(agent).seed(i)
        while env.agents:
            env.step({a: env.action_space(a).sample() for a in env.agents})
        frame, own = env.render(), env.snapshot()
    finally:
        env.close()
    assert list(own.columns) == list(SNAPSHOT_COLUMNS) == list(table.columns)
    assert own.groupby("step").size().tolist() == table.groupby("step").size().tolist() == [5] * 9
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    refused = int(own["refused"].sum())
    assert np.array_equal(frame, snapshot_pixels(own, f"t = 8/8: agents at each decision, coloured by driver "
                                                      f"({refused} changes refused)"))


HUMAN_SUMO = """
import os, sys
from pathlib import Path
from quicr_traffic import envs
from quicr_traffic.scenario import builtin, with_overrides

def gui_children():
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:
            continue
        name, rest = text.split("(", 1)[1].rsplit(")", 1)
        if rest.split()[0] != "Z" and int(rest.split()[1]) == os.getpid() and name.startswith("sumo-gui"):
            found.append(int(stat.parent.name))
    return found

env = envs.parallel_env(with_overrides(builtin("sumo_highway"), drivers=(5,)), render_mode="human")
env.reset(seed=0)
print("simulator", env.simulator, "children", len(gui_children()))
while env.agents:
    env.step({a: 0 for a in env.agents})
    assert env.render() is None
env.reset(seed=1)  # a second episode reloads sumo-gui without hanging
env.close()
print("after close", len(gui_children()))
"""


@pytest.mark.skipif(__import__("shutil").which("xvfb-run") is None,
                    reason="no virtual X server: xvfb-run is not installed (Debian: apt-get install -y xvfb)")
def test_human_render_on_sumo_opens_sumo_gui() -> None:
    pytest.importorskip("libsumo")
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    done = subprocess.run(["xvfb-run", "-a", sys.executable, "-c", HUMAN_SUMO], capture_output=True, text=True,
                          timeout=300, env={"PYTHONPATH": str(root),
                                            "PATH": f"{Path(sys.executable).parent}:/usr/bin:/bin"})
    assert done.returncode == 0, done.stderr
    assert "simulator sumo-gui children 1" in done.stdout
    assert "after close 0" in done.stdout


@pytest.mark.parametrize("scenario", ["traffic_50", "grid_edge_40"])
def test_calls_before_reset_and_bad_seeds_say_what_is_wrong(scenario: str) -> None:
    env = envs.parallel_env(scenario)
    with pytest.raises(ConfigError, match=r"state: no episode has started; call reset\(\) first"):
        env.state()
    with pytest.raises(ConfigError, match=r"step: no episode has started; call reset\(\) first"):
        env.step({})
    for seed in (-1, 1.5, True):
        with pytest.raises(ConfigError, match="reset: seed must be None or an integer >= 0"):
            env.reset(seed=seed)
    env.reset(seed=0)
    assert env.state()[0] == 0
    # Every env names its simulator and snapshot, None where there is none.
    assert env.unwrapped.simulator is None and env.unwrapped.snapshot() is None
    while env.agents:
        env.step({a: 0 for a in env.agents})
    with pytest.raises(ConfigError, match=r"step: the episode is over; call reset\(\) first"):
        env.step({})
