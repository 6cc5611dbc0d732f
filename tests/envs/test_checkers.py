"""Gymnasium's and stable-baselines3's env checkers over every registered environment."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import rta_ablation  # noqa: F401 - registers the environments
from rta_ablation.envs import ENV_IDS, make_env

# The spec fixes the pendulum's torque box at [-15, 15] N·m, so both checkers' advice to
# normalise the action space to [-1, 1] is expected there, and only there.
ACTION_SPACE_ADVICE = {
    "gymnasium": "For Box action spaces, we recommend using a symmetric and normalized space",
    "sb3": "We recommend you to use a symmetric and normalized Box action space",
}


def caught_warnings(check: Callable[[Any], Any], env: gym.Env[Any, Any]) -> list[str]:
    """Run `check(env)` and return the text of every warning it raised."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check(env)
    return [str(w.message) for w in caught]


def assert_only_allowed(messages: list[str], name: str, checker: str) -> None:
    """No warning at all, except exactly one action-space advice for the pendulum."""
    advice = ACTION_SPACE_ADVICE[checker]
    if name == "pendulum":
        others = [m for m in messages if advice not in m]
        assert others == []
        assert len(messages) == 1, messages
    else:
        assert messages == []


@pytest.mark.parametrize("name", sorted(ENV_IDS))
def test_gymnasium_env_checker(name: str) -> None:
    env = gym.make(ENV_IDS[name])
    assert_only_allowed(caught_warnings(gym_check_env, env.unwrapped), name, "gymnasium")


@pytest.mark.parametrize("name", sorted(ENV_IDS))
def test_sb3_env_checker(name: str) -> None:
    env = gym.make(ENV_IDS[name])
    assert_only_allowed(caught_warnings(sb3_check_env, env.unwrapped), name, "sb3")


def test_a_non_pendulum_warning_fails_the_check() -> None:
    """The allowance is narrow: any other warning is reported for the pendulum too."""
    with pytest.raises(AssertionError):
        assert_only_allowed(
            [ACTION_SPACE_ADVICE["sb3"] + " ...", "A Box observation space minimum value is -inf"],
            "pendulum",
            "sb3",
        )
    with pytest.raises(AssertionError):
        assert_only_allowed([ACTION_SPACE_ADVICE["sb3"]], "docking2d", "sb3")


def test_ids_are_namespaced_versioned_and_without_time_limit() -> None:
    assert ENV_IDS == {
        "pendulum": "rta_ablation/Pendulum-v0",
        "docking2d": "rta_ablation/Docking2D-v0",
        "docking3d": "rta_ablation/Docking3D-v0",
    }
    for env_id in ENV_IDS.values():
        # The envs truncate themselves; a TimeLimit would duplicate the timeout handling.
        assert gym.spec(env_id).max_episode_steps is None
        env = gym.make(env_id)
        assert not any(isinstance(w, gym.wrappers.TimeLimit) for w in _wrapper_chain(env))


def _wrapper_chain(env: gym.Env[Any, Any]) -> list[gym.Env[Any, Any]]:
    chain = [env]
    while isinstance(chain[-1], gym.Wrapper):
        chain.append(chain[-1].env)
    return chain


def test_make_env_accepts_short_names_ids_and_parameter_overrides() -> None:
    env = make_env("docking3d", max_steps=7)
    assert env.unwrapped.params.dim == 3
    assert env.unwrapped.params.max_steps == 7
    assert make_env("rta_ablation/Pendulum-v0").unwrapped.params.max_steps == 200
    with pytest.raises(KeyError, match="cartpole"):
        make_env("cartpole")
