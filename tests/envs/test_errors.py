"""Bad parameters and bad actions raise specific errors that name what is wrong."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import rta_ablation  # noqa: F401 - registers the environments
from rta_ablation.envs import (
    ENV_IDS,
    Docking2DEnv,
    Docking3DEnv,
    DockingEnv,
    DockingParams,
    InvalidActionError,
    InvalidParameterError,
    PendulumEnv,
    make_env,
)


@pytest.mark.parametrize(
    ("build", "names"),
    [
        (lambda: DockingEnv(mass=-1.0), ["mass", "-1.0"]),
        (lambda: DockingEnv(discretization="rk4"), ["discretization", "rk4", "euler", "zoh"]),
        (lambda: DockingEnv(dim=4), ["dim", "4"]),
        (lambda: DockingEnv(thrust=1.0), ["thrust", "max_thrust"]),
        (lambda: DockingEnv(init_radius_max=250.0), ["init_radius_max", "max_distance"]),
        (lambda: DockingEnv(max_steps=0), ["max_steps", "0"]),
        (lambda: DockingEnv(max_delta_v=-1.0), ["max_delta_v", "-1.0"]),
        (lambda: DockingEnv(intervention_penalty=-0.001), ["intervention_penalty", "-0.001"]),
        (lambda: DockingEnv(speed_limit_slope=math.nan), ["speed_limit_slope", "nan"]),
        (lambda: Docking2DEnv(dim=3), ["Docking2DEnv", "dim 3", "DockingEnv"]),
        (lambda: Docking3DEnv(params=DockingParams(dim=2)), ["Docking3DEnv", "dim 2"]),
        (lambda: make_env("docking2d", dim=3), ["Docking2DEnv", "dim 3"]),
        (lambda: PendulumEnv(mass=-1.0), ["mass", "-1.0"]),
        (lambda: PendulumEnv(reward_state="mid"), ["reward_state", "mid"]),
        (lambda: PendulumEnv(init_theta=1.2), ["init_theta", "theta_limit"]),
        (lambda: PendulumEnv(torque=3.0), ["torque", "max_torque"]),
        (lambda: make_env("pendulum", gravity=9.81), ["gravity"]),
    ],
)
def test_bad_parameters_name_themselves(build: Any, names: list[str]) -> None:
    with pytest.raises(InvalidParameterError) as err:
        build()
    for name in names:
        assert name in str(err.value)


def test_parameter_errors_are_value_errors() -> None:
    assert issubclass(InvalidParameterError, ValueError)
    assert issubclass(InvalidActionError, ValueError)


@pytest.mark.parametrize(
    ("env_id", "action", "names"),
    [
        (ENV_IDS["pendulum"], np.array([1.0, 2.0]), ["shape (1,)", "(2,)"]),
        (ENV_IDS["pendulum"], np.float64(1.0), ["shape (1,)", "()"]),
        (ENV_IDS["pendulum"], np.array([math.nan]), ["NaN"]),
        (ENV_IDS["docking2d"], np.zeros(3), ["shape (2,)", "(3,)"]),
        (ENV_IDS["docking3d"], np.zeros((1, 3)), ["shape (3,)", "(1, 3)"]),
        (ENV_IDS["docking3d"], np.array([0.0, math.nan, 0.0]), ["NaN"]),
        (ENV_IDS["docking2d"], np.array([math.inf, 0.0]), ["inf"]),
    ],
)
def test_bad_actions_raise_invalid_action_error(
    env_id: str, action: np.ndarray, names: list[str]
) -> None:
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    before = env.state
    with pytest.raises(InvalidActionError) as err:
        env.step(action)
    for name in names:
        assert name in str(err.value)
    np.testing.assert_array_equal(env.state, before)


@pytest.mark.parametrize("env_id", sorted(ENV_IDS.values()))
def test_bad_reset_state_raises(env_id: str) -> None:
    env = gym.make(env_id).unwrapped
    with pytest.raises(InvalidActionError, match="reset state"):
        env.reset(options={"state": [1.0, 2.0, 3.0]})
    with pytest.raises(InvalidActionError, match="NaN"):
        env.reset(options={"state": [math.nan] * env.state.shape[0]})
