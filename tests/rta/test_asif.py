"""ASIF filters: hand-computed minimal changes, agreement with a dense QP solver, fallbacks."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import osqp
import pytest

from rta_ablation import rta
from rta_ablation.envs import make_env

from .conftest import MASS, N, docking_state

ASIFS = ("explicit_asif", "implicit_asif")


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


def dense_solution(u_d: np.ndarray, g: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    u = cp.Variable(u_d.shape[0])
    problem = cp.Problem(cp.Minimize(0.5 * cp.sum_squares(u - u_d)), [u >= -1, u <= 1, g @ u >= b])
    problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    return None if problem.status != "optimal" else np.asarray(u.value)


def near_boundary_states(dim: int, rng: np.random.Generator, count: int):
    for _ in range(count):
        d = rng.uniform(25.0, 190.0)
        direction = rng.normal(size=dim)
        r = d * direction / np.linalg.norm(direction)
        heading = rng.normal(size=dim)
        speed = (0.2 + 2 * N * d) * rng.uniform(0.85, 1.02)
        yield np.concatenate([r, speed * heading / np.linalg.norm(heading)])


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


def test_qp_is_set_up_once_and_then_only_updated(monkeypatch: pytest.MonkeyPatch) -> None:
    setups = []
    original = osqp.OSQP.setup

    def counting_setup(self, *args, **kwargs):
        setups.append(1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(osqp.OSQP, "setup", counting_setup)
    f = rta.make("implicit_asif", "docking2d")
    rng = np.random.default_rng(0)
    for s in near_boundary_states(2, rng, 50):
        f.filter(s, rng.uniform(-1, 1, 2))
    assert len(setups) == 1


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


@pytest.mark.parametrize("name", ASIFS)
def test_direct_solver_calls_equal_the_wrapper_api(name: str) -> None:
    fast, slow = rta.make(name, "docking3d"), rta.make(name, "docking3d")
    assert fast.qp.direct  # the installed osqp offers the compiled solver's calls
    slow.qp.direct = False
    fast.projection_shortcut = slow.projection_shortcut = False
    rng = np.random.default_rng(11)
    for s in near_boundary_states(3, rng, 40):
        u_d = rng.uniform(-1.5, 1.5, 3)
        a, b = fast.filter(s, u_d), slow.filter(s, u_d)
        np.testing.assert_array_equal(a.u_actual, b.u_actual)
        assert a.solver_status == b.solver_status


@pytest.mark.parametrize("profile", rta.PROFILES)
@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_trajectory_row_kernel_equals_the_general_rows(env_name: str, profile: str) -> None:
    fast = rta.make("implicit_asif", env_name, profile=profile)
    plain = rta.make("implicit_asif", env_name, profile=profile)
    assert fast.kernel is not None
    plain.kernel = None
    rng = np.random.default_rng(12)
    dim = 2 if env_name == "docking2d" else 3
    saturated = 0
    for _ in range(200):
        s = np.concatenate(
            [rng.uniform(-190, 190, dim), rng.uniform(-1, 1, dim) * rng.choice([0.0, 0.5, 5.0])]
        )
        u = rng.uniform(-1, 1, dim)
        saturated += fast.kernel.rows(s) is None
        g1, b1, n1 = fast.rows(s, u)
        g2, b2, n2 = plain.rows(s, u)
        assert n1 == n2
        np.testing.assert_allclose(g1, g2, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(b1, b2, rtol=1e-9, atol=1e-9)
    assert 0 < saturated < 200  # both paths are exercised


def test_box_halfspace_projection_is_the_qp_solution() -> None:
    rng = np.random.default_rng(21)
    kinds = {"interior": 0, "box active": 0, "infeasible": 0}
    for _ in range(300):
        m = int(rng.integers(1, 4))
        u_d = rng.uniform(-2.0, 2.0, m)
        g = rng.normal(size=m) * rng.choice([0.0, 1.0], size=m, p=[0.2, 0.8])
        b = float(rng.uniform(-1.5, 1.5) * max(np.abs(g).sum(), 1e-3))
        low, high = -np.ones(m), np.ones(m)
        got = rta.box_halfspace_projection(u_d.tolist(), g.tolist(), b, low.tolist(), high.tolist())
        reference = dense_solution(u_d, g[None, :], np.array([b]))
        if reference is None:
            assert got is None
            kinds["infeasible"] += 1
            continue
        assert got is not None
        np.testing.assert_allclose(got, reference, atol=1e-7)
        assert float(g @ np.array(got)) >= b - 1e-9
        lifted = np.abs(np.array(got)) >= 1.0 - 1e-12
        kinds[
            "box active" if lifted.any() and float(g @ np.clip(u_d, -1, 1)) < b else "interior"
        ] += 1
    assert min(kinds.values()) >= 10, kinds  # every case is exercised


@pytest.mark.parametrize("name", ASIFS)
@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_cap_screen_only_drops_rows_no_action_in_the_box_can_violate(
    env_name: str, name: str
) -> None:
    f = rta.make(name, env_name)
    screen = f.cap_screen
    assert screen is not None and 5.0 < screen.velocity_bound < 10.0
    dim = 2 if env_name == "docking2d" else 3
    rng = np.random.default_rng(3)
    n_caps = dim
    cleared = refused = 0
    for _ in range(400):
        # Near the certified corner (largest velocities, positions up to 10 km) and, for
        # the implicit design whose backup saturates above ~2.4 m/s, slower states.
        nu = screen.velocity_bound * rng.choice([rng.uniform(0.8, 1.05), rng.uniform(0.0, 0.25)])
        v = nu * rng.choice([-1.0, 1.0], dim) * rng.uniform(0.9, 1.0, dim)
        s = np.concatenate([rng.uniform(-1, 1, dim) * rng.choice([200.0, 1e4]), v])
        if not screen.clear(s.tolist()):
            refused += 1
            continue
        if name == "implicit_asif" and not f.closed_loop.unsaturated(s):
            continue
        cleared += 1
        g, b, names = f.rows(s, np.zeros(dim))
        caps = [i for i, n in enumerate(names) if n.startswith("velocity_cap")]
        assert len(caps) == n_caps * (1 if name == "explicit_asif" else f.closed_loop.steps + 1)
        # The worst action of the box for a row g·u ≥ b is −sign(g): even it satisfies it.
        worst = -np.abs(g[caps]).sum(axis=1) - b[caps]
        assert worst.min() >= 0.0
    assert cleared >= 50 and refused >= 10


@pytest.mark.parametrize("name", ASIFS)
@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_screened_filter_equals_the_unscreened_one(env_name: str, name: str) -> None:
    fast, plain = rta.make(name, env_name), rta.make(name, env_name)
    plain.cap_screen = None
    dim = 2 if env_name == "docking2d" else 3
    rng = np.random.default_rng(8)
    for s in near_boundary_states(dim, rng, 150):
        u_d = rng.uniform(-1.5, 1.5, dim)
        a, b = fast.filter(s, u_d), plain.filter(s, u_d)
        np.testing.assert_allclose(a.u_actual, b.u_actual, atol=1e-7)
        assert (a.intervened, a.active_constraints, a.infeasible) == (
            b.intervened,
            b.active_constraints,
            b.infeasible,
        )


@pytest.mark.parametrize("profile", rta.PROFILES)
@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_kernel_speed_slacks_equal_the_rows_they_skip(env_name: str, profile: str) -> None:
    f = rta.make("implicit_asif", env_name, profile=profile)
    kernel = f.kernel
    assert kernel is not None
    dim = 2 if env_name == "docking2d" else 3
    rng = np.random.default_rng(14)
    checked = 0
    for _ in range(100):
        s = np.concatenate([rng.uniform(-190, 190, dim), rng.uniform(-1, 1, dim)])
        if not f.closed_loop.unsaturated(s):
            continue
        u = rng.uniform(-1, 1, dim)
        g, b = kernel.rows(s)
        speed = slice(0, f.closed_loop.steps + 1)
        slacks, parts = kernel.speed_slacks(s, u)
        np.testing.assert_allclose(slacks, g[speed] @ u - b[speed], rtol=1e-10, atol=1e-12)
        g_speed, b_speed = kernel.speed_rows(parts)
        np.testing.assert_allclose(g_speed, g[speed], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(b_speed, b[speed], rtol=1e-12, atol=1e-15)
        checked += 1
    assert checked >= 50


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
