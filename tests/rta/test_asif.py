"""ASIF filters: hand-computed minimal changes, agreement with a dense QP solver, fallbacks."""

from __future__ import annotations

import numpy as np
import pytest

from rta_ablation import rta
from rta_ablation.envs import make_env

from .conftest import ASIFS, MASS, N, dense_solution, docking_state, near_boundary_states


def alpha_speed(h: float) -> float:
    return 0.05 * h + 0.1 * h**3


@pytest.mark.parametrize("name", ASIFS)
def test_minimal_change_at_100m_closing_at_0_4(docking_env, name: str) -> None:
    dim = docking_env.unwrapped.params.dim
    f = rta.make(name, docking_env)
    s = docking_state(dim, [100.0], [-0.4])
    # Continuous barrier row of the speed limit at s (hand derivation):
    # ∇h = [2n·r̂, −v̂] = [2n, 0, …, 1, 0, …]; A_c s gives ṙ = (−0.4, 0), v̇_x = 3n²·100,
    # v̇_y = −2n·(−0.4); so ∇h·(A_c s + B_c u) = −0.8n + 3n²·100 + u_x/m ≥ −α(h).
    h = 0.2 + 2 * N * 100.0 - 0.4
    u_x = MASS * (0.8 * N - 300.0 * N**2 - alpha_speed(h))
    result = f.filter(s, -np.eye(dim)[0])
    assert result.intervened and result.active_constraints == ("speed_limit",)
    assert result.solver_status in ("projected", "solved")
    # The implicit design has the same row at φ_0 = s; its later rows are looser here.
    expected = np.zeros(dim)
    expected[0] = u_x
    np.testing.assert_allclose(result.u_actual, expected, atol=1e-7)
    assert u_x == pytest.approx(0.002822, abs=1e-6)


@pytest.mark.parametrize("name", ASIFS)
def test_qp_is_skipped_when_the_desired_action_satisfies_every_row(name: str) -> None:
    f = rta.make(name, "docking2d")
    result = f.filter(np.array([100.0, 0.0, -0.1, 0.0]), np.array([0.2, 0.0]))
    assert result.solver_status == "skipped" and not result.intervened
    np.testing.assert_array_equal(result.u_actual, [0.2, 0.0])


@pytest.mark.parametrize("shortcut", [True, False])
@pytest.mark.parametrize("profile", rta.PROFILES)
@pytest.mark.parametrize("name", ASIFS)
def test_qp_solutions_agree_with_a_dense_solver(
    docking_env, name: str, profile: str, shortcut: bool
) -> None:
    # With the shortcut, single-active-row cases are solved in closed form and the rest by
    # OSQP; without it, OSQP solves them all. Both must match the dense solver. The rows
    # compared are all of them, caps included, so a wrongly screened cap would show.
    dim = docking_env.unwrapped.params.dim
    f = rta.make(name, docking_env, profile=profile)
    f.projection_shortcut = shortcut
    rng = np.random.default_rng(7)
    statuses: list[str] = []
    solved = 0
    for s in near_boundary_states(dim, rng, 60):
        u_d = rng.uniform(-1.5, 1.5, dim)
        result = f.filter(s, u_d)
        if result.solver_status == "skipped":
            continue
        g, b, _ = f.rows(s, np.clip(u_d, -1, 1))
        reference = dense_solution(u_d, g, b)
        if reference is None:
            assert result.infeasible
            continue
        solved += 1
        statuses.append(result.solver_status)
        np.testing.assert_allclose(result.u_actual, reference, atol=1e-6, rtol=0)
    assert solved >= 20  # the sample must exercise the QP, not only the skip path
    if shortcut:
        # One violated row with the box, solved in closed form, is a relaxation whose
        # solution is exact when it meets the other rows: on these states it always does
        # (the cases it leaves to OSQP are tested below).
        assert "projected" in statuses
    else:
        assert set(statuses) == {"solved"}  # OSQP itself is exercised
    assert ("projected" in statuses) is shortcut


def hopeless_state() -> np.ndarray:
    # 3 m/s at 30 m: h = 0.2 + 2n·30 − 3 ≈ −2.74 needs ḣ ≥ 2.2 m/s², thrust gives ≤ 0.12.
    return np.array([30.0, 0.0, -3.0, 0.0])


@pytest.mark.parametrize("name", ASIFS)
def test_infeasible_qp_falls_back_to_the_backup_and_is_counted(name: str) -> None:
    f = rta.make(name, "docking2d")
    result = f.filter(hopeless_state(), np.array([-1.0, 0.0]))
    assert result.infeasible and result.backup_used and result.intervened
    np.testing.assert_allclose(result.u_actual, f.backup(hopeless_state()))
    assert f.infeasible_count == 1
    assert "infeasible" in result.solver_status


