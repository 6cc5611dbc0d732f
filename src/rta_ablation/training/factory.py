"""One factory for a run's training and evaluation envs, so they differ only by the RTA."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym

from rta_ablation.envs.interface import (
    InvalidParameterError,
    MissingInterfaceError,
    RewardTerm,
    as_safe_env,
)
from rta_ablation.envs.noise import NoisyEnv, noise_stds, perturbation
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
from rta_ablation.training.config import NoiseConfig, RunConfig, check_noise_names
from rta_ablation.training.configurations import Configuration
from rta_ablation.training.schema import TrainingConfigError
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


def check_rta(config: RunConfig, configuration: Configuration) -> None:
    """Raise TrainingConfigError for an unknown filter or a configuration (the run's)
    missing its RTA (UserCodeError for a reference that cannot be loaded)."""
    if config.rta != NO_RTA:
        try:
            check_filter(config.rta)
        except RTAConfigError:
            raise TrainingConfigError(
                f"unknown RTA {config.rta!r}; valid RTAs: {list(rta_choices())} or a filter "
                f"factory {REFERENCE_FORM} ({IMPORTS_HINT})"
            ) from None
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


EnvFactory = Callable[[], gym.Env[Any, Any]]
"""Builds one more instance of an env."""


def noisy_plant(config: RunConfig, noise: NoiseConfig) -> EnvFactory:
    """A factory of the run's env under the noise setting `noise`: its plant parameters
    perturbed, its observations and executed actions noisy (`envs.noise.NoisyEnv`).

    Raises:
        InvalidParameterError: a setting that does not fit the env (a parameter it does not
            declare, a list of standard deviations of the wrong length), naming the valid
            values.
    """
    nominal = make_plain_env(config)
    params = getattr(nominal.unwrapped, "params", None)
    overrides = dict(config.env_overrides)
    if noise.params:
        if params is None:
            raise InvalidParameterError(
                f"env {config.env!r} has no parameter dataclass `params` to perturb"
            )
        overrides.update(perturbation(params, noise.params))
    obs_std = noise_stds("obs_std", noise.obs_std, nominal.observation_space.shape)
    action_std = noise_stds("action_std", noise.action_std, nominal.action_space.shape)

    def build() -> gym.Env[Any, Any]:
        return NoisyEnv(make_env(config.env, **overrides), obs_std, action_std, noise.seed)

    return build


def check_noise(config: RunConfig, settings: Sequence[NoiseConfig], where: str) -> None:
    """Raise TrainingConfigError for a noise setting that does not fit the run's env (each
    setting's plant is built once).

    Args:
        config: the resolved run (its `env_overrides` complete).
        settings: the noise settings.
        where: what holds them, for the message (e.g. "evaluation.noise").
    """
    check_noise_names(settings, where)
    for i, setting in enumerate(settings):
        try:
            noisy_plant(config, setting)()
        except InvalidParameterError as exc:
            raise TrainingConfigError(
                f"{where}[{i}] ({setting.name}) on env {config.env!r}: {exc}"
            ) from None


def make_rta_env(
    config: RunConfig,
    rta: RTAFilter | None = None,
    predict: bool = False,
    plant: EnvFactory | None = None,
) -> gym.Env[Any, Any] | None:
    """The run's env under its enabled RTA wrapper; None for a run without RTA.

    Args:
        config: the run.
        rta: the filter to wrap the env with, one built for this run (a `memoryless` filter
            can serve several env instances); None builds a new one.
        predict: the wrapper reports the desired action's predicted transition on
            intervening steps (`RTAWrapper`'s `predict`).
        plant: builds the env the filter wraps (e.g. `noisy_plant`); None is the run's own
            env. A new filter is always built from the run's nominal env, so under a
            perturbed plant it keeps the nominal model.
    """
    if config.rta == NO_RTA:
        return None
    env = make_plain_env(config) if plant is None else plant()
    if rta is None:
        model = env if plant is None else make_plain_env(config)
        rta = make(config.rta, model, profile=config.rta_profile, **config.rta_params)
    return RTAWrapper(env, rta, predict=predict)


def make_train_env(config: RunConfig, configuration: Configuration) -> gym.Env[Any, Any]:
    """The training env: under the RTA when the configuration (the run's) trains with it,
    reporting predicted transitions when it stores estimated ones."""
    if configuration.rta_in_training:
        env = make_rta_env(config, predict=configuration.estimated_transitions)
        assert env is not None  # check_rta refuses such a configuration without an RTA
        return env
    return make_plain_env(config)


def reward_terms(env: gym.Env[Any, Any]) -> dict[str, RewardTerm]:
    """The reward terms of the env under any wrappers (MissingInterfaceError without them)."""
    return dict(as_safe_env(env).reward_terms)
