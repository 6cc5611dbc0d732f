"""Closed-loop safety of every filter from the initial set, with random and adversarial actions.

Where a filter cannot guarantee the env's constraints, the test states exactly what does hold
(docs/rta.md, "Where safety is not guaranteed").
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rta_ablation import rta
from rta_ablation.envs import make_env
from rta_ablation.rta.stress import DOCKING_POLICIES, PENDULUM_POLICIES, stress_episode

SEEDS = st.integers(min_value=0, max_value=2**31 - 1)
EXAMPLES = settings(max_examples=4, deadline=None, derandomize=False)

SAFE_DOCKING = [
    ("explicit_simplex", "paper", {}),
    ("implicit_simplex", "paper", {}),
    ("explicit_asif", "paper", {"barrier": "discrete"}),
]


@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
@pytest.mark.parametrize(("name", "profile", "params"), SAFE_DOCKING)
@EXAMPLES
@given(seed=SEEDS, policy=st.sampled_from(sorted(DOCKING_POLICIES)))
def test_guaranteed_filters_never_violate(env_name, name, profile, params, seed, policy) -> None:
    env = make_env(env_name)
    result = stress_episode(
        env, rta.make(name, env, profile, **params), DOCKING_POLICIES[policy], seed
    )
    assert result.violations == 0, result
    assert result.infeasible == 0, result


@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
@pytest.mark.parametrize("name", ["explicit_simplex", "implicit_simplex"])
@EXAMPLES
@given(seed=SEEDS, policy=st.sampled_from(sorted(DOCKING_POLICIES)))
def test_act3_simplex_keeps_its_own_barriers_on_a_zoh_plant(env_name, name, seed, policy) -> None:
    # act3 predicts with the exact zero-order hold. On a plant stepped the same way it never
    # leaves its barrier set. (On the Euler plant the model mismatch can: docs/rta.md.) In
    # 3D its speed limit has slope 4n, looser than the env's 2n, so only in 2D does that
    # also mean no violation of the env's constraints.
    env = make_env(env_name, discretization="zoh")
    result = stress_episode(env, rta.make(name, env, "act3"), DOCKING_POLICIES[policy], seed)
    assert result.barrier_violations == 0, result
    if env_name == "docking2d":
        assert result.violations == 0, result


@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
@pytest.mark.parametrize("name", ["explicit_asif", "implicit_asif"])
@EXAMPLES
@given(seed=SEEDS, policy=st.sampled_from(sorted(DOCKING_POLICIES)))
def test_continuous_asif_leaves_the_safe_set_only_by_the_second_order_term(
    env_name, name, seed, policy
) -> None:
    # The continuous barrier row at s bounds the first-order change of h over a step; the
    # Euler step adds −(‖v + Δv‖ − ‖v‖ − v̂·Δv) ≥ −‖Δv‖²/(2‖v‖). So a step from inside the
    # speed barrier ends no further outside than that term.
    env = make_env(env_name)
    result = stress_episode(env, rta.make(name, env), DOCKING_POLICIES[policy], seed)
    if not math.isnan(result.second_order_excess):
        assert result.second_order_excess <= 1e-9, result


def test_continuous_asif_does_violate_under_tangential_thrust() -> None:
    # The documented failure mode is real (so the statement above is not vacuous).
    env = make_env("docking2d")
    result = stress_episode(
        env, rta.make("explicit_asif", env), DOCKING_POLICIES["tangential"], seed=2
    )
    assert result.violations > 0
    assert not math.isnan(result.second_order_excess)


@EXAMPLES
@given(seed=SEEDS, policy=st.sampled_from(sorted(PENDULUM_POLICIES)))
def test_pendulum_implicit_simplex_violates_only_after_its_verified_window(seed, policy) -> None:
    # An accepted action has a backup trajectory verified safe for `horizon` steps (or until
    # it enters the initial set, from which the backup is safe: next test). A violation
    # therefore needs more than `horizon` consecutive backup steps.
    env = make_env("pendulum")
    f = rta.make("implicit_simplex", env)
    result = stress_episode(env, f, PENDULUM_POLICIES[policy], seed)
    if result.violations:
        assert result.backup_run_at_violation > f.horizon, result


def test_pendulum_backup_beyond_its_window_can_leave_the_safe_set() -> None:
    # The paper's design accepts an action whose backup stays safe for 100 steps without
    # reaching the initial set: here torque along the rotation builds a swing of amplitude
    # just under 1 rad, the backup holds it for 176 steps, and it slips out (found by the
    # test above).
    env = make_env("pendulum")
    f = rta.make("implicit_simplex", env)
    result = stress_episode(env, f, PENDULUM_POLICIES["spin_up"], 2097153)
    assert result.violations >= 1 and result.worst > -1e-3
    assert result.backup_run_at_violation > f.horizon


def test_pendulum_backup_from_the_initial_set_stays_safe() -> None:
    # The early exit of the check assumes this: from every state of the initial set
    # (|θ| ≤ 0.8, |ω| ≤ 1) the backup keeps |θ| < 1 (here over 2000 steps, 100 s).
    env = make_env("pendulum")
    dyn = env.unwrapped.dynamics
    f = rta.make("implicit_simplex", env)
    worst = 0.0
    for theta in np.linspace(-0.8, 0.8, 17):
        for omega in np.linspace(-1.0, 1.0, 17):
            x = (float(theta), float(omega))
            for _ in range(2000):
                x = dyn.step_scalar(x[0], x[1], float(f.backup(np.array(x))[0]))
                worst = max(worst, abs(x[0]))
    assert worst < 0.9
