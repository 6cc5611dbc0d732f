"""One factory for a run's training and evaluation envs, so they differ only by the RTA."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from rta_ablation.envs.interface import MissingInterfaceError, RewardTerm, as_safe_env
from rta_ablation.envs.registration import UnknownEnvError, env_name, make_env
from rta_ablation.rta import (
    FILTER_NAMES,
    RTAConfigError,
    RTAFilter,
    RTAWrapper,
    available_filters,
    check_filter,
    make,
)
from rta_ablation.rta.wrapper import check_predictable
from rta_ablation.training.config import RunConfig, TrainingConfigError
from rta_ablation.training.configurations import get_configuration
from rta_ablation.user_code import IMPORTS_HINT, REFERENCE_FORM

NO_RTA = "none"
"""The `rta` value of a run without any filter."""


def check_env_name(name: str) -> str:
    """The name a run records for the env `name` (see `rta_ablation.envs.env_name`).

    Raises:
        TrainingConfigError: an unknown env, naming the valid forms.
        UserCodeError: a reference that cannot be loaded.
    """
    try:
        return env_name(name)
    except UnknownEnvError as exc:
        raise TrainingConfigError(f"{exc} ({IMPORTS_HINT})") from None


def rta_choices() -> tuple[str, ...]:
    """Every value a run's `rta` accepts."""
    return (NO_RTA, *available_filters())


def check_rta(config: RunConfig) -> None:
    """Raise TrainingConfigError for an unknown filter or a configuration missing its RTA
    (UserCodeError for a reference that cannot be loaded)."""
    if config.rta != NO_RTA:
        try:
            check_filter(config.rta)
        except RTAConfigError:
            raise TrainingConfigError(
                f"unknown RTA {config.rta!r}; valid RTAs: {list(rta_choices())} or a filter "
                f"factory {REFERENCE_FORM} ({IMPORTS_HINT})"
            ) from None
    configuration = get_configuration(config.configuration)
    if configuration.rta_in_training and config.rta == NO_RTA:
        raise TrainingConfigError(
            f"configuration {config.configuration!r} trains with an RTA: choose --rta from "
            f"{list(available_filters())}"
        )


def check_estimates(configuration: str, name: str, env: gym.Env[Any, Any], rta: RTAFilter) -> None:
    """Raise TrainingConfigError unless the filter `name` can estimate the desired action's
    transition on `env` (what a configuration with estimated transitions needs)."""
    try:
        check_predictable(env, rta)
    except (RTAConfigError, MissingInterfaceError) as exc:
        raise TrainingConfigError(
            f"configuration {configuration!r} needs the RTA's one-step prediction, which "
            f"{name!r} on {type(env.unwrapped).__name__} lacks: {exc}; filters that have it: "
            f"{list(FILTER_NAMES)} (those the env defines)"
        ) from None


def make_plain_env(config: RunConfig) -> gym.Env[Any, Any]:
    """The run's env without any RTA."""
    return make_env(config.env, **config.env_overrides)


def make_rta_env(
    config: RunConfig, rta: RTAFilter | None = None, predict: bool = False
) -> gym.Env[Any, Any] | None:
    """The run's env under its enabled RTA wrapper; None for a run without RTA.

    Args:
        config: the run.
        rta: the filter to wrap the env with, one built for this run (a `memoryless` filter
            can serve several env instances); None builds a new one.
        predict: the wrapper reports the desired action's predicted transition on
            intervening steps (`RTAWrapper`'s `predict`).
    """
    if config.rta == NO_RTA:
        return None
    env = make_plain_env(config)
    if rta is None:
        rta = make(config.rta, env, profile=config.rta_profile, **config.rta_params)
    return RTAWrapper(env, rta, predict=predict)


def make_train_env(config: RunConfig) -> gym.Env[Any, Any]:
    """The training env: under the RTA when the configuration trains with it, reporting
    predicted transitions when the configuration stores estimated ones."""
    configuration = get_configuration(config.configuration)
    if configuration.rta_in_training:
        env = make_rta_env(config, predict=configuration.estimated_transitions)
        assert env is not None  # check_rta refuses such a configuration without an RTA
        return env
    return make_plain_env(config)


def reward_terms(env: gym.Env[Any, Any]) -> dict[str, RewardTerm]:
    """The reward terms of the env under any wrappers (MissingInterfaceError without them)."""
    return dict(as_safe_env(env).reward_terms)
