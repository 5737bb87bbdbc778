"""The examples under examples/ run against the PettingZoo env (the SB3 one only where SB3 is installed)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load_example(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def test_sb3_ppo_trains_a_shared_policy_deterministically():
    pytest.importorskip("stable_baselines3", reason='the SB3 example needs the [sb3] extra: pip install "quicr-traffic[sb3]"')
    pytest.importorskip("supersuit", reason='the SB3 example needs the [sb3] extra: pip install "quicr-traffic[sb3]"')
    import torch

    torch.set_num_threads(1)  # one core, and bit-for-bit repeatable on the CPU
    example = load_example("sb3_ppo")
    # One PPO rollout: 8 episodes of 50 drivers x 8 steps, then one update.
    first = example.evaluate(example.train("traffic_50", timesteps=1, seed=3), "traffic_50", episodes=4)
    again = example.evaluate(example.train("traffic_50", timesteps=1, seed=3), "traffic_50", episodes=4)
    assert first.shape == (4,)
    assert np.all((first > 0) & (first <= 1 + 1e-12))
    np.testing.assert_array_equal(first, again)
