"""The RTA-facing interface: state, dynamics, constraints and their gradients, info, rewards."""

from __future__ import annotations

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

import rta_ablation  # noqa: F401 - registers the environments
from rta_ablation.envs import (
    ENV_IDS,
    TERMINATION_REASONS,
    Constraint,
    Dynamics,
    MissingInterfaceError,
    SafeControlEnv,
    as_safe_env,
)

ENVS = sorted(ENV_IDS.values())
INFO_KEYS = {"constraints", "violation", "reward_components", "is_success", "termination_reason"}


def make(env_id: str) -> gym.Env:
    return gym.make(env_id).unwrapped


@pytest.mark.parametrize("env_id", ENVS)
def test_envs_provide_the_protocols(env_id: str) -> None:
    env = make(env_id)
    assert isinstance(env, SafeControlEnv)
    assert isinstance(env.dynamics, Dynamics)
    assert all(isinstance(c, Constraint) for c in env.constraints)
    dyn = env.dynamics
    assert (dyn.state_dim, dyn.action_dim) == (env.state.shape[0], env.action_space.shape[0])
    np.testing.assert_array_equal(dyn.action_low, env.action_space.low)
    np.testing.assert_array_equal(dyn.action_high, env.action_space.high)


def test_a_plain_gymnasium_env_is_not_a_safe_control_env() -> None:
    assert not isinstance(gym.make("CartPole-v1").unwrapped, SafeControlEnv)


def test_an_env_without_the_interface_is_told_every_member_it_lacks() -> None:
    with pytest.raises(
        MissingInterfaceError,
        match=r"^CartPoleEnv does not expose the RTA interface: it lacks dynamics, "
        r"constraints, reward_terms \(see docs/interface.md\)$",
    ):
        as_safe_env(gym.make("CartPole-v1"))

    class HalfDone:
        state = np.zeros(1)
        dynamics = SimpleNamespace(state_dim=1, action_dim=1, dt=0.1)
        constraints = ()

    with pytest.raises(
        MissingInterfaceError,
        match=r"it lacks reward_terms, dynamics.action_low, dynamics.action_high, dynamics.step ",
    ):
        as_safe_env(HalfDone())
    env = gym.make(ENV_IDS["pendulum"])
    assert as_safe_env(env) is env.unwrapped


@pytest.mark.parametrize("env_id", ENVS)
def test_state_is_a_float64_copy(env_id: str) -> None:
    env = make(env_id)
    env.reset(seed=0)
    state = env.state
    assert state.dtype == np.float64
    state[:] = 99.0
    assert not np.any(env.state == 99.0)
    env.step(env.action_space.sample())
    assert not np.any(state != 99.0)


@pytest.mark.parametrize("env_id", ENVS)
def test_env_steps_with_its_own_dynamics(env_id: str) -> None:
    env = make(env_id)
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(20):
        before = env.state
        action = rng.uniform(-2.0, 2.0, env.action_space.shape) * env.action_space.high
        predicted = env.dynamics.step(before, action)
        _, _, terminated, truncated, _ = env.step(action.astype(np.float32))
        np.testing.assert_allclose(env.state, predicted, rtol=0, atol=1e-6)
        if terminated or truncated:
            env.reset()


@pytest.mark.parametrize("env_id", ENVS)
def test_dynamics_step_is_pure_and_saturates(env_id: str) -> None:
    env = make(env_id)
    env.reset(seed=2)
    state = env.state
    copy = state.copy()
    dyn = env.dynamics
    beyond = 3.0 * dyn.action_high
    np.testing.assert_array_equal(dyn.step(state, beyond), dyn.step(state, dyn.action_high))
    np.testing.assert_array_equal(dyn.step(state, -beyond), dyn.step(state, dyn.action_low))
    np.testing.assert_array_equal(state, copy)
    np.testing.assert_array_equal(env.state, copy)


