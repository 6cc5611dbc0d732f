"""One Gymnasium wrapper that applies any RTA filter to any env exposing the RTA interface."""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np

from rta_ablation.envs.interface import (
    INTERVENTION_TERM,
    FloatArray,
    InvalidActionError,
    MissingInterfaceError,
    PredictableEnv,
    SafeControlEnv,
    as_safe_env,
)
from rta_ablation.rta.base import RTAConfigError, RTAFilter, RTAResult, predicts


class PredictedStep(NamedTuple):
    """The transition the agent's desired action would have made, as the filter predicts it.

    Attributes:
        state: the filter's predicted next state.
        observation: the env's observation of `state`.
        reward_components: the env's reward components of the predicted transition; no RTA
            acted in it, so `rta_intervening` is 0.
        terminated: the env's termination rules hold at `state` (e.g. the pendulum beyond
            its angle limit, a docking crash).
        truncated: the step would end the episode by its time limit (and not terminate it).
        termination_reason: as `info["termination_reason"]` of a real step.
    """

    state: FloatArray
    observation: Any
    reward_components: dict[str, float]
    terminated: bool
    truncated: bool
    termination_reason: str | None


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

    With `predict`, an intervening step (with a valid desired action) also holds
    `info["rta"]["predicted"]`, a `PredictedStep`: the filter's `predict` of the desired
    action from the step's state, scored by the env's `step_outcome` before the env steps
    (so with the episode's counters of that step). The filter must offer `predict`
    (`OneStepPredictor`), the env `step_outcome` (`PredictableEnv`), and no observation
    wrapper may sit between the two (its observations would differ from the env's own).

    Attributes:
        rta: the filter.
        enabled: when False the wrapper passes actions through untouched and adds no
            `info["rta"]` (evaluation without RTA on the same env instance).
        predict: add `info["rta"]["predicted"]` on intervening steps.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        rta: RTAFilter,
        enabled: bool = True,
        predict: bool = False,
    ) -> None:
        super().__init__(env)
        base = as_safe_env(env)
        self.rta = rta
        self.enabled = enabled
        self.predict = predict
        if predict:
            check_predictable(env, rta)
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
        predicted = (
            self._predicted(state, u_desired)
            if intervened and self.predict and not invalid
            else None
        )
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
        if predicted is not None:
            info["rta"]["predicted"] = predicted
        return obs, float(reward), terminated, truncated, info

    def _predicted(self, state: FloatArray, u_desired: FloatArray) -> PredictedStep:
        nxt = self.rta.predict(state, u_desired)  # type: ignore[attr-defined]
        base: Any = self._base
        obs, _, terminated, truncated, info = base.step_outcome(state, u_desired, nxt)
        return PredictedStep(
            nxt,
            obs,
            dict(info["reward_components"]),
            bool(terminated),
            bool(truncated),
            info.get("termination_reason"),
        )


def check_predictable(env: gym.Env[Any, Any], rta: RTAFilter) -> None:
    """Raise unless `RTAWrapper(env, rta, predict=True)` can predict the desired action's
    transition.

    Raises:
        RTAConfigError: the filter has no `predict` (`OneStepPredictor`).
        MissingInterfaceError: the env has no `step_outcome` (`PredictableEnv`), or an
            observation wrapper sits between it and the RTA wrapper.
    """
    if not predicts(rta):
        raise RTAConfigError(
            f"filter {getattr(rta, 'name', type(rta).__name__)!r} has no one-step prediction "
            "predict(state, u_desired) -> next_state (OneStepPredictor, see docs/rta.md)"
        )
    base = env.unwrapped
    if not isinstance(base, PredictableEnv):
        raise MissingInterfaceError(
            f"{type(base).__name__} has no step_outcome(state, action, next_state) "
            "(PredictableEnv, see docs/interface.md)"
        )
    layer: Any = env
    while layer is not base:
        if isinstance(layer, gym.ObservationWrapper):
            raise MissingInterfaceError(
                f"observation wrapper {type(layer).__name__} sits between the env and the "
                "RTA wrapper: the predicted observation would miss it"
            )
        layer = layer.env
