"""Explicit and implicit simplex filters on hand-built states."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rta_ablation import rta
from rta_ablation.envs import AbsLimit, make_env
from rta_ablation.rta import Barrier, BarrierSet, ExplicitSimplex, ImplicitSimplex, Polynomial

from .conftest import MASS, N, docking_state, state_at_speed


@pytest.mark.parametrize("name", ["explicit_simplex", "implicit_simplex"])
def test_deputy_closing_at_the_limit_with_full_inward_thrust_is_braked(
    docking_env, name: str
) -> None:
    dim = docking_env.unwrapped.params.dim
    f = rta.make(name, docking_env)
    s = docking_state(dim, [100.0], [-0.4])
    # Hand computation of the Euler step: the speed after full inward thrust is
    # 0.4 − 3n²·100 + 1/12 ≈ 0.4830 m/s at 99.6 m, where the limit is 0.2 + 2n·99.6 ≈ 0.4046.
    speed_next = 0.4 - 3 * N**2 * 100.0 + 1.0 / MASS
    assert speed_next > 0.2 + 2 * N * 99.6
    result = f.filter(s, docking_state(dim, [], [])[:dim] - np.eye(dim)[0])
    assert result.intervened and result.backup_used
    assert result.active_constraints == ("speed_limit",)
    np.testing.assert_allclose(result.u_actual, -f._backup.k_v @ s[dim:])
    assert result.u_actual[0] == pytest.approx(0.412751 * 0.4, abs=1e-6)


@pytest.mark.parametrize("name", rta.FILTER_NAMES)
def test_a_stationary_deputy_passes_untouched(docking_env, name: str) -> None:
    dim = docking_env.unwrapped.params.dim
    f = rta.make(name, docking_env)
    s = docking_state(dim, [100.0, 30.0], [])
    for u in (np.zeros(dim), 0.3 * np.ones(dim)):
        result = f.filter(s, u)
        assert not result.intervened
        np.testing.assert_array_equal(result.u_actual, u)


def test_explicit_simplex_passes_an_action_that_stays_below_the_limit(docking_env) -> None:
    dim = docking_env.unwrapped.params.dim
    f = rta.make("explicit_simplex", docking_env)
    # 0.3 m/s inward at 100 m: one more full inward thrust step reaches ≈ 0.3833 < 0.4046.
    result = f.filter(docking_state(dim, [100.0], [-0.3]), -np.eye(dim)[0])
    assert not result.intervened
    np.testing.assert_array_equal(result.u_actual, -np.eye(dim)[0])


def test_implicit_simplex_looks_along_the_backup_window() -> None:
    # A user barrier x ≤ 150 m. At x = 147.5 m moving out at 1 m/s the next state (148.5 m)
    # is fine, but the backup brakes by at most 0.41/12 m/s per step, so the predicted
    # positions are 149.5 m, then ≈ 150.47 m: unsafe at the 2nd backup step.
    env = make_env("docking2d")
    base = rta.make("implicit_simplex", env)
    barriers = BarrierSet([Barrier(AbsLimit(0, 150.0, "x_limit"), Polynomial(0.0, 0.0))])
    s = np.array([147.5, 0.0, 1.0, 0.0])
    u = np.zeros(2)
    explicit = ExplicitSimplex(base.model, base._backup, barriers)
    assert not explicit.filter(s, u).intervened
    for horizon, expected in ((1, False), (2, True), (5, True)):
        implicit = ImplicitSimplex(base.model, base._backup, barriers, horizon)
        result = implicit.filter(s, u)
        assert result.intervened is expected, horizon
        if expected:
            assert result.active_constraints == ("x_limit",)


def test_desired_actions_outside_the_bounds_are_clipped() -> None:
    f = rta.make("explicit_simplex", "docking2d")
    result = f.filter(np.array([100.0, 0.0, 0.0, 0.0]), np.array([0.0, 3.0]))
    np.testing.assert_array_equal(result.u_actual, [0.0, 1.0])
    assert not result.intervened


class TestPendulumImplicitSimplex:
    def setup_method(self) -> None:
        self.f = rta.make("implicit_simplex", "pendulum")

    def test_an_unrecoverable_push_is_replaced_by_the_backup(self) -> None:
        result = self.f.filter(np.array([0.9, 2.0]), np.array([15.0]))
        assert result.intervened and result.backup_used
        np.testing.assert_allclose(result.u_actual, [-(32.0 / math.pi) * 0.9])

    def test_a_gentle_action_near_upright_passes(self) -> None:
        result = self.f.filter(np.array([0.0, 0.0]), np.array([1.0]))
        assert not result.intervened
        np.testing.assert_array_equal(result.u_actual, [1.0])

    def test_one_step_violation_is_caught_before_the_backup_window(self) -> None:
        # θ = 0.99 rad moving at 3 rad/s: the next angle ≈ 0.99 + 0.05·(3 + …) > 1.
        result = self.f.filter(np.array([0.99, 3.0]), np.array([0.0]))
        assert result.intervened and result.active_constraints == ("angle_limit",)

    def test_fast_check_agrees_with_the_reference_loop(self) -> None:
        rng = np.random.default_rng(3)
        for _ in range(2000):
            s = np.array([rng.uniform(-1.0, 1.0), rng.uniform(-8.0, 8.0)])
            assert self.f.fast_check(s) == self.f.reference_check(s)


@pytest.mark.parametrize("profile", rta.PROFILES)
@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_braking_certificate_is_sound_and_usually_decides(env_name: str, profile: str) -> None:
    f = rta.make("implicit_simplex", env_name, profile=profile)
    assert f.certificate is not None
    rng = np.random.default_rng(8)
    dim = 2 if env_name == "docking2d" else 3
    certified = 0
    for _ in range(3000):
        d = rng.uniform(1.0, 199.0)
        speed = (0.2 + 2 * N * d) * rng.choice([rng.uniform(0.0, 1.1), rng.uniform(1.0, 40.0)])
        s = state_at_speed(dim, rng, d, speed)
        if f.certificate.safe(s):
            certified += 1
            assert f.reference_check(s) == (), s
    assert certified > 1000  # it skips most of the work on ordinary states


@pytest.mark.parametrize("profile", rta.PROFILES)
@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_docking_float_check_agrees_with_the_reference_trajectory(
    env_name: str, profile: str
) -> None:
    f = rta.make("implicit_simplex", env_name, profile=profile)
    assert f.fast_check is not None
    dim = 2 if env_name == "docking2d" else 3
    rng = np.random.default_rng(6)
    outcomes = {"unsaturated safe": 0, "unsaturated unsafe": 0, "saturated": 0}
    for _ in range(400):
        d = rng.uniform(5.0, 190.0)
        # Speeds around the limit, and beyond the caps (10 m/s) now and then.
        speed = (0.2 + 2 * N * d) * rng.uniform(0.5, 1.5) * rng.choice([1.0, 1.0, 40.0])
        s = state_at_speed(dim, rng, d, speed)
        fast = f.fast_check(s)
        if fast is None:
            assert not f.closed_loop.unsaturated(s)
            outcomes["saturated"] += 1
            continue
        assert fast == f.reference_check(s)
        outcomes["unsaturated unsafe" if fast else "unsaturated safe"] += 1
    assert min(outcomes.values()) >= 20, outcomes


@pytest.mark.parametrize("profile", rta.PROFILES)
@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_explicit_simplex_decides_as_its_definition(env_name: str, profile: str) -> None:
    # Definition: s1 = model.step(s, u_d) (act3: A s + B u_d with the raw u_d); intervene
    # iff a barrier is negative at s1.
    f = rta.make("explicit_simplex", env_name, profile=profile)
    assert f.predict_raw == (profile == "act3")
    dim = 2 if env_name == "docking2d" else 3
    rng = np.random.default_rng(16)
    decisions = set()
    for _ in range(300):
        d = rng.uniform(5.0, 190.0)
        speed = (0.2 + 2 * N * d) * rng.uniform(0.5, 1.2) * rng.choice([1.0, 1.0, 40.0])
        s = state_at_speed(dim, rng, d, speed)
        u = rng.uniform(-1.5, 1.5, dim)
        s1 = f.model.a @ s + f.model.b @ u if f.predict_raw else f.model.step(s, u)
        expected = f.barriers.violated_at(s1)
        result = f.filter(s, u)
        assert result.active_constraints == expected
        assert result.intervened == bool(expected)
        decisions.add(expected)
    assert () in decisions and len(decisions) >= 3
