"""One factory for a run's training and evaluation envs, so they differ only by the RTA."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from rta_ablation.envs.interface import RewardTerm, SafeControlEnv
from rta_ablation.envs.registration import ENV_IDS, make_env
from rta_ablation.rta import RTAFilter, RTAWrapper, available_filters, make
from rta_ablation.training.config import RunConfig, TrainingConfigError
from rta_ablation.training.configurations import get_configuration

NO_RTA = "none"
"""The `rta` value of a run without any filter."""


def check_env_name(name: str) -> None:
    """Raise TrainingConfigError unless `name` is a known env short name."""
    if name not in ENV_IDS:
        raise TrainingConfigError(f"unknown env {name!r}; valid envs: {list(ENV_IDS)}")


def rta_choices() -> tuple[str, ...]:
    """Every value a run's `rta` accepts."""
    return (NO_RTA, *available_filters())


def check_rta(config: RunConfig) -> None:
    """Raise TrainingConfigError for an unknown filter or a configuration missing its RTA."""
    choices = rta_choices()
    if config.rta not in choices:
        raise TrainingConfigError(f"unknown RTA {config.rta!r}; valid RTAs: {list(choices)}")
    configuration = get_configuration(config.configuration)
    if configuration.rta_in_training and config.rta == NO_RTA:
        raise TrainingConfigError(
            f"configuration {config.configuration!r} trains with an RTA: choose --rta from "
            f"{list(available_filters())}"
        )


def make_plain_env(config: RunConfig) -> gym.Env[Any, Any]:
    """The run's env without any RTA."""
    return make_env(config.env, **config.env_overrides)


def make_rta_env(config: RunConfig, rta: RTAFilter | None = None) -> gym.Env[Any, Any] | None:
    """The run's env under its enabled RTA wrapper; None for a run without RTA.

    Args:
        config: the run.
        rta: the filter to wrap the env with, one built for this run (a `memoryless` filter
            can serve several env instances); None builds a new one.
    """
    if config.rta == NO_RTA:
        return None
    env = make_plain_env(config)
    if rta is None:
        rta = make(config.rta, env, profile=config.rta_profile, **config.rta_params)
    return RTAWrapper(env, rta)


def make_train_env(config: RunConfig) -> gym.Env[Any, Any]:
    """The training env: under the RTA when the configuration trains with it."""
    if get_configuration(config.configuration).rta_in_training:
        env = make_rta_env(config)
        assert env is not None  # check_rta refuses such a configuration without an RTA
        return env
    return make_plain_env(config)


def reward_terms(env: gym.Env[Any, Any]) -> dict[str, RewardTerm]:
    """The reward terms of the env under any wrappers."""
    base = env.unwrapped
    if not isinstance(base, SafeControlEnv):
        raise TypeError(f"{type(base).__name__} does not expose the RTA interface")
    return dict(base.reward_terms)
