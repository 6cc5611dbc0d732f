"""The training configurations of the paper: RTA use, learning reward and stored action."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from rta_ablation.envs.interface import RewardTerm
from rta_ablation.training.schema import TrainingConfigError


@dataclass(frozen=True)
class Configuration:
    """How a configuration connects the RTA to learning.

    Attributes:
        name: registry name.
        rta_in_training: the RTA filters the agent's actions while it trains.
        punishes: safety reward components are added to the learning reward.
        corrected_action: the executed (filtered) action is stored for learning instead of
            the agent's own.
        summary: one line for listings.
        estimated_transitions: on an intervening step a second transition is stored: the
            agent's desired action with the next observation, learning reward and episode
            end of the state the filter predicts for it (off-policy algorithms only).
    """

    name: str
    rta_in_training: bool
    punishes: bool
    corrected_action: bool
    summary: str
    estimated_transitions: bool = False


CONFIGURATIONS: dict[str, Configuration] = {
    c.name: c
    for c in (
        Configuration("baseline", False, False, False, "no RTA; task reward only"),
        Configuration(
            "baseline_punishment", False, True, False, "no RTA; task reward + unsafe punishment"
        ),
        Configuration("rta_no_punishment", True, False, False, "RTA on; task reward only"),
        Configuration(
            "rta_punishment", True, True, False, "RTA on; task reward + intervention punishment"
        ),
        Configuration(
            "rta_corrected_action", True, False, True, "RTA on; the filtered action is learnt"
        ),
        Configuration(
            "nsa",
            True,
            False,
            True,
            "RTA on; the filtered action is learnt, plus the desired action's predicted "
            "transition (SAC)",
            estimated_transitions=True,
        ),
    )
}
"""Every configuration by name: the paper's (1)–(5), then (6), the Neural Simplex
Architecture, which the paper describes but does not run. `nsa` builds on
`rta_corrected_action` (the paper's configurations each build on the previous ones, and (5)
replaces the punishment by the correction): the executed transition holds the filtered
action and the task reward, and an intervening step adds the estimated transition."""

OFF_POLICY_ALGORITHMS = ("sac",)
"""Algorithms whose replay buffer can take the estimated transitions of `nsa`."""


def check_algorithm(configuration: Configuration, algo: str) -> None:
    """Raise TrainingConfigError when the configuration cannot train with `algo`."""
    if configuration.estimated_transitions and algo not in OFF_POLICY_ALGORITHMS:
        raise TrainingConfigError(
            f"configuration {configuration.name!r} needs an off-policy algorithm "
            f"({', '.join(OFF_POLICY_ALGORITHMS)}); {algo!r} learns only from transitions "
            "its current policy collected"
        )


def get_configuration(name: str) -> Configuration:
    """The configuration `name`, or TrainingConfigError listing the valid names."""
    try:
        return CONFIGURATIONS[name]
    except KeyError:
        raise TrainingConfigError(
            f"unknown configuration {name!r}; valid configurations: {list(CONFIGURATIONS)}"
        ) from None


def safety_components(reward_terms: Mapping[str, RewardTerm]) -> tuple[str, ...]:
    """Names of the env's safety reward components, in the env's order."""
    return tuple(name for name, term in reward_terms.items() if term.kind == "safety")


def resolve_punished(
    configuration: Configuration,
    reward_terms: Mapping[str, RewardTerm],
    punished: Sequence[str] | None,
) -> tuple[str, ...]:
    """The safety components a run adds to its learning reward.

    Args:
        configuration: the run's configuration.
        reward_terms: the env's reward terms.
        punished: the run's explicit choice, or None for the configuration's default
            (every safety component for a punishing configuration, none otherwise).

    Raises:
        TrainingConfigError: a name that is not a safety component of the env, a punishing
            configuration with nothing to punish, or punishment in a configuration without.
    """
    valid = safety_components(reward_terms)
    if punished is None:
        return valid if configuration.punishes else ()
    chosen = tuple(punished)
    unknown = [name for name in chosen if name not in valid]
    if unknown:
        raise TrainingConfigError(
            f"punished component(s) {unknown} are not safety components of the env; "
            f"valid: {list(valid)}"
        )
    if len(set(chosen)) != len(chosen):
        raise TrainingConfigError(f"punished components repeat a name: {list(chosen)}")
    if configuration.punishes and not chosen:
        raise TrainingConfigError(
            f"configuration {configuration.name!r} punishes: give at least one of {list(valid)}"
        )
    if not configuration.punishes and chosen:
        raise TrainingConfigError(
            f"configuration {configuration.name!r} does not punish; punished must be empty "
            f"(got {list(chosen)}); use baseline_punishment or rta_punishment"
        )
    return chosen


def learning_components(
    reward_terms: Mapping[str, RewardTerm], punished: Sequence[str]
) -> tuple[str, ...]:
    """Components summed into the learning reward: every task component, then `punished`."""
    task = tuple(name for name, term in reward_terms.items() if term.kind == "task")
    return task + tuple(punished)
