"""A user's own module: the env and filter of docs/interface.md, registered on import.

Tests name it with `--import tests.user_code_example` (or a grid's `imports:`) and refer to
its members as `tests.user_code_example:<name>`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from rta_ablation import rta
from tests.envs.test_user_env import BrakingSimplex, DoubleIntegratorEnv

ENV_ID = "user_code_example/DoubleIntegrator-v0"
FILTER_NAME = "user_braking"

__all__ = ["ENV_ID", "FILTER_NAME", "DoubleIntegratorEnv", "braking_simplex", "make_env"]


def make_env(max_steps: int = 100) -> DoubleIntegratorEnv:
    """An env factory: the double integrator with `max_steps` steps per episode."""
    return DoubleIntegratorEnv(max_steps=max_steps)


def braking_simplex(
    env: DoubleIntegratorEnv, profile: str, limit: float | None = None
) -> BrakingSimplex:
    """A filter factory with the registry's signature; `limit` (m) defaults to the env's."""
    return BrakingSimplex(env.dynamics, env.constraints[0].limit if limit is None else limit)


class NoInterfaceEnv(gym.Env[np.ndarray, np.ndarray]):
    """A plain Gymnasium env: it has a state but nothing else an RTA reads."""

    def __init__(self) -> None:
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.state = np.zeros(1)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        return np.zeros(1, dtype=np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        return np.zeros(1, dtype=np.float32), 0.0, False, True, {}


if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point=DoubleIntegratorEnv)
rta.register(FILTER_NAME, braking_simplex, overwrite=True)
