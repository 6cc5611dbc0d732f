"""Gymnasium registration of the study's environments under the `rta_ablation` namespace."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

NAMESPACE = "rta_ablation"

ENV_IDS: dict[str, str] = {
    "pendulum": f"{NAMESPACE}/Pendulum-v0",
    "docking2d": f"{NAMESPACE}/Docking2D-v0",
    "docking3d": f"{NAMESPACE}/Docking3D-v0",
}
"""Short names used in configs → versioned Gymnasium ids."""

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


def make_env(name: str, **kwargs: Any) -> gym.Env[Any, Any]:
    """Build an env from its short name (`pendulum`, `docking2d`, `docking3d`) or its id.

    Keyword arguments override fields of the env's parameter dataclass.
    """
    register_envs()
    env_id = ENV_IDS.get(name, name)
    if env_id not in gym.registry:
        raise KeyError(
            f"unknown environment {name!r}; valid names: {sorted(ENV_IDS)} "
            f"(or a registered Gymnasium id)"
        )
    return gym.make(env_id, **kwargs)
