"""One-step predictions of the desired action and the wrapper's predicted transition (nsa)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from rta_ablation import rta
from rta_ablation.envs import MissingInterfaceError, PredictableEnv, ScaleObservation, make_env
from rta_ablation.rta import FILTER_NAMES, PredictedStep, RTAConfigError, RTAWrapper, predicts
from rta_ablation.rta.base import RTAResult


def _docking_filters(profile: str) -> list[tuple[str, Any, Any]]:
    env = make_env("docking2d")
    return [(name, env, rta.make(name, env, profile=profile)) for name in FILTER_NAMES]


@pytest.mark.parametrize("profile", ["paper", "act3"])
def test_every_built_in_filter_predicts_with_its_own_model(profile: str) -> None:
    rng = np.random.default_rng(3)
    for name, env, f in _docking_filters(profile):
        assert predicts(f), name
        for _ in range(20):
            s = np.concatenate([rng.uniform(-150, 150, 2), rng.uniform(-2, 2, 2)])
            u = rng.uniform(-1.5, 1.5, 2)  # also beyond the thrust bounds
            clipped = np.clip(u, -1.0, 1.0)
            model = f.model
            if getattr(f, "predict_raw", False):  # the simplex monitors of act3
                expected = model.a @ s + model.b @ u
            else:
                expected = model.step(s, clipped)
            np.testing.assert_array_equal(f.predict(s, u), expected)
            if profile == "paper":  # the env's own model
                np.testing.assert_array_equal(f.predict(s, u), env.unwrapped.dynamics.step(s, u))
    pendulum = make_env("pendulum")
    f = rta.make("implicit_simplex", pendulum)
    s, u = np.array([0.7, 2.0]), np.array([20.0])
    np.testing.assert_array_equal(f.predict(s, u), pendulum.unwrapped.dynamics.step(s, u))


@pytest.mark.parametrize("name", FILTER_NAMES)
def test_intervening_steps_carry_the_desired_action_predicted_transition(name: str) -> None:
    env = make_env("docking2d", docking_speed=0.01, speed_limit_slope=0.0001)
    f = rta.make(name, env)
    wrapped = RTAWrapper(env, f, predict=True)
    wrapped.reset(seed=0)
    rng = np.random.default_rng(0)
    seen = {True: 0, False: 0}
    for _ in range(60):
        state = env.unwrapped.state
        u = rng.uniform(-1, 1, 2).astype(np.float32)
        _, _, _, _, info = wrapped.step(u)
        record = info["rta"]
        seen[record["intervened"]] += 1
        if not record["intervened"]:
            assert "predicted" not in record
            continue
        predicted = record["predicted"]
        assert isinstance(predicted, PredictedStep)
        nxt = env.unwrapped.dynamics.step(state, u.astype(np.float64))
        np.testing.assert_array_equal(predicted.state, nxt)
        np.testing.assert_array_equal(predicted.observation, nxt.astype(np.float32))
        d0, d1 = np.linalg.norm(state[:2]), np.linalg.norm(nxt[:2])
        assert predicted.reward_components["proximity"] == pytest.approx(0.0125 * (d0 - d1))
        assert predicted.reward_components["rta_intervening"] == 0.0
        assert (predicted.terminated, predicted.truncated) == (False, False)
    assert seen[True] and seen[False]


def test_the_pendulum_predicted_transition_ends_where_the_env_would() -> None:
    env = make_env("pendulum")
    wrapped = RTAWrapper(env, rta.make("implicit_simplex", env), predict=True)
    # Falling fast near the limit: full torque further out leaves the admissible set.
    wrapped.reset(options={"state": [0.9, 1.0]})
    _, _, terminated, _, info = wrapped.step(np.array([15.0], dtype=np.float32))
    predicted = info["rta"]["predicted"]
    assert info["rta"]["intervened"] and not terminated
    assert abs(predicted.state[0]) > 1.0
    assert predicted.terminated and predicted.termination_reason == "unsafe"
    assert predicted.reward_components["unsafe"] == -1.0


def test_no_prediction_for_an_invalid_action() -> None:
    env = make_env("pendulum")
    wrapped = RTAWrapper(env, rta.make("implicit_simplex", env), predict=True)
    wrapped.reset(seed=1)
    _, _, _, _, info = wrapped.step(np.array([np.nan], dtype=np.float32))
    assert info["rta"]["intervened"] and "predicted" not in info["rta"]


class _NoPredict:
    name = "no_predict"

    def filter(self, state: np.ndarray, u_desired: np.ndarray) -> RTAResult:
        return RTAResult(u_desired, False)

    def reset(self) -> None:
        pass

    def backup(self, state: np.ndarray) -> np.ndarray:
        return np.zeros(1)


class _Plain(gym.Wrapper[Any, Any, Any, Any]):
    """Hides `step_outcome` by exposing only the RTA interface under `unwrapped`."""

    class _Base:
        def __init__(self, env: Any) -> None:
            self.state = env.state
            self.dynamics, self.constraints = env.dynamics, env.constraints
            self.reward_terms = env.reward_terms

    @property
    def unwrapped(self) -> Any:
        return self._Base(self.env.unwrapped)


def test_prediction_needs_a_predicting_filter_a_predictable_env_and_no_obs_wrapper() -> None:
    env = make_env("pendulum")
    assert isinstance(env.unwrapped, PredictableEnv)
    with pytest.raises(RTAConfigError, match="filter 'no_predict' has no one-step prediction"):
        RTAWrapper(env, _NoPredict(), predict=True)
    RTAWrapper(env, _NoPredict())  # fine without prediction
    f = rta.make("implicit_simplex", env)
    with pytest.raises(MissingInterfaceError, match="_Base has no step_outcome"):
        RTAWrapper(_Plain(env), f, predict=True)
    scaled = ScaleObservation(env, [1.0, 1.0, 8.0])
    with pytest.raises(MissingInterfaceError, match="observation wrapper ScaleObservation"):
        RTAWrapper(scaled, f, predict=True)
