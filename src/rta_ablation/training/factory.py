"""One factory for a run's training and evaluation envs, so they differ only by the RTA."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym

from rta_ablation.envs.interface import RewardTerm, SafeControlEnv
from rta_ablation.envs.registration import ENV_IDS, make_env
from rta_ablation.rta import RTAWrapper, available_filters, make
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


@dataclass
class RunEnv:
    """An env of the run and its RTA wrapper (None when the run has no RTA).

    Attributes:
        env: the outermost env (the wrapper, or the bare env).
        rta: the RTA wrapper; toggle `rta.enabled` to evaluate with or without it.
    """

    env: gym.Env[Any, Any]
    rta: RTAWrapper | None


def make_run_env(config: RunConfig, *, rta_enabled: bool) -> RunEnv:
    """Build the run's env; with an RTA wrapper when the run has an RTA.

    Args:
        config: the run.
        rta_enabled: initial `enabled` state of the wrapper.
    """
    env = make_env(config.env, **config.env_overrides)
    if config.rta == NO_RTA:
        return RunEnv(env, None)
    rta = RTAWrapper(env, make(config.rta, env, profile=config.rta_profile), enabled=rta_enabled)
    return RunEnv(rta, rta)


def make_train_env(config: RunConfig) -> gym.Env[Any, Any]:
    """The training env: filtered when the configuration trains with the RTA."""
    if get_configuration(config.configuration).rta_in_training:
        return make_run_env(config, rta_enabled=True).env
    return make_env(config.env, **config.env_overrides)


def reward_terms(env: gym.Env[Any, Any]) -> dict[str, RewardTerm]:
    """The reward terms of the env under any wrappers."""
    base = env.unwrapped
    if not isinstance(base, SafeControlEnv):
        raise TypeError(f"{type(base).__name__} does not expose the RTA interface")
    return dict(base.reward_terms)
