"""Optional observation scaling (off by default; the RTA always sees the true state)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from rta_ablation.envs.interface import InvalidParameterError


class ScaleObservation(gym.ObservationWrapper[np.ndarray, Any, np.ndarray]):
    """Divide each observation component by a fixed positive scale.

    A fixed scale (not running statistics) keeps every run's observations comparable and
    deterministic. The wrapped env's `state`, dynamics and constraints are untouched, so an
    `RTAWrapper` around or inside this wrapper filters on the true state.

    Args:
        env: the env.
        scale: one positive number per observation component (units of that component).
    """

    def __init__(self, env: gym.Env[np.ndarray, Any], scale: Any) -> None:
        super().__init__(env)
        space = env.observation_space
        assert isinstance(space, gym.spaces.Box)
        s = np.asarray(scale, dtype=np.float64)
        if s.shape != space.shape or not np.all(np.isfinite(s)) or not np.all(s > 0.0):
            raise InvalidParameterError(
                f"scale must be {space.shape} positive finite numbers, got {s.tolist()}"
            )
        self.scale = s.astype(np.float32)
        big = float(np.finfo(np.float32).max)
        low = np.clip(space.low.astype(np.float64) / s, -big, big)
        high = np.clip(space.high.astype(np.float64) / s, -big, big)
        self.observation_space = gym.spaces.Box(
            low.astype(np.float32), high.astype(np.float32), dtype=np.float32
        )

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return np.asarray(observation / self.scale, dtype=np.float32)


def docking_scale(dim: int, distance: float = 100.0, speed: float = 0.5) -> np.ndarray:
    """A scale for docking observations: positions in units of `distance` (m), velocities
    in units of `speed` (m/s)."""
    return np.concatenate([np.full(dim, distance), np.full(dim, speed)])
