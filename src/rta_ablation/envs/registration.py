"""Gymnasium registration of the study's environments under the `rta_ablation` namespace."""

from __future__ import annotations

import inspect
from typing import Any

import gymnasium as gym

from rta_ablation.errors import UserError
from rta_ablation.user_code import REFERENCE_FORM, UserCodeError, is_reference, load_reference

NAMESPACE = "rta_ablation"

ENV_IDS: dict[str, str] = {
    "pendulum": f"{NAMESPACE}/Pendulum-v0",
    "docking2d": f"{NAMESPACE}/Docking2D-v0",
    "docking3d": f"{NAMESPACE}/Docking3D-v0",
}
"""Short names used in configs → versioned Gymnasium ids."""

ENV_CHOICES = f"{list(ENV_IDS)}, a registered Gymnasium id or an env factory {REFERENCE_FORM}"
"""Every form an env name takes, for error messages."""

_ENTRY_POINTS = {
    "pendulum": "rta_ablation.envs.pendulum:PendulumEnv",
    "docking2d": "rta_ablation.envs.docking:Docking2DEnv",
    "docking3d": "rta_ablation.envs.docking:Docking3DEnv",
}


def register_envs() -> None:
    """Register every env (idempotent). The envs count their own steps and truncate, so
    Gymnasium's TimeLimit is not added (it would duplicate the timeout reward)."""
    for short, env_id in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=_ENTRY_POINTS[short])


class UnknownEnvError(UserError, KeyError):
    """An env name that is no short name, registered Gymnasium id or reference."""

    def __str__(self) -> str:
        return str(self.args[0])


def env_name(name: str) -> str:
    """The name a run records for the env `name`, once checked: the short name of one of the
    study's envs (named by short name or Gymnasium id), else `name` itself (a registered
    Gymnasium id, or a reference `package.module:attr` to an env class or factory).

    Raises:
        UnknownEnvError: none of these, naming the valid forms.
        UserCodeError: a reference that cannot be loaded.
    """
    register_envs()
    if is_reference(name):
        load_reference(name)
        return name
    short = {env_id: short for short, env_id in ENV_IDS.items()}.get(name, name)
    if short not in ENV_IDS and name not in gym.registry:
        raise UnknownEnvError(f"unknown env {name!r}; valid envs: {ENV_CHOICES}")
    return short


def make_env(name: str, **kwargs: Any) -> gym.Env[Any, Any]:
    """Build an env from its short name (`pendulum`, `docking2d`, `docking3d`), a registered
    Gymnasium id, or a reference `package.module:attr` to an env class or a function
    returning an env.

    Keyword arguments override fields of the env's parameter dataclass (the study's envs),
    or are passed to the class or function a reference names.

    Raises:
        UnknownEnvError: an unknown name (see `env_name`).
        UserCodeError: a reference that cannot be loaded or that does not build a
            `gymnasium.Env`.
    """
    if is_reference(name):
        factory = load_reference(name)
        try:
            inspect.signature(factory).bind(**kwargs)
        except TypeError as exc:
            raise UserCodeError(f"{name} cannot take the env parameters {kwargs}: {exc}") from None
        except ValueError:
            pass  # no signature to check (a builtin): the call below tells
        env = factory(**kwargs)
        if not isinstance(env, gym.Env):
            raise UserCodeError(f"{name} built a {type(env).__name__}, not a gymnasium.Env")
        return env
    return gym.make(ENV_IDS.get(env_name(name), name), **kwargs)
