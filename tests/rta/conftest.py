"""Shared helpers for the RTA tests."""

from __future__ import annotations

import numpy as np
import pytest

import rta_ablation  # noqa: F401  (registers the envs)
from rta_ablation.envs import make_env

N = 0.001027
MASS = 12.0


@pytest.fixture(params=["docking2d", "docking3d"])
def docking_env(request: pytest.FixtureRequest):
    env = make_env(request.param)
    yield env
    env.close()


def docking_state(dim: int, r: list[float], v: list[float]) -> np.ndarray:
    """A docking state from position and velocity lists padded with zeros to `dim`."""
    pos = np.zeros(dim)
    vel = np.zeros(dim)
    pos[: len(r)] = r
    vel[: len(v)] = v
    return np.concatenate([pos, vel])


def state_at_speed(dim: int, rng: np.random.Generator, distance: float, speed: float) -> np.ndarray:
    """A docking state at `distance` from the chief moving at `speed`, both in random
    directions."""
    r = rng.normal(size=dim)
    v = rng.normal(size=dim)
    return np.concatenate([distance * r / np.linalg.norm(r), speed * v / np.linalg.norm(v)])