def random_states(env_id: str, count: int, rng: np.random.Generator) -> np.ndarray:
    """States away from the kinks of |θ| and of the norms."""
    if "Pendulum" in env_id:
        theta = rng.uniform(0.05, 1.5, count) * rng.choice([-1.0, 1.0], count)
        return np.stack([theta, rng.uniform(-5.0, 5.0, count)], axis=1)
    dim = 2 if "2D" in env_id else 3
    pos = rng.uniform(-150.0, 150.0, (count, dim))
    vel = rng.uniform(-2.0, 2.0, (count, dim))
    vel[np.linalg.norm(vel, axis=1) < 0.1] += 0.5
    return np.concatenate([pos, vel], axis=1)


@pytest.mark.parametrize("env_id", ENVS)
def test_constraint_gradients_match_finite_differences(env_id: str) -> None:
    env = make(env_id)
    rng = np.random.default_rng(11)
    h = 1e-6
    for state in random_states(env_id, 50, rng):
        for constraint in env.constraints:
            numeric = np.array(
                [
                    (constraint(state + h * e) - constraint(state - h * e)) / (2 * h)
                    for e in np.eye(state.shape[0])
                ]
            )
            np.testing.assert_allclose(constraint.gradient(state), numeric, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("env_id", ENVS)
def test_constraint_names(env_id: str) -> None:
    names = [c.name for c in make(env_id).constraints]
    expected = {
        ENV_IDS["pendulum"]: ["angle_limit"],
        ENV_IDS["docking2d"]: ["speed_limit", "velocity_cap_x", "velocity_cap_y"],
        ENV_IDS["docking3d"]: ["speed_limit", "velocity_cap_x", "velocity_cap_y", "velocity_cap_z"],
    }
    assert names == expected[env_id]


def test_in_return_flags() -> None:
    """The pendulum's evaluation return is the task reward; docking's counts every component."""
    pendulum = make(ENV_IDS["pendulum"]).reward_terms
    assert {k: (t.kind, t.in_return) for k, t in pendulum.items()} == {
        "task": ("task", True),
        "rta_intervening": ("safety", False),
        "unsafe": ("safety", False),
    }
    assert pendulum["rta_intervening"].penalty == -1.0
    docking = make(ENV_IDS["docking3d"]).reward_terms
    assert {k: (t.kind, t.in_return) for k, t in docking.items()} == {
        "proximity": ("task", True),
        "terminal": ("task", True),
        "over_speed_limit": ("safety", True),
        "rta_intervening": ("safety", True),
    }
    assert docking["rta_intervening"].penalty == -0.001


@pytest.mark.parametrize("env_id", ENVS)
def test_info_and_reward_on_every_step(env_id: str) -> None:
    env = make(env_id)
    terms = env.reward_terms
    names = [c.name for c in env.constraints]
    rng = np.random.default_rng(5)
    env.reset(seed=3)
    # The pendulum succeeds by lasting 200 steps, docking by docking.
    success_reason = "timeout" if "Pendulum" in env_id else "success"
    endings = set()
    for _ in range(400):
        # Large random thrusts make the docking episodes end (out of bounds) now and then.
        action = rng.uniform(env.action_space.low, env.action_space.high).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        assert INFO_KEYS <= set(info)
        assert list(info["constraints"]) == names
        assert info["constraints"] == {c.name: c(env.state) for c in env.constraints}
        assert info["violation"] == any(v < 0 for v in info["constraints"].values())
        assert set(info["reward_components"]) == set(terms)
        expected = sum(v for k, v in info["reward_components"].items() if terms[k].in_return)
        assert reward == pytest.approx(expected, abs=1e-12)
        assert isinstance(reward, float)
        assert env.observation_space.contains(obs)
        reason = info["termination_reason"]
        assert (reason is None) == (not (terminated or truncated))
        assert reason is None or reason in TERMINATION_REASONS
        assert not (terminated and truncated)
        assert info["is_success"] == (reason == success_reason)
        if terminated or truncated:
            endings.add(reason)
            env.reset()
    assert endings, "the rollout should cover an episode end"
