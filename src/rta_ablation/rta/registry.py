"""Filters by name: `make(name, env, profile, **params)` and the registry users extend."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym

from rta_ablation.envs.interface import as_safe_env, missing_members
from rta_ablation.envs.registration import make_env
from rta_ablation.rta.base import RTAConfigError, RTAFilter
from rta_ablation.rta.designs import FILTER_NAMES, PROFILES, design_for
from rta_ablation.user_code import IMPORTS_HINT, REFERENCE_FORM, is_reference, load_reference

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


def check_filter(name: str) -> None:
    """Raise unless `name` is a built-in or registered filter, or a loadable reference.

    Raises:
        RTAConfigError: an unknown name, listing the valid ones.
        UserCodeError: a reference `package.module:attr` that cannot be loaded.
    """
    if name not in FILTER_NAMES:
        _user_factory(name)


def _user_factory(name: str) -> FilterFactory:
    if name in _USER_FILTERS:
        return _USER_FILTERS[name]
    if is_reference(name):
        return load_reference(name)
    raise RTAConfigError(
        f"unknown RTA filter {name!r}; valid filters: {list(available_filters())} or a filter "
        f"factory {REFERENCE_FORM} ({IMPORTS_HINT})"
    )


def make(
    name: str, env: gym.Env[Any, Any] | str, profile: str = "paper", **params: Any
) -> RTAFilter:
    """Build the filter `name` for `env` (an env instance, or any name `make_env` takes).

    Args:
        name: one of `available_filters()`, or a reference `package.module:attr` to a
            factory `factory(env, profile, **params) -> RTAFilter` (a class or function).
        env: the env whose dynamics and constraints the filter uses.
        profile: "paper" (default) or "act3" (see docs/rta.md).
        **params: filter parameters (e.g. `on_infeasible="passthrough"`, `horizon=5`).

    Raises:
        RTAConfigError: unknown name, profile or parameter, naming the valid choices; a
            factory that does not build an `RTAFilter`.
        MissingInterfaceError: an env without the RTA interface, naming what it lacks.
        UserCodeError: a reference that cannot be loaded.
    """
    if profile not in PROFILES:
        raise RTAConfigError(f"unknown RTA profile {profile!r}; valid profiles: {list(PROFILES)}")
    base = as_safe_env(make_env(env) if isinstance(env, str) else env)
    if name in FILTER_NAMES:
        return design_for(base)(name, base, profile, params)
    built = _user_factory(name)(base, profile, **params)
    missing = missing_members(built, RTAFilter)
    if missing:
        raise RTAConfigError(
            f"filter {name!r} built a {type(built).__name__}, which lacks {', '.join(missing)} "
            "of the RTAFilter protocol (see docs/interface.md)"
        )
    return built
