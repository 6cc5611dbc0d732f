"""Docking: the paper's CW matrices, exact discretisation, rewards, episode ends and starts."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp

from rta_ablation.envs import Docking2DEnv, Docking3DEnv, DockingEnv, DockingParams

N = 0.001027  # mean motion (rad/s)
M = 12.0  # deputy mass (kg)

# The paper's Euler matrices, Δt = 1 s, written out.
PAPER_A = np.array(
    [
        [1, 0, 0, 1, 0, 0],
        [0, 1, 0, 0, 1, 0],
        [0, 0, 1, 0, 0, 1],
        [3 * N**2, 0, 0, 1, 2 * N, 0],
        [0, 0, 0, -2 * N, 1, 0],
        [0, 0, -(N**2), 0, 0, 1],
    ]
)
PAPER_B = np.array(
    [
        [0, 0, 0],
        [0, 0, 0],
        [0, 0, 0],
        [1 / M, 0, 0],
        [0, 1 / M, 0],
        [0, 0, 1 / M],
    ]
)
# In the plane, state [x, y, ẋ, ẏ] and thrust [Fx, Fy].
PAPER_A_2D = np.array(
    [
        [1, 0, 1, 0],
        [0, 1, 0, 1],
        [3 * N**2, 0, 1, 2 * N],
        [0, 0, -2 * N, 1],
    ]
)
PAPER_B_2D = np.array([[0, 0], [0, 0], [1 / M, 0], [0, 1 / M]])


def cw_state_transition(t: float) -> np.ndarray:
    """Closed-form Clohessy–Wiltshire state transition matrix for [x, y, z, ẋ, ẏ, ż]."""
    c, s = math.cos(N * t), math.sin(N * t)
    return np.array(
        [
            [4 - 3 * c, 0, 0, s / N, 2 * (1 - c) / N, 0],
            [6 * (s - N * t), 1, 0, 2 * (c - 1) / N, (4 * s - 3 * N * t) / N, 0],
            [0, 0, c, 0, 0, s / N],
            [3 * N * s, 0, 0, c, 2 * s, 0],
            [6 * N * (c - 1), 0, 0, -2 * s, 4 * c - 3, 0],
            [0, 0, -N * s, 0, 0, c],
        ]
    )


def step_from(env: DockingEnv, state: list[float], thrust: list[float] | None = None) -> Any:
    """Reset `env` to `state` and take one step with `thrust` (zero by default)."""
    env.reset(options={"state": state})
    action = np.zeros(env.params.dim) if thrust is None else np.array(thrust)
    return env.step(action.astype(np.float32))


# --- dynamics -------------------------------------------------------------------------------


def test_euler_matrices_are_the_papers_3d() -> None:
    dyn = Docking3DEnv().dynamics
    np.testing.assert_array_equal(dyn.a, PAPER_A)
    np.testing.assert_array_equal(dyn.b, PAPER_B)
    assert dyn.discretization == "euler"


def test_euler_matrices_are_the_papers_2d_restriction() -> None:
    dyn = Docking2DEnv().dynamics
    np.testing.assert_array_equal(dyn.a, PAPER_A_2D)
    np.testing.assert_array_equal(dyn.b, PAPER_B_2D)


def test_step_is_a_s_plus_b_u_with_saturated_thrust() -> None:
    env = Docking3DEnv()
    s = np.array([110.0, -30.0, 12.0, 0.3, -0.2, 0.1])
    env.reset(options={"state": s})
    env.step(np.array([2.0, -0.5, -3.0], dtype=np.float32))
    np.testing.assert_allclose(env.state, PAPER_A @ s + PAPER_B @ [1.0, -0.5, -1.0], atol=1e-12)


@pytest.mark.parametrize("env_cls", [Docking2DEnv, Docking3DEnv])
def test_zoh_is_the_exponential_of_the_augmented_matrix(env_cls: type[DockingEnv]) -> None:
    dyn = env_cls(discretization="zoh").dynamics
    ns, nu = dyn.b_c.shape
    block = np.zeros((ns + nu, ns + nu))
    block[:ns, :ns], block[:ns, ns:] = dyn.a_c, dyn.b_c
    phi = scipy.linalg.expm(block * 1.0)
    np.testing.assert_allclose(dyn.a, phi[:ns, :ns], rtol=0, atol=1e-15)
    np.testing.assert_allclose(dyn.b, phi[:ns, ns:], rtol=0, atol=1e-15)


def test_zoh_matches_the_closed_form_cw_solution_and_integration() -> None:
    dyn = Docking3DEnv(discretization="zoh").dynamics
    np.testing.assert_allclose(dyn.a, cw_state_transition(1.0), rtol=0, atol=1e-9)

    def cw(_: float, s: np.ndarray, thrust: np.ndarray) -> np.ndarray:
        x, _y, z, vx, vy, vz = s
        return np.array(
            [
                vx,
                vy,
                vz,
                3 * N**2 * x + 2 * N * vy + thrust[0] / M,
                -2 * N * vx + thrust[1] / M,
                -(N**2) * z + thrust[2] / M,
            ]
        )

    s0 = np.array([120.0, -40.0, 25.0, 0.4, -0.3, 0.2])
    thrust = np.array([0.7, -1.0, 0.25])
    sol = solve_ivp(cw, (0.0, 1.0), s0, args=(thrust,), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(dyn.step(s0, thrust), sol.y[:, -1], rtol=0, atol=1e-9)
    # Over one period, Euler and ZOH differ by the Δt²/2 terms: visible, so they are distinct.
    euler = Docking3DEnv().dynamics
    assert np.max(np.abs(euler.step(s0, thrust) - dyn.step(s0, thrust))) > 1e-3


def test_2d_zoh_is_the_in_plane_part_of_3d_zoh() -> None:
    dyn3 = Docking3DEnv(discretization="zoh").dynamics
    dyn2 = Docking2DEnv(discretization="zoh").dynamics
    keep = [0, 1, 3, 4]
    np.testing.assert_allclose(dyn2.a, dyn3.a[np.ix_(keep, keep)], rtol=0, atol=1e-15)
    np.testing.assert_allclose(dyn2.b, dyn3.b[np.ix_(keep, [0, 1])], rtol=0, atol=1e-15)


# --- rewards and episode ends ---------------------------------------------------------------


def test_fast_arrival_in_the_docking_region_is_a_crash() -> None:
    # x' = 20.5 − 0.6 = 19.9 m; ẋ' = −0.6 + 3n²·20.5, ẏ' = 2n·0.6: ν_H ≈ 0.599936 > 0.2.
    env = Docking2DEnv()
    _, reward, terminated, truncated, info = step_from(env, [20.5, 0.0, -0.6, 0.0])
    assert info["termination_reason"] == "crash"
    assert (terminated, truncated, info["is_success"]) == (True, False, False)
    # proximity 0.0125·(20.5 − 19.9) = 0.0075; φ1 = 0.2 − 0.599936 + 2n·19.9 ≈ −0.359062 < 0,
    # so over_speed_limit = −0.1 − 0.1·(0.599936 − (0.2 + 2n·19.9)) ≈ −0.135906.
    c = info["reward_components"]
    assert c["proximity"] == pytest.approx(0.0075, abs=1e-12)
    assert c["terminal"] == -1.0
    assert c["over_speed_limit"] == pytest.approx(-0.135906180, abs=1e-9)
    assert c["rta_intervening"] == 0.0
    assert info["constraints"]["speed_limit"] == pytest.approx(-0.359061800, abs=1e-9)
    assert info["violation"] is True
    assert reward == pytest.approx(0.0075 - 1.0 - 0.135906180, abs=1e-9)


def test_slow_arrival_in_the_docking_region_is_docked() -> None:
    # x' = 20.1 − 0.15 = 19.95 m, ν_H ≈ 0.149937 ≤ 0.2; φ1 ≈ 0.0910 ≥ 0.
    env = Docking2DEnv()
    _, reward, terminated, truncated, info = step_from(env, [20.1, 0.0, -0.15, 0.0])
    assert info["termination_reason"] == "success"
    assert (terminated, truncated, info["is_success"]) == (True, False, True)
    c = info["reward_components"]
    assert c["terminal"] == 1.0
    assert c["proximity"] == pytest.approx(0.0125 * 0.15, abs=1e-12)
    assert c["over_speed_limit"] == 0.0
    assert reward == pytest.approx(1.001875, abs=1e-12)


def test_leaving_the_200_m_sphere_is_out_of_bounds() -> None:
    # x' = 199.7 + 0.5 = 200.2 m > 200; φ1 = 0.2 − 0.500633 + 2n·200.2 ≈ 0.1106 ≥ 0.
    env = Docking2DEnv()
    obs, reward, terminated, truncated, info = step_from(env, [199.7, 0.0, 0.5, 0.0])
    assert info["termination_reason"] == "out_of_bounds"
    assert (terminated, truncated, info["is_success"]) == (True, False, False)
    c = info["reward_components"]
    assert c["terminal"] == -1.0
    assert c["proximity"] == pytest.approx(-0.00625, abs=1e-12)
    assert c["over_speed_limit"] == 0.0
    assert reward == pytest.approx(-1.00625, abs=1e-12)
    assert env.observation_space.contains(obs)


def test_over_speed_limit_only_when_phi1_is_negative() -> None:
    env = Docking2DEnv()
    # x' = 99.5 m, ẋ' = −0.5 + 3n²·100, ẏ' = 2n·0.5: ν_H ≈ 0.499685 > 0.2 + 2n·99.5 ≈ 0.404373.
    _, reward, terminated, truncated, info = step_from(env, [100.0, 0.0, -0.5, 0.0])
    c = info["reward_components"]
    assert c["over_speed_limit"] == pytest.approx(-0.1 - 0.1 * 0.095311637, abs=1e-9)
    assert c["proximity"] == pytest.approx(0.00625, abs=1e-12)
    assert c["terminal"] == 0.0
    assert reward == pytest.approx(0.00625 - 0.109531164, abs=1e-9)
    assert (terminated, truncated, info["termination_reason"]) == (False, False, None)
    # At 0.3 m/s the limit (≈ 0.4044 m/s at 99.7 m) holds: no penalty.
    _, reward, _, _, info = step_from(env, [100.0, 0.0, -0.3, 0.0])
    assert info["constraints"]["speed_limit"] == pytest.approx(0.105099585, abs=1e-9)
    assert info["reward_components"]["over_speed_limit"] == 0.0
    assert reward == pytest.approx(0.00375, abs=1e-12)


def test_velocity_cap_violation_is_reported_but_does_not_end_the_episode() -> None:
    env = Docking2DEnv()
    # ẋ' = 10.5 + 3n²·150 ≈ 10.500475 > 10: φ2 = 100 − ẋ'² ≈ −10.26.
    _, _, terminated, truncated, info = step_from(env, [150.0, 0.0, 10.5, 0.0])
    assert info["constraints"]["velocity_cap_x"] == pytest.approx(-10.2599674, abs=1e-6)
    assert info["constraints"]["velocity_cap_y"] == pytest.approx(100.0 - 0.021567**2)
    assert info["violation"] is True
    assert (terminated, truncated) == (False, False)


def test_timeout_truncates_with_minus_one() -> None:
    # On the along-track (y) axis at rest the deputy is at a CW equilibrium: no motion.
    env = Docking2DEnv(max_steps=3)
    env.reset(options={"state": [0.0, 120.0, 0.0, 0.0]})
    for _ in range(2):
        _, reward, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        assert (reward, terminated, truncated, info["termination_reason"]) == (
            0.0,
            False,
            False,
            None,
        )
    _, reward, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
    assert reward == -1.0
    assert (terminated, truncated) == (False, True)
    assert info["termination_reason"] == "timeout"
    assert info["is_success"] is False
    np.testing.assert_array_equal(env.state, [0.0, 120.0, 0.0, 0.0])


def test_default_timeout_is_1000_steps() -> None:
    env = Docking2DEnv()
    env.reset(options={"state": [0.0, 120.0, 0.0, 0.0]})
    ends = [env.step(np.zeros(2, dtype=np.float32))[3] for _ in range(1000)]
    assert ends == [False] * 999 + [True]


def test_terminal_checks_take_precedence_over_timeout() -> None:
    # Docked on the last allowed step: a success (termination), not a timeout.
    env = Docking2DEnv(max_steps=1)
    _, _, terminated, truncated, info = step_from(env, [20.1, 0.0, -0.15, 0.0])
    assert (terminated, truncated, info["termination_reason"]) == (True, False, "success")
    _, _, terminated, truncated, info = step_from(env, [199.7, 0.0, 0.5, 0.0])
    assert (terminated, truncated, info["termination_reason"]) == (True, False, "out_of_bounds")


def test_delta_v_budget_ends_the_episode_as_fuel() -> None:
    # 1 N for 1 s on 12 kg is Δv = 1/12 m/s per step: 0.0833, 0.1667, then 0.25 ≥ 0.2.
    env = Docking2DEnv(max_delta_v=0.2)
    env.reset(options={"state": [0.0, 120.0, 0.0, 0.0]})
    thrust = np.array([1.0, 0.0], dtype=np.float32)
    for _ in range(2):
        _, _, terminated, truncated, info = env.step(thrust)
        assert not (terminated or truncated)
    _, reward, terminated, truncated, info = env.step(thrust)
    assert (terminated, truncated) == (True, False)
    assert info["termination_reason"] == "fuel"
    assert info["reward_components"]["terminal"] == -1.0
    assert info["delta_v"] == pytest.approx(0.25, abs=1e-12)
    assert reward == pytest.approx(-1.0 + info["reward_components"]["proximity"], abs=1e-15)


def test_delta_v_counts_the_norm_of_the_thrust_vector() -> None:
    # [1, 1] N is √2/12 ≈ 0.1179 m/s per step: 0.2357 < 0.25 after two steps, 0.3536 after three.
    env = Docking2DEnv(max_delta_v=0.25)
    env.reset(options={"state": [0.0, 120.0, 0.0, 0.0]})
    reasons = [env.step(np.ones(2, dtype=np.float32))[4]["termination_reason"] for _ in range(3)]
    assert reasons == [None, None, "fuel"]


def test_no_delta_v_budget_by_default() -> None:
    env = Docking2DEnv()
    env.reset(options={"state": [0.0, 120.0, 0.0, 0.0]})
    for _ in range(5):
        _, _, terminated, truncated, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        assert not (terminated or truncated)
    assert info["delta_v"] == pytest.approx(5.0 / 12.0, abs=1e-12)


# --- starts ---------------------------------------------------------------------------------


def start_states(env: DockingEnv, seeds: range) -> np.ndarray:
    states = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        np.testing.assert_allclose(obs, env.state, rtol=1e-6)
        states.append(env.state)
    return np.array(states)


def test_2d_starts_at_rest_in_the_annulus_without_z() -> None:
    env = Docking2DEnv()
    states = start_states(env, range(300))
    assert states.shape == (300, 4)
    assert env.observation_space.shape == (4,)
    np.testing.assert_array_equal(states[:, 2:], 0.0)
    radius = np.linalg.norm(states[:, :2], axis=1)
    assert np.all((radius >= 100.0) & (radius <= 150.0))
    assert radius.min() < 105.0 and radius.max() > 145.0
    # Uniform direction: all four quadrants.
    quadrants = {(bool(x > 0), bool(y > 0)) for x, y in states[:, :2]}
    assert len(quadrants) == 4


def test_3d_starts_at_rest_on_the_shell_in_every_octant() -> None:
    env = Docking3DEnv()
    states = start_states(env, range(300))
    assert states.shape == (300, 6)
    np.testing.assert_array_equal(states[:, 3:], 0.0)
    radius = np.linalg.norm(states[:, :3], axis=1)
    assert np.all((radius >= 100.0) & (radius <= 150.0))
    octants = {tuple(bool(v > 0) for v in row) for row in states[:, :3]}
    assert len(octants) == 8


def test_start_is_safe() -> None:
    env = Docking3DEnv()
    for seed in range(20):
        _, info = env.reset(seed=seed)
        assert info["violation"] is False


def test_params_defaults_are_the_papers() -> None:
    p = DockingParams()
    assert (p.dim, p.mean_motion, p.mass, p.dt, p.max_thrust) == (2, N, M, 1.0, 1.0)
    assert (p.docking_radius, p.docking_speed, p.max_distance, p.max_steps) == (
        20.0,
        0.2,
        200.0,
        1000,
    )
    assert (p.v_max, p.proximity_gain, p.intervention_penalty) == (10.0, 0.0125, 0.001)
    assert p.slope == 2 * N
    assert p.discretization == "euler"
    assert p.max_delta_v is None


def test_variant_parameters_reach_the_dynamics() -> None:
    env = DockingEnv(params=DockingParams(dim=3, mass=20.0))
    np.testing.assert_array_equal(env.dynamics.b[3:], np.eye(3) / 20.0)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("offset", [0.0, 20.0])
def test_step_reports_what_the_generic_constraint_and_distance_code_computes(
    dim: int, offset: float
) -> None:
    """`step` reuses the distance of the previous step and computes the constraints inline:
    its figures are bitwise those of `constraint_values` and of the norms of both states,
    also right after a reset to a given state."""
    from rta_ablation.envs.interface import constraint_values, is_violating

    env = DockingEnv(dim=dim, speed_limit_offset=offset, max_steps=150)
    rng = np.random.default_rng(dim)
    p = env.params

    def norm(x: np.ndarray) -> float:
        return math.sqrt(float(x @ x))

    steps = 0
    for episode in range(12):
        if episode % 3 == 2:  # a given start, fast and close: unsafe states are reached
            env.reset(options={"state": rng.normal(scale=[30.0] * dim + [2.0] * dim)})
        else:
            env.reset(seed=episode)
        for t in range(150):
            before = env.state
            action = rng.normal(scale=rng.choice([0.2, 1.0, 4.0]), size=dim)
            obs, reward, terminated, truncated, info = env.step(
                action.astype(np.float32) if t % 2 else action
            )
            after = env.state
            np.testing.assert_array_equal(obs, after.astype(np.float32))
            steps += 1
            values = constraint_values(env.constraints, after)
            assert list(info["constraints"].items()) == list(values.items())
            assert info["violation"] == is_violating(values)
            parts = info["reward_components"]
            assert parts["proximity"] == p.proximity_gain * (norm(before[:dim]) - norm(after[:dim]))
            limit = p.docking_speed + p.slope * max(norm(after[:dim]) - offset, 0.0)
            over = -0.1 - 0.1 * (norm(after[dim:]) - limit)
            assert parts["over_speed_limit"] == (over if values["speed_limit"] < 0.0 else 0.0)
            assert reward == float(sum(parts.values()))
            if terminated or truncated:
                break
    assert steps > 600