@pytest.mark.parametrize("name", ASIFS)
def test_infeasible_qp_passthrough_reports_no_intervention(name: str) -> None:
    f = rta.make(name, "docking2d", on_infeasible="passthrough")
    result = f.filter(hopeless_state(), np.array([-1.0, 0.0]))
    assert result.infeasible and not result.intervened and not result.backup_used
    np.testing.assert_array_equal(result.u_actual, [-1.0, 0.0])
    assert f.infeasible_count == 1


def test_act3_defaults_to_passthrough_and_boosts_negative_barriers() -> None:
    f = rta.make("explicit_asif", "docking2d", profile="act3")
    assert f.on_infeasible == "passthrough"
    h = np.array([[-0.5]])
    alpha = np.array([[0.01 * -0.5 + 0.1 * (-0.5) ** 3]])
    np.testing.assert_allclose(f.negative_rule(h, alpha), 10 * alpha - 0.01)
    assert rta.make("explicit_asif", "docking2d").negative_rule is None


def test_intervention_means_a_change_above_the_tolerance() -> None:
    f = rta.make("explicit_asif", "docking2d")
    # Out-of-bounds desired action: clipping alone changes it by 0.5 > 0.01.
    result = f.filter(np.array([100.0, 0.0, 0.0, 0.0]), np.array([1.5, 0.0]))
    assert result.solver_status == "skipped" and result.intervened
    np.testing.assert_array_equal(result.u_actual, [1.0, 0.0])


def test_discrete_barrier_keeps_the_next_state_safe_where_continuous_does_not() -> None:
    # Thrust perpendicular to the velocity at the limit: first order ḣ = 0, but the Euler
    # step grows ‖v‖ by ≈ ‖Δv‖²/(2‖v‖) — the continuous row lets the state leave h ≥ 0.
    env = make_env("docking2d")
    d = 80.0
    limit = 0.2 + 2 * N * d
    s = np.array([0.0, -d, -limit / np.sqrt(2), limit / np.sqrt(2)])
    u = np.array([1.0, 1.0])  # ⟂ v
    continuous = rta.make("explicit_asif", env)
    discrete = rta.make("explicit_asif", env, barrier="discrete")
    speed = env.unwrapped.constraints[0]
    after_continuous = speed(continuous.model.step(s, continuous.filter(s, u).u_actual))
    after_discrete = speed(discrete.model.step(s, discrete.filter(s, u).u_actual))
    assert after_continuous < 0.0
    assert after_discrete >= 0.0


def test_unknown_barrier_mode_and_parameter_are_named() -> None:
    with pytest.raises(rta.RTAConfigError, match="barrier must be one of"):
        rta.make("explicit_asif", "docking2d", barrier="exact")
    with pytest.raises(rta.RTAConfigError, match=r"unknown parameter\(s\) \['horizn'\]"):
        rta.make("implicit_asif", "docking2d", horizn=3)


def test_rows_no_relaxation_solves_go_to_osqp() -> None:
    # u1 ≥ 0.5 and u2 ≥ 0.5 from u_d = 0: each single-row relaxation misses the other row,
    # so the float path must hand the two rows to OSQP, whose answer is (0.5, 0.5).
    f = rta.make("implicit_asif", "docking2d")
    s = np.array([100.0, 0.0, 0.0, 0.0])
    u_d = np.zeros(2)
    result = f._float_path(
        s, u_d, u_d, [[1.0, 0.0], [0.0, 1.0]], [0.5, 0.5], ("speed_limit", "velocity_cap_x")
    )
    assert result.solver_status == "solved" and result.intervened
    assert result.active_constraints == ("speed_limit", "velocity_cap_x")
    np.testing.assert_allclose(result.u_actual, [0.5, 0.5], atol=1e-7)
    # A relaxation with no feasible action proves the whole QP infeasible.
    result = f._float_path(s, u_d, u_d, [[1.0, 0.0], [0.0, 1.0]], [1.5, 0.0], ("a", "b"))
    assert result.infeasible and result.backup_used and f.infeasible_count == 1


@pytest.mark.parametrize("profile", rta.PROFILES)
@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_explicit_speed_row_equals_the_general_row(env_name: str, profile: str) -> None:
    f = rta.make("explicit_asif", env_name, profile=profile)
    dim = 2 if env_name == "docking2d" else 3
    rng = np.random.default_rng(15)
    for _ in range(50):
        s = np.concatenate([rng.uniform(-150, 150, dim), rng.uniform(-1, 1, dim)])
        s[dim:] *= rng.choice([0.0, 1.0, 3.0])  # at rest, moving, beyond the limit (act3 rule)
        g, b = f._speed_row(s.tolist(), (f.a_c @ s).tolist())
        g_all, b_all, names = f.rows(s, np.zeros(dim))
        assert names[0] == "speed_limit"
        np.testing.assert_allclose(g, g_all[0], rtol=1e-12, atol=1e-15)
        assert b == pytest.approx(b_all[0], rel=1e-12, abs=1e-12)
