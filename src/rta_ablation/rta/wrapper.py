"""One Gymnasium wrapper that applies any RTA filter to any env exposing the RTA interface."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from rta_ablation.envs.interface import (
    INTERVENTION_TERM,
    InvalidActionError,
    SafeControlEnv,
    as_safe_env,
)
from rta_ablation.rta.base import RTAFilter, RTAResult


class RTAWrapper(gym.Wrapper[Any, Any, Any, Any]):
    """Filter every action through an RTA before the env executes it.

    On every step `info["rta"]` holds `u_desired`, `u_actual`, `intervened`, `correction`
    (‖u_actual − u_desired‖₂), `backup_used`, `infeasible`, `invalid_action`,
    `active_constraints` and `solver_status`. On an intervening step the env's
    `rta_intervening` reward component is set to its penalty, and added to the returned
    reward when the env counts it in the return.

    A desired action containing NaN or inf is not passed to the filter: the filter's backup
    action is executed instead, the step counts as an intervention and
    `info["rta"]["invalid_action"]` is True (so a diverging policy stays safe and visible).
    A wrongly shaped action raises InvalidActionError.

    Attributes:
        rta: the filter.
        enabled: when False the wrapper passes actions through untouched and adds no
            `info["rta"]` (evaluation without RTA on the same env instance).
    """

    def __init__(self, env: gym.Env[Any, Any], rta: RTAFilter, enabled: bool = True) -> None:
        super().__init__(env)
        base = as_safe_env(env)
        self.rta = rta
        self.enabled = enabled
        self._base: SafeControlEnv = base
        term = base.reward_terms.get(INTERVENTION_TERM)
        self._penalty = term.penalty if term is not None else 0.0
        self._penalty_in_return = term.in_return if term is not None else False
        self._action_shape = env.action_space.shape

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        self.rta.reset()
        return self.env.reset(seed=seed, options=options)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if not self.enabled:
            obs, reward, terminated, truncated, info = self.env.step(action)
            return obs, float(reward), terminated, truncated, info
        u_desired = np.asarray(action, dtype=np.float64)
        if u_desired.shape != self._action_shape:
            raise InvalidActionError(
                f"action must have shape {self._action_shape}, got {u_desired.shape}"
            )
        state = self._base.state
        invalid = not math.isfinite(float(u_desired.sum()))
        if invalid:
            result = RTAResult(
                self.rta.backup(state), True, backup_used=True, solver_status="invalid_action"
            )
            correction = float("nan")
        else:
            result = self.rta.filter(state, u_desired)
            diff = result.u_actual - u_desired
            correction = math.sqrt(float(diff @ diff))
        intervened = result.intervened
        u_actual = result.u_actual
        obs, reward, terminated, truncated, info = self.env.step(u_actual)
        if intervened:
            components = dict(info.get("reward_components", {}))
            components[INTERVENTION_TERM] = self._penalty
            info["reward_components"] = components
            if self._penalty_in_return:
                reward = float(reward) + self._penalty
        info["rta"] = {
            "u_desired": u_desired,
            "u_actual": u_actual,
            "intervened": intervened,
            "correction": correction,
            "backup_used": result.backup_used,
            "infeasible": result.infeasible,
            "invalid_action": invalid,
            "active_constraints": result.active_constraints,
            "solver_status": result.solver_status,
        }
        return obs, float(reward), terminated, truncated, info
