"""The four pendulum filters: the angle barrier's invariant set, safety, decisions, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rta_ablation import rta
from rta_ablation.envs import make_env
from rta_ablation.rta.designs import angle_barrier
from rta_ablation.rta.stress import PENDULUM_POLICIES, stress_episode

NEW = ("explicit_simplex", "explicit_asif", "implicit_asif")
ROUNDING = 1e-12  # the ASIFs meet their rows to this; their barriers sit 1e-6 inside the env's


@pytest.fixture(scope="module")
def env():
    e = make_env("pendulum")
    yield e
    e.close()


def _cbf(env, eta: float = 0.21):
    base = env.unwrapped
    return angle_barrier(base.dynamics, base.constraints[0], eta, 1e-6)


def _in_set(cbf, x: np.ndarray) -> float:
    return min(h(x) for h in cbf.invariant_set())


def test_the_design_is_certified_and_the_papers_undamped_backup_is_not(env) -> None:
    cbf = _cbf(env)
    good = cbf.certify(32.0 / math.pi, 2.2, 0.8, 1.0)
    assert good.failures() == []
    assert good.backup > 0.02 and good.feasibility > 0.03 and good.initial_set > 0.003
    # Without damping the backup cannot keep C_eta (nor any quadratic level set: its
    # linearised closed loop has determinant 1, an undamped oscillator).
    assert cbf.certify(32.0 / math.pi, 0.0, 0.8, 1.0).failures() == ["backup"]
    dt, k = 0.05, 15.0 - 3.0 * 32.0 / math.pi
    m = np.array([[1.0 + dt * dt * k, dt], [dt * k, 1.0]])
    assert np.linalg.det(m) == pytest.approx(1.0, abs=1e-12)
    # A too large eta breaks the rows' feasibility, too small one leaves the initial set out.
    assert "feasibility" in _cbf(env, 0.26).certify(32.0 / math.pi, 2.2, 0.8, 1.0).failures()
    assert "initial_set" in _cbf(env, 0.19).certify(32.0 / math.pi, 2.2, 0.8, 1.0).failures()


def test_certified_margins_hold_on_a_dense_sample_of_the_set(env) -> None:
    # Independent of the certificate's 1-D argument: sample C_eta in 2-D and step it.
    cbf = _cbf(env)
    dyn = env.unwrapped.dynamics
    simplex = rta.make("explicit_simplex", env)
    asif = rta.make("explicit_asif", env)
    rng = np.random.default_rng(0)
    lim, k, dt = cbf.limit, cbf.kappa, cbf.dt
    checked = 0
    for theta in np.linspace(-lim, lim, 41):
        lo, hi = -k * (lim + theta) / dt, k * (lim - theta) / dt
        for omega in np.linspace(lo, hi, 21):
            x = np.array([theta, omega])
            assert _in_set(cbf, dyn.step(x, simplex.backup(x))) >= 0.0
            u = asif.filter(x, rng.uniform(-15.0, 15.0, 1))
            assert not u.infeasible
            assert _in_set(cbf, dyn.step(x, u.u_actual)) >= -ROUNDING
            checked += 1
    assert checked == 41 * 21


@pytest.mark.parametrize("name", NEW)
@pytest.mark.parametrize("policy", sorted(PENDULUM_POLICIES))
def test_new_filters_keep_the_pendulum_safe_under_adversaries(env, name, policy) -> None:
    f = rta.make(name, env)
    cbf = _cbf(env)
    for seed in (0, 1):
        result = stress_episode(env, f, PENDULUM_POLICIES[policy], seed)
        assert result.steps == 200 and result.violations == 0, result
        assert result.infeasible == 0 and result.barrier_worst >= -ROUNDING, result
        assert result.interventions > 0, result
    if name != "implicit_asif":
        # The explicit filters also keep C_eta along the episode.
        wrapped = rta.RTAWrapper(env, f)
        wrapped.reset(seed=3)
        rng = np.random.default_rng(3)
        for _ in range(200):
            wrapped.step(PENDULUM_POLICIES[policy](env.unwrapped.state, rng))
            assert _in_set(cbf, env.unwrapped.state) >= -ROUNDING


@pytest.mark.parametrize("name", (*NEW, "implicit_simplex"))
def test_safe_actions_pass_unchanged(env, name) -> None:
    f = rta.make(name, env)
    for s, u in [([0.0, 0.0], 1.0), ([0.3, -0.5], -2.0), ([-0.2, 0.4], 0.5)]:
        r = f.filter(np.array(s), np.array([u]))
        assert not r.intervened and not r.backup_used
        np.testing.assert_array_equal(r.u_actual, [u])


# Hand-built states near the boundary (θ rad, ω rad/s, desired torque N·m):
# A: resting at −0.95 with no torque: it falls toward −1 faster than C_eta allows (its
#    speed bound shrinks near the limit), but either backup still catches it.
# B: at −0.95 swinging up at 0.5 rad/s with full torque toward upright: inside C_eta next,
#    and the damped backup settles it; the paper's undamped backup swings it out past +1.
# C: at −0.85 falling at 1.5 rad/s with no torque: outside C_eta next and the undamped
#    backup's swing leaves the limit within 100 steps, but the damped one recovers.
STATES = [([-0.95, 0.0], 0.0), ([-0.95, 0.5], 15.0), ([-0.85, -1.5], 0.0)]


def _pattern(f) -> tuple[tuple[bool, bool], ...]:
    out = []
    for s, u in STATES:
        r = f.filter(np.array(s), np.array([u]))
        out.append((r.intervened, r.backup_used))
    return tuple(out)


def test_the_four_filters_make_four_different_decision_patterns(env) -> None:
    patterns = {name: _pattern(rta.make(name, env)) for name in rta.FILTER_NAMES}
    yes, no = True, False
    assert patterns == {
        "explicit_simplex": ((yes, yes), (no, no), (yes, yes)),
        "implicit_simplex": ((no, no), (yes, yes), (yes, yes)),
        "explicit_asif": ((yes, no), (no, no), (yes, no)),
        "implicit_asif": ((no, no), (no, no), (no, no)),
    }
    assert len(set(patterns.values())) == 4


def test_explicit_asif_gives_the_least_change_that_meets_chengs_rows(env) -> None:
    # At A the row h₋(x') ≥ (1 − η)h₋(x) is active: the torque is the smallest that meets it.
    f = rta.make("explicit_asif", env)
    dyn = env.unwrapped.dynamics
    s = np.array(STATES[0][0])
    r = f.filter(s, np.array([0.0]))
    assert r.active_constraints == ("angle_lower",) and r.solver_status == "projected"
    lim = 1.0 - 1e-6
    h_now, h_next = lim + s[0], lim + dyn.step(s, r.u_actual)[0]
    assert h_next == pytest.approx((1.0 - 0.21) * h_now, abs=1e-12)
    for smaller in (r.u_actual - 1e-3, r.u_actual * 0.99):
        assert lim + dyn.step(s, smaller)[0] < (1.0 - 0.21) * h_now


def test_implicit_asif_corrects_where_the_backup_trajectory_would_leave(env) -> None:
    f = rta.make("implicit_asif", env)
    s = np.array([0.6, 3.0])
    r = f.filter(s, np.array([15.0]))
    assert r.intervened and not r.infeasible and r.u_actual[0] < 15.0
    values, _ = f.discrete_condition(s, r.u_actual)
    assert values.min() >= -ROUNDING
    assert f.discrete_condition(s, np.array([15.0]))[0].min() < 0.0


def test_float_rollout_agrees_with_the_generic_sensitivities(env) -> None:
    f = rta.make("implicit_asif", env)
    loop = f.closed_loop
    rng = np.random.default_rng(4)
    for _ in range(50):
        s = np.array([rng.uniform(-1.5, 1.5), rng.uniform(-10.0, 10.0)])
        fast, ref = loop.rollout(s), loop.reference_sensitivities(s)
        np.testing.assert_allclose(fast[0], ref[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(fast[1], ref[1], rtol=1e-12, atol=1e-12)
        # The sensitivities are the derivatives of the trajectory (central differences).
        eps = 1e-6
        for j in range(2):
            d = np.zeros(2)
            d[j] = eps
            numeric = (loop.trajectory(s + d) - loop.trajectory(s - d)) / (2 * eps)
            np.testing.assert_allclose(ref[1][:, :, j], numeric, atol=1e-5)


@pytest.mark.parametrize(
    ("name", "params", "match"),
    [
        ("explicit_asif", {"barrier": "continuous"}, "barrier must be 'discrete' for the pendulum"),
        ("explicit_simplex", {"horizon": 5}, r"unknown parameter\(s\) \['horizon'\]"),
        ("implicit_simplex", {"eta": 0.2}, r"unknown parameter\(s\) \['eta'\]"),
        ("implicit_asif", {"damping": 0.0}, r"not certified invariant \(backup < 0\)"),
        ("explicit_asif", {"eta": 0.3}, r"not certified invariant \(feasibility"),
        ("explicit_simplex", {"eta": 1.5}, r"eta must be a number in \[1e-09, 1.0\)"),
        ("implicit_asif", {"on_infeasible": "ignore"}, "on_infeasible must be one of"),
    ],
)
def test_unsupported_settings_are_named(env, name, params, match) -> None:
    with pytest.raises(rta.RTAConfigError, match=match):
        rta.make(name, env, **params)
