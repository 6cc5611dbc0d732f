"""Seeding: the same seed and actions give the same rollout, different seeds differ."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import rta_ablation  # noqa: F401 - registers the environments
from rta_ablation.envs import ENV_IDS


def rollout(env_id: str, seed: int, steps: int = 300) -> list[tuple[Any, ...]]:
    """Run `steps` steps with a seeded uniform action sequence, resetting (unseeded) at ends.

    Episodes last at most 100 steps, so the unseeded resets are part of the comparison.
    """
    env = gym.make(env_id, max_steps=100)
    low, high = env.action_space.low, env.action_space.high
    actions = np.random.default_rng(1234).uniform(low, high, size=(steps, *low.shape))
    obs, info = env.reset(seed=seed)
    record: list[tuple[Any, ...]] = [("reset", obs.tolist(), info)]
    for action in actions.astype(np.float32):
        obs, reward, terminated, truncated, info = env.step(action)
        record.append((obs.tolist(), reward, terminated, truncated, info))
        if terminated or truncated:
            obs, info = env.reset()
            record.append(("reset", obs.tolist(), info))
    return record


@pytest.mark.parametrize("env_id", sorted(ENV_IDS.values()))
def test_same_seed_same_rollout(env_id: str) -> None:
    first, second = rollout(env_id, seed=7), rollout(env_id, seed=7)
    assert first == second
    assert sum(1 for row in first if row[0] == "reset") >= 3


@pytest.mark.parametrize("env_id", sorted(ENV_IDS.values()))
def test_different_seeds_differ(env_id: str) -> None:
    first, second = rollout(env_id, seed=7, steps=5), rollout(env_id, seed=8, steps=5)
    assert first[0][1] != second[0][1]
    assert first != second
