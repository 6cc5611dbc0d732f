"""Barrier sets: batch, fused and single-state evaluation agree; gradients are right."""

from __future__ import annotations

import numpy as np
import pytest

from rta_ablation import rta


@pytest.mark.parametrize("profile", rta.PROFILES)
@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_every_evaluation_path_agrees(env_name: str, profile: str) -> None:
    barriers = rta.make("implicit_asif", env_name, profile=profile).barriers
    rng = np.random.default_rng(0)
    dim = 2 if env_name == "docking2d" else 3
    states = np.concatenate(
        [rng.uniform(-150, 150, (7, dim)), rng.uniform(-3, 3, (7, dim))], axis=1
    )
    values, grads = barriers.evaluate(states)
    np.testing.assert_allclose(values, barriers.values(states), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(grads, barriers.gradients(states), rtol=1e-12, atol=1e-12)
    for k, s in enumerate(states):
        np.testing.assert_allclose(barriers.values_at(s), values[:, k], rtol=1e-12)
        for c, b in enumerate(barriers.barriers):
            assert b.h(s) == pytest.approx(values[c, k], rel=1e-12)
            numeric = np.array([(b.h(s + e) - b.h(s - e)) / 2e-6 for e in np.eye(2 * dim) * 1e-6])
            np.testing.assert_allclose(grads[c, k], numeric, rtol=1e-5, atol=1e-6)
    h = rng.normal(size=values.shape)
    expected = np.vstack([b.alpha(h[i]) for i, b in enumerate(barriers.barriers)])
    np.testing.assert_allclose(barriers.alphas(h), expected, rtol=1e-12)


def test_speed_limit_gradient_at_rest_is_the_zero_subgradient() -> None:
    barriers = rta.make("explicit_asif", "docking2d").barriers
    _, grads = barriers.evaluate(np.array([[100.0, 0.0, 0.0, 0.0]]))
    np.testing.assert_array_equal(grads[0, 0, 2:], [0.0, 0.0])


@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_single_state_evaluation_equals_the_batch(env_name: str) -> None:
    barriers = rta.make("explicit_asif", env_name, profile="act3").barriers
    rng = np.random.default_rng(5)
    dim = 2 if env_name == "docking2d" else 3
    for _ in range(20):
        s = np.concatenate([rng.uniform(-150, 150, dim), rng.uniform(-3, 3, dim)])
        values, grads = barriers.evaluate_at(s)
        batch_values, batch_grads = barriers.evaluate(s[None, :])
        np.testing.assert_allclose(values, batch_values[:, 0], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(grads, batch_grads[:, 0, :], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("profile", rta.PROFILES)
@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_float_rows_equal_the_array_rows(env_name: str, profile: str) -> None:
    f = rta.make("explicit_asif", env_name, profile=profile)
    rng = np.random.default_rng(4)
    dim = 2 if env_name == "docking2d" else 3
    for _ in range(30):
        s = np.concatenate([rng.uniform(-150, 150, dim), rng.uniform(-1, 1, dim)])
        s[dim:] *= rng.choice([0.0, 1.0, 3.0])  # at rest, moving, beyond the limit (act3 rule)
        g, b, _ = f.rows(s, np.zeros(dim))
        caps = f._caps
        f._caps = None  # the array construction from the barriers' gradients
        try:
            g_ref, b_ref, _ = f.rows(s, np.zeros(dim))
        finally:
            f._caps = caps
        np.testing.assert_allclose(g, g_ref, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(b, b_ref, rtol=1e-12, atol=1e-12)


def test_min_rate_is_the_smallest_row_slack() -> None:
    f = rta.make("implicit_asif", "docking2d")
    rng = np.random.default_rng(9)
    for _ in range(10):
        s = np.concatenate([rng.uniform(-150, 150, 2), rng.uniform(-0.5, 0.5, 2)])
        u = rng.uniform(-1, 1, 2)
        g, b, _ = f.rows(s, u)
        traj = f.closed_loop.trajectory(s)
        directions = f.sk @ (f.a_c @ s + f.b_c @ u)
        assert f.barriers.min_rate(traj, directions) == pytest.approx(
            float((g @ u - b).min()), rel=1e-9, abs=1e-12
        )


@pytest.mark.parametrize("profile", rta.PROFILES)
@pytest.mark.parametrize("env_name", ["docking2d", "docking3d"])
def test_float_violation_check_equals_the_array_one(env_name: str, profile: str) -> None:
    barriers = rta.make("implicit_simplex", env_name, profile=profile).barriers
    assert barriers.violated_flat is not None
    dim = 2 if env_name == "docking2d" else 3
    rng = np.random.default_rng(10)
    seen = set()
    for _ in range(300):
        states = np.concatenate(
            [
                rng.uniform(-150, 150, (6, dim)),
                rng.uniform(-1, 1, (6, dim)) * rng.choice([0.3, 12.0]),
            ],
            axis=1,
        )
        expected = barriers.violated(states)
        assert barriers.violated_flat(states.ravel().tolist(), 2 * dim) == expected
        seen.add(expected)
    assert () in seen and len(seen) >= 3  # safe, speed-only and cap violations all occur
