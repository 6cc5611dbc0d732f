"""Shared helpers for the RTA tests."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

import rta_ablation  # noqa: F401  (registers the envs)
from rta_ablation.envs import make_env

N = 0.001027
MASS = 12.0
ASIFS = ("explicit_asif", "implicit_asif")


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


def dense_solution(u_d: np.ndarray, g: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    u = cp.Variable(u_d.shape[0])
    problem = cp.Problem(cp.Minimize(0.5 * cp.sum_squares(u - u_d)), [u >= -1, u <= 1, g @ u >= b])
    problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    return None if problem.status != "optimal" else np.asarray(u.value)


def near_boundary_states(dim: int, rng: np.random.Generator, count: int):
    for _ in range(count):
        d = rng.uniform(25.0, 190.0)
        direction = rng.normal(size=dim)
        r = d * direction / np.linalg.norm(direction)
        heading = rng.normal(size=dim)
        speed = (0.2 + 2 * N * d) * rng.uniform(0.85, 1.02)
        yield np.concatenate([r, speed * heading / np.linalg.norm(heading)])
