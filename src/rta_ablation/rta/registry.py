"""Filters by name: `make(name, env, profile, **params)` and the registry users extend."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym

from rta_ablation.envs.interface import SafeControlEnv
from rta_ablation.envs.registration import make_env
from rta_ablation.rta.base import RTAConfigError, RTAFilter
from rta_ablation.rta.designs import FILTER_NAMES, PROFILES, design_for

FilterFactory = Callable[..., RTAFilter]
"""`factory(env, profile, **params) -> RTAFilter` for a user-registered filter."""

_USER_FILTERS: dict[str, FilterFactory] = {}


def available_filters() -> tuple[str, ...]:
    """Every filter name `make` accepts: the built-in ones, then user-registered ones."""
    return FILTER_NAMES + tuple(sorted(_USER_FILTERS))


def register(name: str, factory: FilterFactory, *, overwrite: bool = False) -> None:
    """Add a filter under `name`; `factory(env, profile, **params)` builds it for an env."""
    if name in FILTER_NAMES or (name in _USER_FILTERS and not overwrite):
        raise RTAConfigError(f"a filter named {name!r} is already registered")
    _USER_FILTERS[name] = factory


def _as_safe_env(env: gym.Env[Any, Any] | str) -> SafeControlEnv:
    base = (make_env(env) if isinstance(env, str) else env).unwrapped
    if not isinstance(base, SafeControlEnv):
        raise TypeError(
            f"{type(base).__name__} does not expose the RTA interface (state, dynamics, "
            "constraints, reward_terms); see docs/interface.md"
        )
    return base


def make(
    name: str, env: gym.Env[Any, Any] | str, profile: str = "paper", **params: Any
) -> RTAFilter:
    """Build the filter `name` for `env` (an env instance, a short name or a Gymnasium id).

    Args:
        name: one of `available_filters()`.
        env: the env whose dynamics and constraints the filter uses.
        profile: "paper" (default) or "act3" (see docs/rta.md).
        **params: filter parameters (e.g. `on_infeasible="passthrough"`, `horizon=5`).

    Raises:
        RTAConfigError: unknown name, profile or parameter, naming the valid choices.
    """
    if profile not in PROFILES:
        raise RTAConfigError(f"unknown RTA profile {profile!r}; valid profiles: {list(PROFILES)}")
    base = _as_safe_env(env)
    if name in _USER_FILTERS:
        return _USER_FILTERS[name](base, profile, **params)
    if name not in FILTER_NAMES:
        raise RTAConfigError(
            f"unknown RTA filter {name!r}; valid filters: {list(available_filters())}"
        )
    return design_for(base)(name, base, profile, params)
