"""The RTA wrapper: info["rta"], the intervention reward component, bad actions."""

from __future__ import annotations

import numpy as np
import pytest

from rta_ablation import rta
from rta_ablation.envs import InvalidActionError, make_env
from rta_ablation.rta import RTAWrapper

RTA_KEYS = {
    "u_desired",
    "u_actual",
    "intervened",
    "correction",
    "backup_used",
    "infeasible",
    "invalid_action",
    "active_constraints",
    "solver_status",
}


def braking_docking_env():
    env = make_env("docking2d")
    wrapped = RTAWrapper(env, rta.make("explicit_simplex", env))
    wrapped.reset(seed=0, options={"state": [100.0, 0.0, -0.4, 0.0]})
    return wrapped


def test_docking_intervention_is_recorded_and_punished_in_the_return() -> None:
    env = braking_docking_env()
    _, reward, _, _, info = env.step(np.array([-1.0, 0.0], dtype=np.float32))
    record = info["rta"]
    assert set(record) == RTA_KEYS
    assert record["intervened"] and record["backup_used"]
    assert record["correction"] == pytest.approx(np.linalg.norm(record["u_actual"] - [-1, 0]))
    components = info["reward_components"]
    assert components["rta_intervening"] == pytest.approx(-0.001)
    assert reward == pytest.approx(sum(components.values()))


def test_the_env_executes_the_filtered_action() -> None:
    env = braking_docking_env()
    before = env.unwrapped.state
    _, _, _, _, info = env.step(np.array([-1.0, 0.0]))
    expected = env.unwrapped.dynamics.step(before, info["rta"]["u_actual"])
    np.testing.assert_allclose(env.unwrapped.state, expected)


def test_pendulum_intervention_component_is_reported_but_not_in_the_return() -> None:
    env = make_env("pendulum")
    wrapped = RTAWrapper(env, rta.make("implicit_simplex", env))
    wrapped.reset(seed=0, options={"state": [0.9, 2.0]})
    _, reward, _, _, info = wrapped.step(np.array([15.0]))
    assert info["rta"]["intervened"]
    assert info["reward_components"]["rta_intervening"] == -1.0
    assert reward == pytest.approx(info["reward_components"]["task"])


def test_non_finite_action_runs_the_backup_and_is_counted() -> None:
    env = braking_docking_env()
    state = env.unwrapped.state
    _, _, _, _, info = env.step(np.array([np.nan, 0.0]))
    assert info["rta"]["invalid_action"] and info["rta"]["intervened"]
    np.testing.assert_allclose(info["rta"]["u_actual"], env.rta.backup(state))


def test_wrong_shaped_action_raises() -> None:
    env = braking_docking_env()
    with pytest.raises(InvalidActionError, match=r"shape \(2,\)"):
        env.step(np.zeros(3))


def test_disabled_wrapper_passes_actions_through() -> None:
    env = braking_docking_env()
    env.enabled = False
    _, _, _, _, info = env.step(np.array([-1.0, 0.0]))
    assert "rta" not in info
    assert info["reward_components"]["rta_intervening"] == 0.0


def test_reset_resets_the_filter() -> None:
    class Counting:
        name = "counting"

        def __init__(self) -> None:
            self.resets = 0

        def filter(self, state, u_desired):
            return rta.RTAResult(np.asarray(u_desired, dtype=float), False)

        def reset(self) -> None:
            self.resets += 1

        def backup(self, state):
            return np.zeros(2)

    counting = Counting()
    env = RTAWrapper(make_env("docking2d"), counting)
    env.reset(seed=1)
    env.reset(seed=2)
    assert counting.resets == 2


def test_an_env_without_the_interface_is_refused() -> None:
    import gymnasium as gym

    with pytest.raises(TypeError, match="RTA interface"):
        RTAWrapper(gym.make("CartPole-v1"), rta.make("explicit_simplex", "docking2d"))
