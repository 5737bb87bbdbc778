"""An independent tabular Q-learner written against the PettingZoo env (not the package's engine).

Each driver keeps its own Q-table over (t, own road) and learns from the env's QUICR reward;
ε-greedy with random ties, α = 0.5, undiscounted, as in the seed's Sec. 4.1.

    python examples/tabular_quicr.py [--episodes 2000] [--reward quicr] [--seed 0]
"""

from __future__ import annotations

import argparse

import numpy as np

from quicr_traffic import parallel_env


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=2000)
    parser.add_argument("--reward", default="quicr")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    env = parallel_env("traffic_50", reward=args.reward)
    rng = np.random.default_rng(args.seed)
    horizon, roads = env.observation_space("driver_0").nvec
    q = {a: np.zeros((horizon, roads, env.action_space(a).n)) for a in env.possible_agents}
    performance = []
    for episode in range(args.episodes):
        obs, _ = env.reset(seed=args.seed if episode == 0 else None)
        trace = []
        while env.agents:
            actions = {}
            for agent, (t, road) in obs.items():
                values = q[agent][t, road]
                best = np.flatnonzero(values == values.max())
                explore = rng.random() < 0.05
                actions[agent] = int(rng.integers(len(values)) if explore else rng.choice(best))
            next_obs, rewards, _, _, infos = env.step(actions)
            trace.append((obs, actions, rewards, next_obs))
            obs = next_obs
        for before, actions, rewards, after in trace:  # TD(0) in time order
            for agent, (t, road) in before.items():
                t1, road1 = after[agent]
                future = q[agent][t1, road1].max() if t1 < horizon - 1 else 0.0
                q[agent][t, road, actions[agent]] += 0.5 * (rewards[agent] + future - q[agent][t, road, actions[agent]])
        performance.append(infos["driver_0"]["G"] / infos["driver_0"]["G_star"])
        if (episode + 1) % 200 == 0:
            print(f"episode {episode + 1:>5}: G/G* = {np.mean(performance[-200:]):.3f} (mean of the last 200)")
    print(f"final (last 10 % of episodes): G/G* = {np.mean(performance[-max(1, args.episodes // 10):]):.3f}")


if __name__ == "__main__":
    main()
