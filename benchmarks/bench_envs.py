"""Speed of the PettingZoo env against the compiled engine, side by side in one process.

The env is for interoperability (any learner, any framework); the engine
(``learners.train``) is the fast path for the package's own TD learners. This
measures how far apart they are. One agent-step = one driver's action choice
and its TD update. The env rows drive the env with the package's own TD(0) rule
(:func:`quicr_traffic.learners.select_actions` and ``td_update``, vectorised over
drivers), so they time the env, not a slow learner; "env steps/s" counts
``env.step`` calls (every driver acts in one call).

It also times a SUMO env step (the ring, 50 drivers, random actions) over libsumo and over
TraCI (``parallel_env(..., backend="traci")``: a sumo child process, every call a socket round
trip), alternating episode by episode.

    python benchmarks/bench_envs.py            # about a minute
    python benchmarks/bench_envs.py --quick
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from quicr_traffic.envs import env_from_problem
from quicr_traffic.learners import LearningConfig, select_actions, td_update, train
from quicr_traffic.road import RoadProblem, default_roads


def env_rates(problem: RoadProblem, episodes: int) -> tuple[float, float]:
    """(env steps/s, agent-steps/s) of the TD(0) rule driving the env."""
    env = env_from_problem(problem, "quicr")
    n, horizon = problem.drivers, problem.horizon
    names = env.possible_agents
    q = np.zeros((n, horizon, problem.states, problem.actions))
    agent = np.arange(n)
    rng = np.random.default_rng(0)
    config = LearningConfig()
    started = time.perf_counter()
    for episode in range(episodes):
        obs, _ = env.reset(seed=0 if episode == 0 else None)
        roads = np.empty((n, horizon + 1), dtype=np.int64)
        actions = np.empty((n, horizon), dtype=np.int64)
        rewards = np.zeros((n, horizon))
        for t in range(horizon):
            roads[:, t] = [obs[a][1] for a in names]
            actions[:, t] = select_actions(q[agent, t, roads[:, t]], rng.random(n), config.epsilon)
            obs, rew, *_ = env.step(dict(zip(names, actions[:, t].tolist())))
            rewards[:, t] = [rew[a] for a in names]
        roads[:, horizon] = [obs[a][1] for a in names]
        td_update(q, roads, actions, rewards, config.alpha)
    elapsed = time.perf_counter() - started
    return episodes * horizon / elapsed, episodes * horizon * n / elapsed


def engine_rate(problem: RoadProblem, episodes: int) -> float:
    started = time.perf_counter()
    train(problem, "quicr", episodes, seed=1, trials=1)
    return problem.drivers * problem.horizon * episodes / (time.perf_counter() - started)


def sumo_step_times(backend: str, episodes: int, seed: int) -> list[float]:
    """Wall seconds of each ``env.step`` of ``episodes`` random episodes on the 50-driver ring."""
    from quicr_traffic.envs import parallel_env

    env = parallel_env("sumo_ring", reward="quicr", backend=backend)
    times = []
    try:
        env.reset(seed=seed)
        for i, agent in enumerate(env.possible_agents):
            env.action_space(agent).seed(seed + i)
        for _ in range(episodes):
            env.reset()
            while env.agents:
                actions = {a: env.action_space(a).sample() for a in env.agents}
                started = time.perf_counter()
                env.step(actions)
                times.append(time.perf_counter() - started)
    finally:
        env.close()
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    repeats = 2 if args.quick else args.repeats
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    print(f"abstract multi-step, 9 roads, T = 8, reward quicr; medians of {repeats} repeats, one core")
    print(f"{'drivers':>7} {'env steps/s':>12} {'env agent-steps/s':>18} {'engine agent-steps/s':>21} {'engine/env':>11}")
    for drivers in (50, 500):
        problem = RoadProblem(default_roads(drivers), drivers, "multi-step", 8)
        train(problem, "quicr", 2, trials=1)  # compile or load the kernel outside the timing
        env_episodes = (20 if args.quick else 100) * 50 // drivers
        engine_episodes = 256 if args.quick else 2048
        env_steps, env_agent, engine = [], [], []
        for _ in range(repeats):
            steps, agent_steps = env_rates(problem, env_episodes)
            env_steps.append(steps)
            env_agent.append(agent_steps)
            engine.append(engine_rate(problem, engine_episodes))
        s, a, e = (statistics.median(x) for x in (env_steps, env_agent, engine))
        print(f"{drivers:>7} {s:>12.0f} {a:>18.3e} {e:>21.3e} {e / a:>10.0f}x")
    episodes = 2 if args.quick else 6
    steps: dict[str, list[float]] = {"libsumo": [], "traci": []}
    for repeat in range(repeats):
        for backend in steps:  # alternating, each in its own env (one libsumo simulation at a time)
            steps[backend] += sumo_step_times(backend, episodes, seed=repeat)
    lib, traci = (statistics.median(steps[b]) for b in ("libsumo", "traci"))
    print(f"SUMO ring env, 50 drivers, one env.step (10 simulated s): median libsumo {1e3 * lib:.1f} ms, "
          f"TraCI {1e3 * traci:.1f} ms ({traci / lib:.1f}x), over {len(steps['libsumo'])} steps each")


if __name__ == "__main__":
    main()
