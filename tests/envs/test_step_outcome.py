"""`step_outcome`: what `step` would report for a transition, without taking it."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import rta_ablation  # noqa: F401  (registers the envs)
from rta_ablation.envs import PredictableEnv, make_env


def _same(a: tuple[Any, ...], b: tuple[Any, ...]) -> None:
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1:] == b[1:]


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("pendulum", {"max_steps": 20}),
        ("pendulum", {"max_steps": 20, "reward_state": "pre"}),
        ("docking2d", {"max_steps": 20, "max_delta_v": 0.5}),
        ("docking3d", {"max_steps": 20, "observation_scale": [100.0, 0.5]}),
    ],
)
def test_step_outcome_is_what_step_returns_and_changes_nothing(
    name: str, overrides: dict[str, Any]
) -> None:
    env = make_env(name, **overrides)
    base = env.unwrapped
    assert isinstance(base, PredictableEnv)
    env.reset(seed=4)
    rng = np.random.default_rng(4)
    high = env.action_space.high
    ends = set()
    for _ in range(60):
        # An agent's float32 action, beyond the bounds too, as the RTA wrapper passes it on.
        action = rng.uniform(-1.5 * high, 1.5 * high).astype(np.float32)
        u = action.astype(np.float64)
        state = base.state
        nxt = base.dynamics.step(state, u)
        predicted = base.step_outcome(state, u, nxt)
        again = base.step_outcome(state, u, nxt)
        np.testing.assert_array_equal(base.state, state)
        _same(predicted, again)
        _same(predicted, env.step(action))
        if predicted[2] or predicted[3]:
            ends.add(predicted[4]["termination_reason"])
            env.reset(seed=len(ends))
    assert ends  # an episode end (timeout, fuel or unsafe) was predicted as the env ends it
