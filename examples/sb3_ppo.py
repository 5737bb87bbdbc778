"""Stable-Baselines3 PPO on the PettingZoo env: one policy shared by every driver, paid by QUICR.

SuperSuit turns the ``ParallelEnv`` into a vector env with one slot per driver (the
standard PettingZoo recipe for parameter sharing), and SB3's PPO learns a stochastic
policy over ``(t, own road)``; undiscounted (``gamma = 1``) like the seed's learners.
The shared policy is evaluated by sampling it on fresh episodes of the env: G / G*.

    pip install "quicr-traffic[sb3]"   (install a CPU build of PyTorch first: plain
                                        ``torch`` from PyPI is a CUDA build of several GB)
    python examples/sb3_ppo.py [--scenario traffic_50] [--reward quicr] [--timesteps 100000] [--seed 0]

``--timesteps`` counts agent-steps (one per driver per decision); an episode of
``traffic_50`` is 50 drivers x 8 steps = 400 of them.
"""

from __future__ import annotations

import argparse

import numpy as np

from quicr_traffic import parallel_env


def make_vec_env(scenario: str, reward: str, drivers: int | None, seed: int):
    """The env as an SB3 vector env with one slot per driver (SuperSuit), its stream seeded."""
    import supersuit

    env = parallel_env(scenario, reward=reward, drivers=drivers)
    # SuperSuit's SB3 wrapper has no seed() for SB3 >= 2 to call, so the env is seeded by one
    # reset before SuperSuit copies it; its later resets continue that stream.
    env.reset(seed=seed)
    vec = supersuit.pettingzoo_env_to_vec_env_v1(env)
    return env, supersuit.concat_vec_envs_v1(vec, 1, num_cpus=0, base_class="stable_baselines3")


def train(scenario: str = "traffic_50", *, reward: str = "quicr", timesteps: int = 100_000, seed: int = 0,
          drivers: int | None = None):
    """A PPO policy shared by every driver, trained for ``timesteps`` agent-steps."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed

    env, vec = make_vec_env(scenario, reward, drivers, seed)
    set_random_seed(seed)  # torch and numpy; PPO(seed=...) would call the wrapper's missing seed()
    horizon = int(env.observation_space(env.possible_agents[0]).nvec[0]) - 1
    # A rollout is 8 episodes of every driver, cut into 8 minibatches.
    model = PPO("MlpPolicy", vec, gamma=1.0, n_steps=8 * horizon, batch_size=horizon * len(env.possible_agents),
                learning_rate=3e-4,
                ent_coef=0.01, verbose=0, device="cpu")
    model.learn(total_timesteps=timesteps)
    return model


def evaluate(model, scenario: str = "traffic_50", *, reward: str = "quicr", episodes: int = 50, seed: int = 1,
             drivers: int | None = None) -> np.ndarray:
    """G / G* of ``episodes`` episodes, every driver sampling the shared policy; shape ``(episodes,)``."""
    env = parallel_env(scenario, reward=reward, drivers=drivers)
    performance = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        while env.agents:
            agents = list(obs)
            actions, _ = model.predict(np.array([obs[a] for a in agents]), deterministic=False)
            obs, _, _, _, infos = env.step({a: int(x) for a, x in zip(agents, actions)})
        info = infos[env.possible_agents[0]]
        performance.append(info["G"] / info["G_star"])
    return np.array(performance)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="traffic_50")
    parser.add_argument("--reward", default="quicr")
    parser.add_argument("--timesteps", type=int, default=100_000, help="agent-steps of training")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    model = train(args.scenario, reward=args.reward, timesteps=args.timesteps, seed=args.seed)
    performance = evaluate(model, args.scenario, reward=args.reward)
    print(f"PPO ({args.reward} reward, {args.timesteps} agent-steps): G/G* = {performance.mean():.3f} "
          f"± {performance.std(ddof=1):.3f} over {performance.size} sampled episodes")


if __name__ == "__main__":
    main()
